"""The watershed segmenter's per-pixel preparation in one compiled pass (numba).

``watershed.fill_gaps`` + ``watershed.depth_edges`` + the barrier and marker images made ~15 full-image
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


@njit(cache=True, nogil=True)
def seed_mask_pixels(basins: np.ndarray, parts: np.ndarray, valid: np.ndarray, n_parts: int,
                     seed_starts: np.ndarray, seed_rows: np.ndarray, seed_cols: np.ndarray, min_mask_px: int,
                     background: int) -> tuple[np.ndarray, np.ndarray]:
    """(pixels, starts): per seed s, ``pixels[starts[s]:starts[s + 1]]`` are the flat indices of its mask
    (empty when it has fewer than ``min_mask_px``): the valid pixels of the basins its seed pixels
    ended in (labels > ``background``), basins in increasing label order and each basin's pixels in
    raster order, kept where their depth-connected part (``parts`` > 0) holds one of the seed pixels;
    a seed pixel on no part (an edge) looks at the parts within 2 pixels of the seed's bounding box.
    Seed s owns ``seed_rows/cols[seed_starts[s]:seed_starts[s + 1]]``. The same pixels, in the same
    order, as the per-seed numpy loop this replaced (one pass instead of ~15 small numpy calls a seed)."""
    height, width = basins.shape
    flat_basins = basins.ravel()
    flat_parts = parts.ravel()
    flat_valid = valid.ravel()
    n_pixels = flat_basins.size
    n_labels = 0
    for i in range(n_pixels):
        if flat_basins[i] > n_labels:
            n_labels = flat_basins[i]
    # valid pixels of the object basins grouped by basin, raster order within (a stable counting sort)
    basin_start = np.zeros(n_labels + 2, dtype=np.int64)
    for i in range(n_pixels):
        b = flat_basins[i]
        if b > background and flat_valid[i]:
            basin_start[b + 1] += 1
    for b in range(n_labels + 1):
        basin_start[b + 1] += basin_start[b]
    fill = basin_start[:-1].copy()
    by_basin = np.empty(basin_start[n_labels + 1], dtype=np.int64)
    for i in range(n_pixels):
        b = flat_basins[i]
        if b > background and flat_valid[i]:
            by_basin[fill[b]] = i
            fill[b] += 1
    n_seeds = seed_starts.size - 1
    basin_seen = np.zeros(n_labels + 1, dtype=np.int64)  # stamp s + 1: basin already taken by seed s
    own_part = np.zeros(n_parts + 1, dtype=np.bool_)
    own_basins = np.empty(max(seed_rows.size, 1), dtype=np.int64)
    parts_list = np.empty(n_parts + 1, dtype=np.int64)
    # upper bound of the output: every seed's basins in full
    total = 0
    for s in range(n_seeds):
        for k in range(seed_starts[s], seed_starts[s + 1]):
            b = flat_basins[seed_rows[k] * width + seed_cols[k]]
            if b > background and basin_seen[b] != s + 1:
                basin_seen[b] = s + 1
                total += basin_start[b + 1] - basin_start[b]
    basin_seen[:] = 0
    pixels = np.empty(total, dtype=np.int64)
    starts = np.zeros(n_seeds + 1, dtype=np.int64)
    out = 0
    for s in range(n_seeds):
        a, e = seed_starts[s], seed_starts[s + 1]
        starts[s] = out
        n_own = 0
        for k in range(a, e):
            b = flat_basins[seed_rows[k] * width + seed_cols[k]]
            if b > background and basin_seen[b] != s + 1:
                basin_seen[b] = s + 1
                own_basins[n_own] = b
                n_own += 1
        if n_own == 0:
            continue
        own_basins[:n_own].sort()
        n_marked = 0
        on_edge = False
        r_lo, r_hi, c_lo, c_hi = height, -1, width, -1
        for k in range(a, e):
            r, c = seed_rows[k], seed_cols[k]
            p = flat_parts[r * width + c]
            if p == 0:
                on_edge = True
            elif not own_part[p]:
                own_part[p] = True
                parts_list[n_marked] = p
                n_marked += 1
            r_lo, r_hi = min(r_lo, r), max(r_hi, r)
            c_lo, c_hi = min(c_lo, c), max(c_hi, c)
        if on_edge:
            for r in range(max(r_lo - 2, 0), min(r_hi + 3, height)):
                for c in range(max(c_lo - 2, 0), min(c_hi + 3, width)):
                    p = flat_parts[r * width + c]
                    if p > 0 and not own_part[p]:
                        own_part[p] = True
                        parts_list[n_marked] = p
                        n_marked += 1
        for j in range(n_own):
            b = own_basins[j]
            for k in range(basin_start[b], basin_start[b + 1]):
                i = by_basin[k]
                if own_part[flat_parts[i]]:
                    pixels[out] = i
                    out += 1
        for j in range(n_marked):
            own_part[parts_list[j]] = False
        if out - starts[s] < min_mask_px:
            out = starts[s]
    starts[n_seeds] = out
    return pixels[:out], starts


@njit(cache=True, nogil=True)
def draw_markers(markers: np.ndarray, region: np.ndarray, negative_xy: np.ndarray, positive_xy: np.ndarray,
                 positive_starts: np.ndarray, disc_rows: np.ndarray, disc_cols: np.ndarray, background: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Draw the prompts' markers into ``markers`` (in place) and return the seeds:
    (prompt index, starts, rows, cols) of every prompt with a positive pixel (x, y) inside the image and
    the region, seed k owning ``rows/cols[starts[k]:starts[k + 1]]``.

    Every negative pixel's disc (``disc_rows/cols`` offsets) becomes ``background`` (region pixels
    only); then prompt p (``positive_xy[positive_starts[p]:positive_starts[p + 1]]``) draws the discs of
    its kept positives with label background + 1 + p, or with the label already drawn under its first
    positive that has one (a duplicate prompt of that object shares its marker: two markers would
    split one surface). Prompts in order, as the per-prompt numpy loop this replaced."""
    height, width = markers.shape
    n_disc = disc_rows.size
    for k in range(negative_xy.shape[0]):
        for d in range(n_disc):
            r, c = negative_xy[k, 1] + disc_rows[d], negative_xy[k, 0] + disc_cols[d]
            if 0 <= r < height and 0 <= c < width and region[r, c]:
                markers[r, c] = background
    n_prompts = positive_starts.size - 1
    n_positive = positive_xy.shape[0]
    seed_prompt = np.empty(n_prompts, dtype=np.int64)
    starts = np.zeros(n_prompts + 1, dtype=np.int64)
    rows = np.empty(n_positive, dtype=np.int64)
    cols = np.empty(n_positive, dtype=np.int64)
    n_seeds, out = 0, 0
    for p in range(n_prompts):
        first = out
        for k in range(positive_starts[p], positive_starts[p + 1]):
            x, y = positive_xy[k, 0], positive_xy[k, 1]
            if 0 <= x < width and 0 <= y < height and region[y, x]:
                rows[out], cols[out] = y, x
                out += 1
        if out == first:
            continue
        label = background + 1 + p
        for k in range(first, out):
            if markers[rows[k], cols[k]] > background:
                label = markers[rows[k], cols[k]]
                break
        for k in range(first, out):
            for d in range(n_disc):
                r, c = rows[k] + disc_rows[d], cols[k] + disc_cols[d]
                if 0 <= r < height and 0 <= c < width and region[r, c]:
                    markers[r, c] = label
        seed_prompt[n_seeds] = p
        n_seeds += 1
        starts[n_seeds] = out
    return seed_prompt[:n_seeds], starts[:n_seeds + 1], rows[:out], cols[:out]
