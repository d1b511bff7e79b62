"""Compiled (numba) kernels of the voxel renderer: ``render_voxels(..., backend="numba")``.

The same geometry as the numpy reference path in ``render.py``, evaluated voxel by voxel in a compiled
loop instead of as dense blocks, so nothing is materialised per (voxel, row) or per fragment:

* ``cull_voxels``: camera transform, near-plane and screen-disc cull, painter key (squared distance).
* ``np.argsort`` of the keys stays in numpy (outside the kernels): numba's own sort breaks ties
  between equal distances differently, and the rank order must be the reference path's.
* ``draw_voxels``: voxels nearest first; each one either fills its rounded bounding rectangle (small)
  or walks the rows of its silhouette hull, writing the index, depth and colour of every still-empty
  pixel. Nearest first means the first write wins, which is exactly the reference's
  ``np.minimum.at`` on depth ranks. An occlusion test per voxel (empty-pixel counts of 4x4 blocks
  and open-block counts of 32x32 tiles, kept up to date as pixels fill) skips voxels whose screen box
  is already fully drawn; unlike the reference it sees every earlier voxel, not only earlier chunks.

Every arithmetic step is float32 in the reference's operation order (numba does not contract
multiply-adds into FMA without fastmath), so the pixel coverage is bit-identical to the reference.
Compiled with ``cache=True``: the first call in a fresh environment compiles (a few seconds), later
processes load the machine code from ``__pycache__`` (or numba's user cache when that is read-only).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from salt_common.wire import NO_VOXEL

_BLOCK = 4  # occlusion block edge in pixels (the reference's _OCCLUSION_BLOCK)
_TILE = 8  # occlusion tile edge in blocks (32 pixels)
_SCAN_MAX = 64  # screen discs over more blocks are tested per tile


@njit(cache=True, nogil=True)
def cull_voxels(world: np.ndarray, rot: np.ndarray, origin: np.ndarray, fx: np.float32, skew: np.float32,
                cx: np.float32, fy: np.float32, cy: np.float32, near_threshold: float,
                half_diagonal: np.float32, width: int, height: int) -> tuple:
    """Camera-frame centres, screen discs and painter keys of the voxels that survive the cull.

    ``world`` (V, 3) float32 C-contiguous; ``near_threshold`` = near + half_diagonal as float64 (a
    float32 depth compares to it exactly as numpy's mixed comparison does). Returns, in ascending voxel
    id order (the order the reference hands to argsort): ids, x, y, z, u, v, radius_u, radius_v, key."""
    n = world.shape[0]
    ids = np.empty(n, np.int64)
    xs, ys, zs = np.empty(n, np.float32), np.empty(n, np.float32), np.empty(n, np.float32)
    us, vs = np.empty(n, np.float32), np.empty(n, np.float32)
    rus, rvs = np.empty(n, np.float32), np.empty(n, np.float32)
    keys = np.empty(n, np.float32)
    one = np.float32(1.0)
    lo = np.float32(-0.5)
    u_hi, v_hi = np.float32(width - 0.5), np.float32(height - 0.5)
    afx, afy, askew = abs(fx), abs(fy), abs(skew)
    m = 0
    for i in range(n):
        dx, dy, dz = world[i, 0] - origin[0], world[i, 1] - origin[1], world[i, 2] - origin[2]
        z = dx * rot[0, 2] + dy * rot[1, 2] + dz * rot[2, 2]
        if not np.float64(z) > near_threshold:
            continue
        x = dx * rot[0, 0] + dy * rot[1, 0] + dz * rot[2, 0]
        y = dx * rot[0, 1] + dy * rot[1, 1] + dz * rot[2, 1]
        inv_z = one / z
        u = (fx * x + skew * y) * inv_z + cx
        v = fy * y * inv_z + cy
        scale = half_diagonal / (z - half_diagonal)
        tan_x, tan_y = x * inv_z, y * inv_z
        root_y = np.sqrt(one + tan_y * tan_y)
        radius_v = afy * scale * root_y
        radius_u = afx * scale * np.sqrt(one + tan_x * tan_x) + askew * scale * root_y
        if not (u + radius_u >= lo and u - radius_u <= u_hi and v + radius_v >= lo and v - radius_v <= v_hi):
            continue
        ids[m] = i
        xs[m], ys[m], zs[m] = x, y, z
        us[m], vs[m], rus[m], rvs[m] = u, v, radius_u, radius_v
        keys[m] = x * x + y * y + z * z
        m += 1
    return ids[:m], xs[:m], ys[:m], zs[:m], us[:m], vs[:m], rus[:m], rvs[:m], keys[:m]


@njit(cache=True, nogil=True)
def _may_show(open_count: np.ndarray, tile_open: np.ndarray, blocks_w: int, tiles_w: int, u: np.float32,
              v: np.float32, radius_u: np.float32, radius_v: np.float32, width: int, height: int) -> bool:
    """False only when every 4x4 block the voxel's screen disc may touch is fully drawn (the
    reference's ``_block_ranges`` bounds: drawn pixels lie within [u - r - 0.5, u + r + 0.5]).

    Discs over more than ``_SCAN_MAX`` blocks (near voxels: the sphere bound is loose) are tested per
    32x32 tile instead, an open tile counting as open even when its open pixels lie outside the disc:
    still exact (at worst a hidden voxel is drawn for nothing), and O(tiles) instead of O(blocks)."""
    half = np.float32(0.5)
    c0 = int(min(max(np.floor(u - radius_u - half), 0.0), width - 1)) // _BLOCK
    c1 = int(min(max(np.ceil(u + radius_u + half), 0.0), width - 1)) // _BLOCK
    r0 = int(min(max(np.floor(v - radius_v - half), 0.0), height - 1)) // _BLOCK
    r1 = int(min(max(np.ceil(v + radius_v + half), 0.0), height - 1)) // _BLOCK
    if (r1 - r0 + 1) * (c1 - c0 + 1) > _SCAN_MAX:
        for tr in range(r0 // _TILE, r1 // _TILE + 1):
            for tc in range(c0 // _TILE, c1 // _TILE + 1):
                if tile_open[tr * tiles_w + tc] > 0:
                    return True
        return False
    for br in range(r0, r1 + 1):
        base = br * blocks_w
        for bc in range(c0, c1 + 1):
            if open_count[base + bc] > 0:
                return True
    return False


@njit(cache=True, nogil=True)
def _pixel_drawn(open_count: np.ndarray, tile_open: np.ndarray, blocks_w: int, tiles_w: int, r: int,
                 c: int) -> None:
    """Occlusion bookkeeping for one newly drawn pixel: its block loses an empty pixel, its tile an
    open block when that block closes."""
    br, bc = r // _BLOCK, c // _BLOCK
    block = br * blocks_w + bc
    open_count[block] -= 1
    if open_count[block] == 0:
        tile_open[(br // _TILE) * tiles_w + bc // _TILE] -= 1


@njit(cache=True, nogil=True)
def _fill_row_span(voxel_index: np.ndarray, depth: np.ndarray, rgb: np.ndarray, colours: np.ndarray,
                   has_colours: bool, vid: int, index: np.uint32, d: np.float32, open_count: np.ndarray,
                   tile_open: np.ndarray, blocks_w: int, tiles_w: int, width: int, r: int, c0: int,
                   c1: int) -> None:
    """Give voxel ``vid`` every still-empty pixel of row ``r`` from column ``c0`` to ``c1``: both the
    rectangle and the hull path end in this (nearest first, so the first write wins)."""
    base = r * width
    for c in range(c0, c1 + 1):
        p = base + c
        if voxel_index[p] == NO_VOXEL:
            voxel_index[p] = index
            depth[p] = d
            if has_colours:
                rgb[p, 0], rgb[p, 1], rgb[p, 2] = colours[vid, 0], colours[vid, 1], colours[vid, 2]
            _pixel_drawn(open_count, tile_open, blocks_w, tiles_w, r, c)


@njit(cache=True, nogil=True)
def draw_voxels(sort: np.ndarray, ids: np.ndarray, xs: np.ndarray, ys: np.ndarray, zs: np.ndarray,
                us: np.ndarray, vs: np.ndarray, rus: np.ndarray, rvs: np.ndarray, world: np.ndarray,
                origin: np.ndarray, offsets: np.ndarray, silhouette: np.ndarray, fx: np.float32,
                skew: np.float32, cx: np.float32, fy: np.float32, cy: np.float32, half: np.float32,
                rect_max: float, width: int, height: int, occlusion_cull: bool, colours: np.ndarray,
                voxel_index: np.ndarray, depth: np.ndarray, rgb: np.ndarray) -> None:
    """Draw the culled voxels in ``sort`` order (nearest first) into the flat output images.

    ``voxel_index`` must come in all ``NO_VOXEL``; ``depth`` all 0 and ``rgb`` all 0 (left black when
    ``colours`` has no rows). ``offsets`` (8, 3): corner offsets in the camera frame; ``silhouette``
    (27, 6): corner loops per viewing region (``render._SILHOUETTE``). ``rect_max``: the small-voxel
    extent as float64 (a float32 extent compares to it exactly as numpy's mixed comparison does)."""
    has_colours = colours.shape[0] > 0
    one = np.float32(1.0)
    eps = np.float32(1e-6)
    big = np.float32(1e9)
    blocks_w = (width + _BLOCK - 1) // _BLOCK
    blocks_h = (height + _BLOCK - 1) // _BLOCK
    # Empty pixels per block: only real pixels count, a block is closed once all of them are drawn.
    # Tiles count their open blocks (each block starts open).
    open_count = np.empty(blocks_w * blocks_h, np.int32)
    tiles_w = (blocks_w + _TILE - 1) // _TILE
    tile_open = np.zeros(tiles_w * ((blocks_h + _TILE - 1) // _TILE), np.int32)
    for br in range(blocks_h):
        rows = min(height, (br + 1) * _BLOCK) - br * _BLOCK
        for bc in range(blocks_w):
            open_count[br * blocks_w + bc] = rows * (min(width, (bc + 1) * _BLOCK) - bc * _BLOCK)
            tile_open[(br // _TILE) * tiles_w + bc // _TILE] += 1
    cu = np.empty(8, np.float32)
    cv = np.empty(8, np.float32)
    pu = np.empty(6, np.float32)
    pv = np.empty(6, np.float32)
    left_p, left_q = np.empty(6, np.float32), np.empty(6, np.float32)
    right_p, right_q = np.empty(6, np.float32), np.empty(6, np.float32)

    for rank in range(sort.size):
        j = sort[rank]
        if occlusion_cull and not _may_show(open_count, tile_open, blocks_w, tiles_w, us[j], vs[j], rus[j],
                                            rvs[j], width, height):
            continue  # exact: nearer voxels already own every pixel this one could reach
        x, y, z = xs[j], ys[j], zs[j]
        umin, umax, vmin, vmax = big, -big, big, -big
        for k in range(8):
            corner_y = y + offsets[k, 1]
            inv_z = one / (z + offsets[k, 2])
            u = (fx * (x + offsets[k, 0]) + skew * corner_y) * inv_z + cx
            v = fy * corner_y * inv_z + cy
            cu[k], cv[k] = u, v
            umin, umax, vmin, vmax = min(umin, u), max(umax, u), min(vmin, v), max(vmax, v)
        vid = ids[j]
        index = np.uint32(vid)
        d = z

        if umax - umin <= rect_max and vmax - vmin <= rect_max:
            # Small voxel: its rounded bounding rectangle, clipped to the image.
            c0, c1 = max(int(np.rint(umin)), 0), min(int(np.rint(umax)), width - 1)
            r0, r1 = max(int(np.rint(vmin)), 0), min(int(np.rint(vmax)), height - 1)
            for r in range(r0, r1 + 1):
                _fill_row_span(voxel_index, depth, rgb, colours, has_colours, vid, index, d, open_count, tile_open,
                               blocks_w, tiles_w, width, r, c0, c1)
            continue

        # Exact hull: silhouette loop of the viewing region, its edges as left / right span bounds.
        region = 0
        stride = 1
        for a in range(3):
            rel = origin[a] - world[vid, a]
            side = (1 if rel > half else 0) - (1 if rel < -half else 0)
            region += (side + 1) * stride
            stride *= 3
        for k in range(6):
            corner = silhouette[region, k]
            pu[k], pv[k] = cu[corner], cv[corner]
        n_left = 0
        n_right = 0
        for k in range(6):
            k1 = (k + 1) % 6
            du = pu[k1] - pu[k]
            dv = pv[k1] - pv[k]
            if dv < -eps:  # going up: a left bound (counter-clockwise loop)
                slope = du / dv
                left_p[n_left], left_q[n_left] = pu[k] - pv[k] * slope, slope
                n_left += 1
            elif dv > eps:
                slope = du / dv
                right_p[n_right], right_q[n_right] = pu[k] - pv[k] * slope, slope
                n_right += 1
        first = int(min(max(np.ceil(vmin), 0.0), height))
        last = int(min(max(np.floor(vmax), -1.0), height - 1))
        for r in range(first, last + 1):
            row_v = np.float32(r)
            # Starting at -BIG / +BIG equals the reference's max / min over all 6 slots: a 4- or
            # 6-corner loop always has a slot that is inactive for each side, which holds -BIG / +BIG.
            left = -big
            for k in range(n_left):
                left = max(left, left_p[k] + left_q[k] * row_v)
            right = big
            for k in range(n_right):
                right = min(right, right_p[k] + right_q[k] * row_v)
            c0 = int(min(max(np.ceil(left), 0.0), width))
            c1 = int(min(max(np.floor(right), -1.0), width - 1))
            _fill_row_span(voxel_index, depth, rgb, colours, has_colours, vid, index, d, open_count, tile_open,
                           blocks_w, tiles_w, width, r, c0, c1)
