"""The watershed segmenter's per-pixel preparation in one compiled pass (numba).

``segmenters.fill_gaps`` + ``segmenters.depth_edges`` + the barrier and marker images made ~15 full-image
numpy passes (masked copies, a fancy-indexed gather, two shifted comparisons per axis) and cost ~6 ms of
the ~20 ms a 640x480 frame takes; 8 frames per superframe. The nearest valid pixel still comes from
OpenCV's labelled distance transform (same labels), and the arithmetic is numpy's (float32 depth
comparisons), so the results are identical to the numpy path (``test_watershed_kernels``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def prepare_watershed(rgb: np.ndarray, depth: np.ndarray, valid: np.ndarray, region: np.ndarray,
                      nearest_label: np.ndarray, abs_m: float, rel: float, background: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(depth_f, rgb_f, barrier, cut, markers) of one frame.

    depth_f / rgb_f: valid pixels as they are, gap pixels (``region`` but not ``valid``) the depth and
    colour of the valid pixel ``nearest_label`` names (1-based raster rank among the valid pixels, as
    OpenCV's DIST_LABEL_PIXEL numbers them), 0 elsewhere. barrier: 255 at depth-edge pixels (the far
    side of a 4-neighbour jump > abs_m + rel * nearer depth, both in the region) and outside the
    region. cut: region pixels that are no edge (the depth-connected parts). markers: ``background``
    outside the region, 0 inside."""
    height, width = depth.shape
    n_pixels = height * width
    valid_flat = valid.ravel()
    # raster position of the k-th valid pixel (k = label - 1)
    n_valid = 0
    for i in range(n_pixels):
        if valid_flat[i]:
            n_valid += 1
    valid_at = np.empty(n_valid, dtype=np.int64)
    k = 0
    for i in range(n_pixels):
        if valid_flat[i]:
            valid_at[k] = i
            k += 1
    depth_f = np.zeros((height, width), dtype=np.float32)
    rgb_f = np.zeros((height, width, 3), dtype=np.uint8)
    for r in range(height):
        for c in range(width):
            if valid[r, c]:
                depth_f[r, c] = depth[r, c]
                for ch in range(3):
                    rgb_f[r, c, ch] = rgb[r, c, ch]
            elif region[r, c] and n_valid > 0:
                source = valid_at[nearest_label[r, c] - 1]
                sr, sc = source // width, source % width
                depth_f[r, c] = depth[sr, sc]
                for ch in range(3):
                    rgb_f[r, c, ch] = rgb[sr, sc, ch]
    abs32 = np.float32(abs_m)
    rel32 = np.float32(rel)
    edge = np.zeros((height, width), dtype=np.bool_)
    for r in range(height):
        for c in range(width):
            if not region[r, c]:
                continue
            a = depth_f[r, c]
            for dr, dc in ((1, 0), (0, 1)):
                rr, cc = r + dr, c + dc
                if rr >= height or cc >= width or not region[rr, cc]:
                    continue
                b = depth_f[rr, cc]
                if abs(a - b) > abs32 + rel32 * min(a, b):
                    if a > b:
                        edge[r, c] = True
                    elif b > a:
                        edge[rr, cc] = True
    barrier = np.zeros((height, width), dtype=np.uint8)
    cut = np.zeros((height, width), dtype=np.uint8)
    markers = np.zeros((height, width), dtype=np.int32)
    for r in range(height):
        for c in range(width):
            if not region[r, c]:
                barrier[r, c] = 255
                markers[r, c] = background
            elif edge[r, c]:
                barrier[r, c] = 255
            else:
                cut[r, c] = 1
    return depth_f, rgb_f, barrier, cut, markers
