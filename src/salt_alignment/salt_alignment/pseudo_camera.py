"""The pseudo-camera stage as one streaming core (Sec. 3.3; pure core, no rclpy).

Superframes go in in frame order; each comes out as one rendered, pseudo-coloured view
per camera. The rig (t, alpha) is re-estimated at every keyframe with the greedy batched
search of Algorithm 1 (smoothly, so the camera does not jump), and the colour
equalisation statistics are fitted on the keyframe's renders and kept for every frame
until the next keyframe, so the same material keeps its colour from frame to frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from salt_alignment.optimise import Keyframe, OptimiserConfig, StreamingCameraEstimator, default_texture_distance
from salt_alignment.pseudo_colour import ColourStatistics, PseudoColourConfig, pseudo_colour
from salt_alignment.render import PinholeCamera, RenderResult, render_voxels
from salt_alignment.rig import DEFAULT_FOCAL, RIG_MODES, PseudoCameraRig, RigGeometry, cameras_for_mode, ground_frame
from salt_common.config import check_knobs, knob
from salt_common.thread_map import ThreadMap


@dataclass
class PseudoCameraConfig:
    """The pseudo-camera stage's parameters (the ``pseudo_camera`` node declares every knob)."""

    view: str = knob("pseudo", "'pseudo' = optimised co-visible rig; 'bev' / 'origin' = ablation views",
                     choices=RIG_MODES)
    optimise: bool = knob(True, "re-estimate the rig's t and alpha at every keyframe (Eq. t, Eq. r)")
    t_m: float = knob(6.0, "initial height of the primary camera along the ground normal, m",
                      min_value=0.5, max_value=100.0)
    alpha_deg: float = knob(20.0, "initial pitch of the primary camera, deg", min_value=0.0, max_value=89.0)
    ground_height_m: float = knob(0.0, "z of the ground in the base frame, m (0: base frame on the ground)",
                                  min_value=-10.0, max_value=10.0)
    # Image size; the focal length scales with it (fx = 421.466 px at 640 columns), so the field of view and
    # what each camera sees stay the same, only the pixel count changes. 480 x 360 gives the watershed the
    # quality of 640 x 480 at ~0.6x the pixels (BENCHMARKS.md); SAM2 resizes to its own 1024: give it more.
    image_width_px: int = knob(480, "pseudo-image columns (the focal length scales with the size: the same "
                               "field of view; SAM2: 640 or more)", min_value=32, max_value=8192)
    image_height_px: int = knob(360, "pseudo-image rows", min_value=32, max_value=8192)
    cameras: int = knob(8, "co-visible pseudo-cameras of the 'pseudo' view, 360 / cameras deg apart around the "
                        "pivot (bev / origin: 1); each image carries the count", min_value=1, max_value=64)
    # search grids of Eq. t / Eq. r per keyframe (renders per keyframe ~ iterations x (t + alpha candidates))
    t_candidates: int = knob(9, "Eq. t search: heights t tried per keyframe and iteration (each one render, "
                             "pseudo-colouring and texture distance)", min_value=2, max_value=101)
    alpha_candidates: int = knob(9, "Eq. r search: pitches alpha tried per keyframe and iteration (each one "
                                 "render)", min_value=2, max_value=101)
    # on 2 busy cores 2 threads cost ~10 % more CPU and gain nothing (BENCHMARKS.md)
    threads: int = knob(1, "threads rendering and colouring the cameras in parallel (the compiled kernels "
                        "release the GIL; same images): for a machine with cores to spare", min_value=1, max_value=64)
    metric_model: str = knob("", "texture metric network (.pt from `salt train-metric`); empty = the "
                             "frequency-statistics distance")
    optimiser_iterations: int = 2  # internal: rounds of the Eq. t / Eq. r search per keyframe

    def validate(self) -> None:
        """Raise ValueError naming the first knob out of its bounds."""
        check_knobs(self)

    def geometry(self) -> RigGeometry:
        scale_x, scale_y = self.image_width_px / 640.0, self.image_height_px / 480.0
        return RigGeometry(n_cameras=self.cameras, width=self.image_width_px, height=self.image_height_px,
                           fx=DEFAULT_FOCAL * scale_x, fy=DEFAULT_FOCAL * scale_y)


@dataclass
class View:
    camera_index: int
    camera: PinholeCamera
    render: RenderResult
    rgb: np.ndarray


@dataclass
class PseudoCameraStage:
    config: PseudoCameraConfig = field(default_factory=PseudoCameraConfig)
    rig: PseudoCameraRig | None = None  # None: the default rig with the config's image size

    def __post_init__(self) -> None:
        self.config.validate()
        if self.rig is None:
            self.rig = PseudoCameraRig.build(self.config.geometry(), self.config.t_m, np.deg2rad(self.config.alpha_deg))
        self.t = self.config.t_m
        self.alpha = float(np.deg2rad(self.config.alpha_deg))
        self.estimator = None
        if self.config.view == "pseudo" and self.config.optimise:
            self.estimator = StreamingCameraEstimator(
                self.rig, default_texture_distance(self.config.metric_model or None), self.t, self.alpha,
                OptimiserConfig(max_iterations=self.config.optimiser_iterations, t_candidates=self.config.t_candidates,
                                alpha_candidates=self.config.alpha_candidates))
        self.stats: ColourStatistics | None = None
        self.colour = PseudoColourConfig()
        self.thread_map = ThreadMap(self.config.threads)
        self._previous_pose: np.ndarray | None = None
        self._direction = np.array([1.0, 0.0, 0.0])

    def motion_direction(self, pose: np.ndarray) -> np.ndarray:
        """Direction of travel in the current base frame (kept while the platform stands still)."""
        if self._previous_pose is not None:
            step = pose[:3, :3].T @ (pose[:3, 3] - self._previous_pose[:3, 3])
            if np.linalg.norm(step[:2]) > 0.05:
                self._direction = step / np.linalg.norm(step)
        self._previous_pose = pose
        return self._direction

    def process(self, centres: np.ndarray, intensity: np.ndarray, voxel_size_m: float, pose: np.ndarray,
                is_keyframe: bool) -> list[View]:
        ground = ground_frame(self.motion_direction(pose), np.array([0.0, 0.0, 1.0]), -self.config.ground_height_m)
        if is_keyframe and self.estimator is not None and len(centres):
            self.t, self.alpha = self.estimator.update([Keyframe(centres, intensity, voxel_size_m, ground)])
        cameras = cameras_for_mode(self.config.view, self.rig, ground, self.t, self.alpha)
        renders = self.thread_map.map(lambda camera: render_voxels(centres, voxel_size_m, camera), cameras)
        if is_keyframe or self.stats is None:
            self.stats = ColourStatistics.fit([intensity], renders, self.colour)
        images = self.thread_map.map(lambda render: pseudo_colour(render, intensity, self.stats, self.colour), renders)
        return [View(i, camera, render, image)
                for i, (camera, render, image) in enumerate(zip(cameras, renders, images, strict=True))]
