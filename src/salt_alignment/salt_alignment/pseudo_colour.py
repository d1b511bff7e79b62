"""Pseudo-colour of rendered voxels (SALT Sec. 3.3.2, Eq. hsi).

    [H, S, I] = [histeq(norm(intensity)), s, beta1 + beta2 * histeq(norm(filter(depth)))]

* Property 1: the normalised intensity of one material is stable across frames, so it drives the
  hue. Property 2: depth differences within a neighbourhood describe edges, so they drive the
  intensity channel (SAM is edge-sensitive).
* ``norm`` (min-max) and ``histeq`` (CDF) use statistics fitted once per keyframe batch
  (``ColourStatistics.fit``) and reused for every image of the batch: per-image equalisation would
  shift the hue of a material whenever the image content changes, and colours would flicker.
* Finally HSI -> RGB (the classic sector formulas).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from .render import RenderResult


@dataclass(frozen=True)
class EqualisationCurve:
    """``histeq(norm(x))`` with fixed statistics: min-max range and the CDF of normalised values."""

    lo: float
    hi: float
    cdf: np.ndarray  # (bins,) equalised value of each bin, 0 for the lowest occupied bin, 1 at the top

    @classmethod
    def fit(cls, values: np.ndarray, bins: int = 256) -> EqualisationCurve:
        values = np.asarray(values, dtype=np.float64).ravel()
        values = values[np.isfinite(values)]
        if values.size == 0:
            return cls(0.0, 1.0, np.linspace(0.0, 1.0, bins))
        lo, hi = float(values.min()), float(values.max())
        hist = np.bincount(cls._bin(values, lo, hi, bins), minlength=bins).astype(np.float64)
        cdf = np.cumsum(hist)
        first = cdf[np.flatnonzero(hist)[0]]
        # OpenCV-style equalisation: the lowest occupied bin maps to 0, the top to 1.
        span = cdf[-1] - first
        eq = np.clip((cdf - first) / span, 0.0, 1.0) if span > 0 else np.zeros(bins)
        return cls(lo, hi, eq)

    @staticmethod
    def _bin(values: np.ndarray, lo: float, hi: float, bins: int) -> np.ndarray:
        norm = (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)
        return np.clip((norm * (bins - 1) + 0.5).astype(np.int64), 0, bins - 1)

    def __call__(self, values: np.ndarray) -> np.ndarray:
        """Equalised values in [0, 1] (values outside the fitted range clip to its ends)."""
        return self.cdf[self.bins_of(values)].astype(np.float32)

    def bins_of(self, values: np.ndarray) -> np.ndarray:
        """The histogram bin of each value (what the equalised value depends on)."""
        return self._bin(np.asarray(values, dtype=np.float64), self.lo, self.hi, self.cdf.size)


def depth_edges(depth: np.ndarray, filled: np.ndarray, radius: int = 1) -> np.ndarray:
    """``filter(depth)``: the largest absolute depth difference to a filled pixel of the
    (2 radius + 1)^2 neighbourhood, at filled pixels (0 elsewhere); empty neighbours are ignored."""
    kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    d = depth.astype(np.float32)
    # OpenCV's grey dilation / erosion (replicated border): several times faster than ndimage's.
    highest = cv2.dilate(np.where(filled, d, -np.inf).astype(np.float32), kernel, borderType=cv2.BORDER_REPLICATE)
    lowest = cv2.erode(np.where(filled, d, np.inf).astype(np.float32), kernel, borderType=cv2.BORDER_REPLICATE)
    edge = np.maximum(highest - d, d - lowest)
    return np.where(filled, edge, 0.0).astype(np.float32)


@dataclass(frozen=True)
class PseudoColourConfig:
    """Eq. hsi parameters: saturation ``s``, intensity ``beta1 + beta2 * edge`` (beta2 < 0 draws depth
    edges dark, like outlines), hue range in degrees (below 360 so the lowest and highest intensity
    do not share a hue), neighbourhood radius of the depth filter and histogram bins."""

    saturation: float = 0.65
    beta1: float = 0.62
    beta2: float = -0.42
    hue_span_deg: float = 300.0
    edge_radius: int = 1
    bins: int = 256


@dataclass(frozen=True)
class ColourStatistics:
    """Equalisation statistics of one keyframe batch, shared by all images of the batch."""

    intensity: EqualisationCurve
    edges: EqualisationCurve

    @classmethod
    def fit(cls, voxel_intensities: Sequence[np.ndarray], renders: Sequence[RenderResult],
            config: PseudoColourConfig = PseudoColourConfig()) -> ColourStatistics:
        """Fit on the voxel intensities of the batch's superframes and the depth edges of the batch's
        rendered images (filled pixels only)."""
        parts = [np.asarray(i, dtype=np.float32).ravel() for i in voxel_intensities]
        intensity = np.concatenate(parts) if parts else np.zeros(0, np.float32)
        edges = [depth_edges(r.depth, r.filled, config.edge_radius)[r.filled] for r in renders]
        all_edges = np.concatenate(edges) if edges else np.zeros(0, np.float32)
        return cls(EqualisationCurve.fit(intensity, config.bins), EqualisationCurve.fit(all_edges, config.bins))

    def colour_table(self, config: PseudoColourConfig) -> np.ndarray:
        """RGB (uint8) of every (intensity bin, depth-edge bin) pair: a pixel's colour depends on these
        two bins only, so Eq. hsi runs once per batch on bins x bins entries instead of per pixel
        (and its trigonometry once per hue bin: the channels are linear in the intensity). The same
        steps as ``hsi_to_rgb``, so the colours are identical."""
        tables = self.__dict__.setdefault("_tables", {})  # frozen dataclass: cache outside the fields
        if config not in tables:
            hue = self.intensity.cdf.astype(np.float32) * config.hue_span_deg
            intensity = np.clip(config.beta1 + config.beta2 * self.edges.cdf.astype(np.float32), 0.0, 1.0)
            unit = _hsi_unit_rgb(hue, config.saturation)  # (hue bins, 3)
            rgb = np.clip(intensity.astype(np.float64)[None, :, None] * unit[:, None, :], 0.0, 1.0)
            tables[config] = np.rint(rgb * 255.0).astype(np.uint8)
        return tables[config]


def hsi_to_rgb(hue_deg: np.ndarray, saturation: np.ndarray | float, intensity: np.ndarray) -> np.ndarray:
    """HSI (hue in degrees, S and I in [0, 1]) -> RGB float in [0, 1], shape (..., 3)."""
    i = np.asarray(intensity, dtype=np.float64)
    return np.clip(i[..., None] * _hsi_unit_rgb(hue_deg, saturation), 0.0, 1.0)


def _hsi_unit_rgb(hue_deg: np.ndarray, saturation: np.ndarray | float) -> np.ndarray:
    """RGB of (hue, saturation) at intensity 1, before clipping: every channel of Eq. hsi is linear
    in the intensity, so a colour table needs the trigonometry once per hue, not per entry."""
    h = np.mod(np.asarray(hue_deg, dtype=np.float64), 360.0)
    s = np.broadcast_to(np.asarray(saturation, dtype=np.float64), h.shape)
    sector = np.minimum((h // 120.0).astype(np.int64), 2)
    local = np.deg2rad(h - 120.0 * sector)
    low = 1.0 - s
    high = 1.0 + s * np.cos(local) / np.cos(np.pi / 3.0 - local)
    rest = 3.0 - (low + high)
    # Sector 0: (high, rest, low); 1: (low, high, rest); 2: (rest, low, high).
    channels = np.stack([low, high, rest], axis=-1)
    pick = np.array([[1, 2, 0], [0, 1, 2], [2, 0, 1]])[sector]
    return np.take_along_axis(channels, pick, axis=-1)


def pseudo_colour(render: RenderResult, voxel_intensity: np.ndarray, stats: ColourStatistics,
                  config: PseudoColourConfig = PseudoColourConfig(), backend: str = "numba") -> np.ndarray:
    """The pseudo-colour RGB image (H, W, 3) uint8 of a render (Eq. hsi); empty pixels stay black.

    ``backend``: "numba" (one compiled pass over the pixels, ``colour_kernels``) or "numpy" (the
    array formulation, kept as the reference); both give the same bytes."""
    table = stats.colour_table(config)
    if backend == "numba":
        from .colour_kernels import colour_pixels

        return colour_pixels(np.ascontiguousarray(render.voxel_index, dtype=np.uint32),
                             np.ascontiguousarray(render.depth, dtype=np.float32),
                             np.ascontiguousarray(voxel_intensity), int(config.edge_radius),
                             float(stats.intensity.lo), float(stats.intensity.hi), float(stats.edges.lo),
                             float(stats.edges.hi), int(table.shape[0]), table)
    if backend != "numpy":
        raise ValueError(f"backend {backend!r}: expected 'numba' or 'numpy'")
    filled = render.filled
    index = render.voxel_index[filled]
    hue_bins = stats.intensity.bins_of(np.asarray(voxel_intensity)[index])
    edge_bins = stats.edges.bins_of(depth_edges(render.depth, filled, config.edge_radius)[filled])
    rgb = np.zeros(filled.shape + (3,), dtype=np.uint8)
    rgb[filled] = table[hue_bins, edge_bins]
    return rgb


__all__ = ["ColourStatistics", "EqualisationCurve", "PseudoColourConfig", "depth_edges",
           "hsi_to_rgb", "pseudo_colour"]
