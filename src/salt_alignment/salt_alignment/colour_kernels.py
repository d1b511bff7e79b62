"""Eq. hsi per pixel in one compiled pass (numba): depth-edge filter, both equalisation bins and the
colour-table lookup, for every filled pixel of a render.

The numpy path (`pseudo_colour.pseudo_colour(..., backend="numpy")`) makes ~10 full-image passes
(masked copies, dilate, erode, two float64 binnings, a fancy-indexed gather) and costs ~13 ms per
640x480 image; 8 images per frame plus the optimiser's trial renders made it the pseudo-camera
stage's largest cost. Same arithmetic in the same dtypes (float32 depth differences, float64
normalisation, truncation to int64, clipping), so the images are identical.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from salt_common.wire import NO_VOXEL


@njit(cache=True, nogil=True, inline="always")
def _bin(value: float, lo: float, hi: float, bins: int) -> int:
    norm = (value - lo) / (hi - lo) if hi > lo else 0.0
    b = int(norm * (bins - 1) + 0.5)  # truncation, as numpy's astype(int64)
    return min(max(b, 0), bins - 1)


@njit(cache=True, nogil=True)
def colour_pixels(voxel_index: np.ndarray, depth: np.ndarray, voxel_intensity: np.ndarray, radius: int,
                  intensity_lo: float, intensity_hi: float, edge_lo: float, edge_hi: float, bins: int,
                  table: np.ndarray) -> np.ndarray:
    """RGB (H, W, 3) uint8: ``table[bin(intensity of the pixel's voxel), bin(depth edge)]`` at filled
    pixels, black elsewhere. The depth edge is the largest |depth difference| to a filled pixel of
    the (2 radius + 1)^2 neighbourhood, image borders replicated (OpenCV's BORDER_REPLICATE)."""
    height, width = voxel_index.shape
    rgb = np.zeros((height, width, 3), dtype=np.uint8)
    for r in range(height):
        for c in range(width):
            v = voxel_index[r, c]
            if v == NO_VOXEL:
                continue
            d = depth[r, c]
            highest = np.float32(-np.inf)
            lowest = np.float32(np.inf)
            for dr in range(-radius, radius + 1):
                rr = min(max(r + dr, 0), height - 1)
                for dc in range(-radius, radius + 1):
                    cc = min(max(c + dc, 0), width - 1)
                    if voxel_index[rr, cc] != NO_VOXEL:
                        x = depth[rr, cc]
                        if x > highest:
                            highest = x
                        if x < lowest:
                            lowest = x
            edge = max(np.float32(highest - d), np.float32(d - lowest))
            hue_bin = _bin(np.float64(voxel_intensity[v]), intensity_lo, intensity_hi, bins)
            edge_bin = _bin(np.float64(edge), edge_lo, edge_hi, bins)
            for k in range(3):
                rgb[r, c, k] = table[hue_bin, edge_bin, k]
    return rgb
