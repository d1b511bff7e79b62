"""Greedy batched optimisation of the primary pseudo-camera (SALT Eq. t, Eq. r, Algorithm 1).

    t_i     = argmin_t  h(f_theta(xi(Proj(t | alpha_{i-1}, t_{i-1}, V_object))))      (Eq. t)
    alpha_i = argmax_{alpha in [a, b]} Count(Proj(alpha | alpha_{i-1}, t_i, V_object))   (Eq. r)

Keyframes are taken in batches. Per iteration: pseudo-colour every keyframe's render with statistics
of the batch, find per keyframe the best t on a grid (texture distance h), average; then the best
alpha in the ground-visible range (visible voxel count), average; stop when both moved less than
their tolerance. Streaming use re-estimates per batch and moves the camera smoothly
(``StreamingCameraEstimator``).

``h`` is pluggable (``TextureDistance``): the metric network's distance to its nearest cluster centre
once trained (``metric_net``), or the network-free ``FrequencyStatisticsDistance``
(``texture_distance``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from .pseudo_colour import ColourStatistics, EqualisationCurve, PseudoColourConfig, pseudo_colour
from .render import PinholeCamera, RenderResult, render_voxels
from .rig import PseudoCameraRig, pitch_range
from .texture_distance import FrequencyStatisticsDistance, TextureDistance


@dataclass
class Keyframe:
    """One keyframe superframe: voxel centres (V, 3) in its base frame, per-voxel normalised
    intensity, voxel edge and its ground frame (4x4 in base, see ``rig.ground_frame``)."""

    centres: np.ndarray
    intensity: np.ndarray
    voxel_size: float
    ground: np.ndarray


@dataclass(frozen=True)
class OptimiserConfig:
    """Search grids and stopping rule. The optimisation renders at ``render_scale`` of the rig's
    resolution (intrinsics scaled alike) to keep the search fast."""

    t_range: tuple[float, float] = (1.0, 30.0)
    t_candidates: int = 9  # grid over t_range, refined around the current t in later iterations
    alpha_candidates: int = 9  # grid over the ground-visible range [a, b]
    max_ground_range: float = 60.0
    max_pitch: float = float(np.deg2rad(80.0))
    max_iterations: int = 4
    tol_t: float = 0.25
    tol_alpha: float = float(np.deg2rad(1.0))
    render_scale: float = 0.5
    colour: PseudoColourConfig = PseudoColourConfig()


@dataclass
class OptimisationResult:
    t: float
    alpha: float
    converged: bool
    history: list[dict[str, float]] = field(default_factory=list)

    def to_json(self) -> str:
        """Cache format (one per sequence)."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> OptimisationResult:
        return cls(**json.loads(text))


def _scaled(camera: PinholeCamera, scale: float) -> PinholeCamera:
    if scale == 1.0:
        return camera
    k = camera.k.copy()
    k[:2] *= scale
    k[0, 2] = (camera.k[0, 2] + 0.5) * scale - 0.5
    k[1, 2] = (camera.k[1, 2] + 0.5) * scale - 0.5
    return replace(camera, k=k, width=max(int(round(camera.width * scale)), 1),
                   height=max(int(round(camera.height * scale)), 1))


class BatchEvaluator:
    """Renders, pseudo-colours and scores a keyframe batch for candidate (t, alpha)."""

    def __init__(self, keyframes: Sequence[Keyframe], rig: PseudoCameraRig, distance: TextureDistance,
                 config: OptimiserConfig = OptimiserConfig()) -> None:
        self.keyframes = list(keyframes)
        self.rig = rig
        self.distance = distance
        self.config = config
        # Intensity statistics do not depend on the camera: fitted once for the batch.
        intensities = np.concatenate([kf.intensity for kf in self.keyframes])
        self.intensity_curve = EqualisationCurve.fit(intensities, config.colour.bins)

    def render(self, t: float, alpha: float) -> list[RenderResult]:
        return [render_voxels(kf.centres, kf.voxel_size,
                              _scaled(self.rig.primary(kf.ground, t, alpha), self.config.render_scale))
                for kf in self.keyframes]

    def texture_distance(self, t: float, alpha: float) -> np.ndarray:
        """h per keyframe, pseudo-colour statistics of this batch of renders (Algorithm 1)."""
        renders = self.render(t, alpha)
        fitted = ColourStatistics.fit([], renders, self.config.colour)
        stats = ColourStatistics(self.intensity_curve, fitted.edges)
        images = [pseudo_colour(r, kf.intensity, stats, self.config.colour)
                  for r, kf in zip(renders, self.keyframes, strict=True)]
        return np.asarray(self.distance(images), dtype=np.float64)

    def visible_count(self, t: float, alpha: float) -> np.ndarray:
        """Count(Proj(.)) per keyframe: voxels that own at least one pixel."""
        return np.array([r.visible_count() for r in self.render(t, alpha)], dtype=np.float64)


def optimise_batch(keyframes: Sequence[Keyframe], rig: PseudoCameraRig, distance: TextureDistance,
                   t0: float, alpha0: float, config: OptimiserConfig = OptimiserConfig()
                   ) -> OptimisationResult:
    """Algorithm 1's transform stage on one keyframe batch, from (t0, alpha0)."""
    evaluator = BatchEvaluator(keyframes, rig, distance, config)
    t, alpha = float(t0), float(alpha0)
    lo, hi = config.t_range
    half_width = (hi - lo) / 2.0
    history: list[dict[str, float]] = []
    converged = False
    for iteration in range(config.max_iterations):
        # Eq. t: per keyframe the t of lowest h on the grid, averaged over the batch.
        centre = (lo + hi) / 2.0 if iteration == 0 else t
        grid = np.unique(np.clip(np.linspace(centre - half_width, centre + half_width,
                                             config.t_candidates), lo, hi))
        grid = np.union1d(grid, [t])
        h = np.stack([evaluator.texture_distance(c, alpha) for c in grid])  # (candidates, keyframes)
        new_t = float(np.mean(grid[np.argmin(h, axis=0)]))
        # Eq. r: per keyframe the alpha of most visible voxels within the ground-visible range.
        a, b = pitch_range(new_t, config.max_ground_range, config.max_pitch)
        alphas = np.union1d(np.linspace(a, b, config.alpha_candidates), [np.clip(alpha, a, b)])
        counts = np.stack([evaluator.visible_count(new_t, c) for c in alphas])
        new_alpha = float(np.mean(alphas[np.argmax(counts, axis=0)]))
        history.append({"t": new_t, "alpha": new_alpha, "h": float(h.min(axis=0).mean()),
                        "count": float(counts.max(axis=0).mean())})
        done = abs(new_t - t) < config.tol_t and abs(new_alpha - alpha) < config.tol_alpha
        t, alpha = new_t, new_alpha
        half_width = max(half_width / 2.0, config.tol_t)
        if done:
            converged = True
            break
    return OptimisationResult(t=t, alpha=alpha, converged=converged, history=history)


@dataclass
class StreamingCameraEstimator:
    """Re-estimates (t, alpha) per keyframe batch and moves the camera smoothly: each batch moves
    the current value a fraction ``gain`` towards the new estimate, at most ``max_step_t`` metres and
    ``max_step_alpha`` radians, so the rendered video has no jumps."""

    rig: PseudoCameraRig
    distance: TextureDistance
    t: float = 6.0
    alpha: float = float(np.deg2rad(20.0))
    config: OptimiserConfig = OptimiserConfig(max_iterations=2)
    gain: float = 0.5
    max_step_t: float = 1.0
    max_step_alpha: float = float(np.deg2rad(4.0))

    def update(self, keyframes: Sequence[Keyframe]) -> tuple[float, float]:
        result = optimise_batch(keyframes, self.rig, self.distance, self.t, self.alpha, self.config)
        step_t = np.clip(self.gain * (result.t - self.t), -self.max_step_t, self.max_step_t)
        step_a = np.clip(self.gain * (result.alpha - self.alpha), -self.max_step_alpha, self.max_step_alpha)
        self.t += float(step_t)
        self.alpha += float(step_a)
        return self.t, self.alpha


def default_texture_distance(model_path: str | None = None) -> TextureDistance:
    """h for Eq. t: the metric network stored at ``model_path`` when given (needs torch), otherwise
    the network-free ``FrequencyStatisticsDistance``. The bundled small model
    (``metric_net.bundled_model_path()``) is not the default: trained on two photographs only, it
    separates natural crops from noise and flat images much less clearly than the frequency
    statistics do (see ``models/README.md``)."""
    if model_path:
        from .metric_net import MetricDistance

        return MetricDistance.load(model_path)
    return FrequencyStatisticsDistance.natural_default()
