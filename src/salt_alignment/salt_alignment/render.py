"""Voxel renderer for pseudo-images (SALT Appendix B, "Projection for Pseudo-Image").

Each voxel is an axis-aligned cube (edge ``voxel_size`` in the world frame). Its 8 corners are
projected with a pinhole camera and the convex hull of the projected corners is filled, z-buffered
by the voxel's distance to the camera. The cost is O(8 v) projections plus the covered pixels,
instead of O(m v) for sampling m points per voxel.

How the hull is filled without a per-voxel loop (all steps vectorised over voxels):

* Cull: voxels entirely behind the near plane, or whose bounding sphere cannot touch the image
  (exact bound on the projected offset, wider towards the image border), are dropped first.
* Sort by the Euclidean distance of the centre (the painter order of equal, disjoint cubes) and work
  nearest first in chunks that share one z-buffer.
* Occlusion cull (exact): before a chunk, an integral image of 4x4-pixel blocks that still have an
  empty pixel drops every voxel whose screen bound lies in completely drawn blocks.
* Small voxels (hull extent <= ``rect_max_px``, 60 % of a typical superframe's visible voxels) are
  drawn as their rounded bounding rectangle: no hull work, and never lost between pixel centres.
* The silhouette of a cube depends only on which side of its three slabs the camera centre lies
  (27 regions): a lookup table gives the 4- or 6-corner loop, counter-clockwise in the image. Its
  edges are half-planes; a convex hull meets each pixel row in one span
  ``[max(left bounds), min(right bounds)]``, so the tests run per (voxel, row) as dense blocks of
  voxels with similar row counts, not per pixel.
* Spans are expanded to pixel ids with ``np.repeat`` and z-buffered with ``np.minimum.at`` on the
  voxel's depth rank (a guaranteed "nearest wins", unlike fancy assignment with repeated indices).

Pixel convention (OpenCV): pixel (row r, column c) has its centre at image coordinates (u=c, v=r);
a pixel belongs to a hull when its centre lies inside it (closed boundary).

Two backends (``render_voxels(..., backend=...)``): "numpy" is the vectorised path described above,
kept as the reference and as the fallback without numba; "numba" (default, ~3.5-4x less CPU) runs
the same float32 geometry voxel by voxel in compiled kernels (``render_kernels``), writing each
still-empty pixel in nearest-first order instead of materialising spans and fragments. The two give
bit-identical index, depth and rgb images (ranks come from the same ``np.argsort`` of the same keys).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np

from salt_common.wire import NO_VOXEL

# Corner c of a unit cube has signs (bit0 -> x, bit1 -> y, bit2 -> z), 0 -> -1/2, 1 -> +1/2.
_CORNER_SIGNS = np.array([[(c >> k) & 1 for k in range(3)] for c in range(8)], dtype=np.float64) - 0.5


def _silhouette_table() -> np.ndarray:
    """Silhouette loop of the unit cube for each of the 27 viewing regions.

    The camera centre relative to a voxel lies, per axis, below (-1), inside (0) or above (+1) the
    voxel's slab; the region ``(sx + 1) + 3 (sy + 1) + 9 (sz + 1)`` fixes which faces are front-facing
    and so the silhouette. Row r lists its 4 or 6 corner ids (the last repeated up to 6) in the order
    that is counter-clockwise in (u, v) image coordinates for any pinhole camera at such a position
    (central projection from one centre keeps the loop's orientation). Region 13 (camera inside the
    voxel) is never used: such voxels are culled by the near plane.
    """
    from scipy.spatial import ConvexHull

    table = np.zeros((27, 6), dtype=np.int64)
    for region in range(27):
        side = np.array([region % 3, (region // 3) % 3, region // 9]) - 1
        if not side.any():
            continue
        eye = 4.0 * side.astype(np.float64)
        forward = -eye / np.linalg.norm(eye)
        helper = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        right = np.cross(forward, helper)
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)  # optical frame: x right, y down, z forward
        rel = _CORNER_SIGNS - eye
        depth = rel @ forward
        uv = np.column_stack([rel @ right / depth, rel @ down / depth])
        loop = ConvexHull(uv).vertices  # counter-clockwise in (u, v)
        table[region] = np.concatenate([loop, np.full(6 - loop.size, loop[-1])])
    return table


_SILHOUETTE = _silhouette_table()
_BIG = np.float32(1e9)


@dataclass(frozen=True)
class PinholeCamera:
    """Pinhole camera: ``k`` 3x3 intrinsics, ``pose`` 4x4 camera-in-world (optical frame z forward,
    x right, y down), image ``width`` x ``height`` pixels."""

    k: np.ndarray
    pose: np.ndarray
    width: int = 640
    height: int = 480

    def world_to_camera(self, points: np.ndarray) -> np.ndarray:
        """Points (N, 3) in the world frame -> camera optical frame."""
        rel = np.asarray(points, dtype=np.float64) - self.pose[:3, 3]
        r = self.pose[:3, :3]
        # Column-wise fused products: (N, 3) @ (3, 3) through BLAS is slow for a strided 3x3 view.
        return np.column_stack([rel[:, 0] * r[0, k] + rel[:, 1] * r[1, k] + rel[:, 2] * r[2, k]
                                for k in range(3)])

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points (..., 3) -> image coordinates u, v (pixel centres at integers)."""
        k = self.k
        inv_z = 1.0 / points_cam[..., 2]
        u = (k[0, 0] * points_cam[..., 0] + k[0, 1] * points_cam[..., 1]) * inv_z + k[0, 2]
        v = k[1, 1] * points_cam[..., 1] * inv_z + k[1, 2]
        return u, v


@dataclass
class RenderResult:
    """A rendered pseudo-image: ``rgb`` (H, W, 3) uint8, ``voxel_index`` (H, W) uint32 into the input
    voxel list (``NO_VOXEL`` where empty) and ``depth`` (H, W) float32 along the optical axis
    (metres, voxel centre; 0 where empty)."""

    rgb: np.ndarray
    voxel_index: np.ndarray
    depth: np.ndarray

    @property
    def filled(self) -> np.ndarray:
        return self.voxel_index != NO_VOXEL

    def visible_voxels(self) -> np.ndarray:
        """Sorted ids of the voxels that own at least one pixel."""
        return np.unique(self.voxel_index[self.filled])

    def visible_count(self) -> int:
        return int(self.visible_voxels().size)


def _edge_lines(cu: np.ndarray, cv: np.ndarray, rel: np.ndarray, voxel_size: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Half-plane bounds of the projected hulls, structure of arrays: ``cu``, ``cv`` (8, n) projected
    corners, ``rel`` (3, n) camera centre minus voxel centre (world axes). Returns (6, n) intercepts
    and slopes of the left and right bounds ``u = p + q v`` (inactive slots: -BIG / +BIG, slope 0): a
    pixel centre (u, v) inside the row range is inside the hull iff max(left) <= u <= min(right)."""
    n = cu.shape[1]
    half = np.float32(0.5 * voxel_size)
    side = (rel > half).astype(np.int32) - (rel < -half)
    region = (side[0] + 1) + 3 * (side[1] + 1) + 9 * (side[2] + 1)
    # Silhouette loop (6, n), counter-clockwise in (u, v): corner ids -> flat ids into (8, n).
    flat = _SILHOUETTE[region].T * n + np.arange(n, dtype=np.int32)
    pu, pv = cu.ravel()[flat], cv.ravel()[flat]
    du = np.roll(pu, -1, axis=0) - pu
    dv = np.roll(pv, -1, axis=0) - pv
    # Counter-clockwise: edges going up (dv < 0) bound the span on the left, going down on the right;
    # (near-)horizontal edges only bound the row range, which the row enumeration already respects.
    is_left = dv < -1e-6
    is_right = dv > 1e-6
    slope = du / np.where(is_left | is_right, dv, np.float32(1.0))
    intercept = pu - pv * slope
    left_p = np.where(is_left, intercept, -_BIG)
    left_q = np.where(is_left, slope, np.float32(0.0))
    right_p = np.where(is_right, intercept, _BIG)
    right_q = np.where(is_right, slope, np.float32(0.0))
    return left_p, left_q, right_p, right_q


_OCCLUSION_BLOCK = 4  # pixels; 4 bools = one uint32 word in the coverage test


def _block_ranges(u: np.ndarray, v: np.ndarray, radius_u: np.ndarray, radius_v: np.ndarray,
                  width: int, height: int) -> np.ndarray:
    """(4, n) flat-index helpers of the ``_OCCLUSION_BLOCK`` blocks a screen disc may touch:
    row0 * (bw + 1), row1 * (bw + 1), col0, col1 (half-open, in blocks) for the integral image."""
    b = _OCCLUSION_BLOCK
    bw = -(-width // b)
    # Drawn pixels lie within [u - r - 0.5, u + r + 0.5] (hull: ceil/floor, rectangles: rint).
    c0 = np.clip(np.floor(u - radius_u - 0.5), 0, width - 1).astype(np.int32) // b
    c1 = np.clip(np.ceil(u + radius_u + 0.5), 0, width - 1).astype(np.int32) // b + 1
    r0 = np.clip(np.floor(v - radius_v - 0.5), 0, height - 1).astype(np.int32) // b
    r1 = np.clip(np.ceil(v + radius_v + 0.5), 0, height - 1).astype(np.int32) // b + 1
    return np.stack([r0 * (bw + 1), r1 * (bw + 1), c0, c1])


def _occluded(zbuffer: np.ndarray, blocks: np.ndarray, width: int, height: int) -> np.ndarray:
    """True for voxels whose blocks (``_block_ranges``) are all fully drawn already: an integral
    image of the blocks with an empty pixel answers each voxel with 4 lookups."""
    b = _OCCLUSION_BLOCK
    bw, bh = -(-width // b), -(-height // b)
    empty = (zbuffer == NO_VOXEL).reshape(height, width)
    if width % b or height % b:
        padded = np.ones((bh * b, bw * b), dtype=bool)
        padded[:height, :width] = empty
        empty = padded
    # b horizontal pixels as one word: a block is open when any of its b words is non-zero.
    word = {4: np.uint32, 8: np.uint64}[b]
    words = np.ascontiguousarray(empty).view(np.uint8).reshape(bh * b, bw, b).view(word)[..., 0]
    open_blocks = words.reshape(bh, b, bw).any(axis=1)
    integral = np.zeros((bh + 1, bw + 1), dtype=np.int32)
    integral[1:, 1:] = open_blocks.cumsum(axis=0, dtype=np.int32).cumsum(axis=1, dtype=np.int32)
    flat = integral.ravel()
    r0, r1, c0, c1 = blocks
    return flat[r1 + c1] - flat[r0 + c1] - flat[r1 + c0] + flat[r0 + c0] == 0


def _row_spans(left_p: np.ndarray, left_q: np.ndarray, right_p: np.ndarray, right_q: np.ndarray,
               first: np.ndarray, n_rows: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per (voxel, row) span bounds: the tightest left and right edge lines at the row's centre.

    Voxels are grouped by their row count; a group with at most R rows is evaluated as dense (R, m)
    blocks by broadcasting (no per-row gathers), rows past a voxel's count are dropped."""
    owners, rows, lefts, rights = [], [], [], []
    lower, upper = 0, 2
    most = int(n_rows.max(initial=0))
    while lower < most:  # groups of (lower, upper] rows, upper doubling: at most 2x dense waste
        sel = np.flatnonzero((n_rows > lower) & (n_rows <= upper))
        lower, upper = upper, 2 * upper
        if sel.size == 0:
            continue
        count = n_rows[sel]
        depth = int(count.max())
        offset = np.arange(depth, dtype=np.int32)[:, None]
        row = first[sel] + offset  # (R, m)
        v = row.astype(np.float32)
        lp, lq, rp, rq = left_p[:, sel], left_q[:, sel], right_p[:, sel], right_q[:, sel]
        left = lp[0] + lq[0] * v
        right = rp[0] + rq[0] * v
        for k in range(1, 6):
            np.maximum(left, lp[k] + lq[k] * v, out=left)
            np.minimum(right, rp[k] + rq[k] * v, out=right)
        valid = offset < count
        owners.append(np.broadcast_to(sel.astype(np.int32), row.shape)[valid])
        rows.append(row[valid])
        lefts.append(left[valid])
        rights.append(right[valid])
    if not owners:
        empty_i, empty_f = np.zeros(0, np.int32), np.zeros(0, np.float32)
        return empty_i, empty_i, empty_f, empty_f
    return (np.concatenate(owners), np.concatenate(rows), np.concatenate(lefts),
            np.concatenate(rights))


def _draw_rectangles(zbuffer: np.ndarray, col0: np.ndarray, col1: np.ndarray, row0: np.ndarray,
                     row1: np.ndarray, ranks: np.ndarray, width: int, height: int) -> None:
    """z-buffer small axis-aligned pixel rectangles [col0, col1] x [row0, row1] as one dense block of
    (rows, cols, n) candidates; candidates outside a rectangle or the image are dropped."""
    c0, c1 = col0.astype(np.int32), col1.astype(np.int32)
    r0, r1 = row0.astype(np.int32), row1.astype(np.int32)
    n_c, n_r = int((c1 - c0).max()) + 1, int((r1 - r0).max()) + 1
    cols = c0 + np.arange(n_c, dtype=np.int32)[:, None]  # (n_c, n)
    rows = r0 + np.arange(n_r, dtype=np.int32)[:, None]  # (n_r, n)
    col_ok = (cols <= c1) & (cols >= 0) & (cols < width)
    row_ok = (rows <= r1) & (rows >= 0) & (rows < height)
    valid = row_ok[:, None, :] & col_ok[None, :, :]  # (n_r, n_c, n)
    pixel = rows[:, None, :] * np.int32(width) + cols[None, :, :]
    np.minimum.at(zbuffer, pixel[valid], np.broadcast_to(ranks, valid.shape)[valid])


Backend = Literal["numba", "numpy"]
_numba_missing_warned = False


def _kernels():
    """The compiled kernels, imported on first use (numba's import costs 0.1-0.3 s); None without numba."""
    global _numba_missing_warned
    try:
        from . import render_kernels
    except ImportError as error:  # numba not installed: the numpy reference still works
        if not _numba_missing_warned:
            warnings.warn(f"numba unavailable ({error}); render_voxels falls back to numpy", stacklevel=3)
            _numba_missing_warned = True
        return None
    return render_kernels


def render_voxels(centres: np.ndarray, voxel_size: float, camera: PinholeCamera,
                  colours: np.ndarray | None = None, *, near: float = 0.05,
                  rect_max_px: float = 2.0, chunk_size: int = 8_192,
                  occlusion_cull: bool = True, backend: Backend = "numba") -> RenderResult:
    """Render voxels (centres (V, 3) in the world frame, edge ``voxel_size``) as filled projected hulls.

    ``colours``: (V, 3) uint8 per-voxel RGB (None: the rgb image stays black and only the index and
    depth maps matter, e.g. before pseudo-colouring). ``rect_max_px``: hulls whose u and v extents are
    both at most this many pixels are drawn as their rounded bounding rectangle (0 disables it: pure
    hull fill, a voxel covering no pixel centre then disappears). ``occlusion_cull`` skips voxels whose
    screen box is already fully covered (exact: it never changes the result).

    ``backend``: "numba" (default) draws voxel by voxel in compiled kernels (``render_kernels``);
    "numpy" is the vectorised reference, which processes voxels nearest first in chunks of
    ``chunk_size`` that share one z-buffer (the numba path ignores ``chunk_size``: it tests occlusion
    per voxel). Both give identical index, depth and rgb images; without numba installed "numba"
    falls back to "numpy" (with one warning).
    """
    if backend not in ("numba", "numpy"):
        raise ValueError(f"unknown render backend {backend!r}")
    kernels = _kernels() if backend == "numba" else None
    if kernels is not None:
        return _render_numba(kernels, centres, voxel_size, camera, colours, near, rect_max_px, occlusion_cull)
    return _render_numpy(centres, voxel_size, camera, colours, near, rect_max_px, chunk_size, occlusion_cull)


def _render_numba(kernels, centres: np.ndarray, voxel_size: float, camera: PinholeCamera,
                  colours: np.ndarray | None, near: float, rect_max_px: float,
                  occlusion_cull: bool) -> RenderResult:
    """``render_voxels`` through the compiled kernels; same float32 inputs as ``_render_numpy``."""
    width, height = int(camera.width), int(camera.height)
    world = np.ascontiguousarray(centres, dtype=np.float32).reshape(-1, 3)
    rot = np.ascontiguousarray(camera.pose[:3, :3], dtype=np.float32)
    origin = np.ascontiguousarray(camera.pose[:3, 3], dtype=np.float32)
    fx, skew, cx = (np.float32(x) for x in camera.k[0])
    fy, cy = np.float32(camera.k[1, 1]), np.float32(camera.k[1, 2])
    half_diagonal = np.float32(0.5 * np.sqrt(3.0) * voxel_size)
    # Thresholds as float64 holding the value numpy compares a float32 array with (NEP 50: a Python
    # float is cast to float32, a numpy float64 is not), so the cull and the small test match exactly.
    near_threshold = float(near + half_diagonal)
    rect_max = float(np.float32(0.0) + rect_max_px)
    ids, x, y, z, u, v, radius_u, radius_v, key = kernels.cull_voxels(
        world, rot, origin, fx, skew, cx, fy, cy, near_threshold, half_diagonal, width, height)
    # numpy's argsort, not numba's: equal distances must get the reference path's ranks.
    sort = np.argsort(key)
    offsets = np.ascontiguousarray((voxel_size * _CORNER_SIGNS).astype(np.float32) @ rot)
    voxel_index = np.full(width * height, NO_VOXEL, dtype=np.uint32)
    depth = np.zeros(width * height, dtype=np.float32)
    rgb = np.zeros((width * height, 3), dtype=np.uint8)
    palette = (np.zeros((0, 3), np.uint8) if colours is None
               else np.ascontiguousarray(colours, dtype=np.uint8).reshape(-1, 3))
    if colours is not None and len(palette) < len(world):  # the kernel does not bounds-check
        raise ValueError(f"colours has {len(palette)} rows for {len(world)} voxels")
    kernels.draw_voxels(sort, ids, x, y, z, u, v, radius_u, radius_v, world, origin, offsets, _SILHOUETTE,
                        fx, skew, cx, fy, cy, np.float32(0.5 * voxel_size), rect_max, width, height,
                        bool(occlusion_cull), palette, voxel_index, depth, rgb)
    return RenderResult(rgb=rgb.reshape(height, width, 3), voxel_index=voxel_index.reshape(height, width),
                        depth=depth.reshape(height, width))


def _render_numpy(centres: np.ndarray, voxel_size: float, camera: PinholeCamera,
                  colours: np.ndarray | None, near: float, rect_max_px: float, chunk_size: int,
                  occlusion_cull: bool) -> RenderResult:
    """The vectorised numpy reference of ``render_voxels`` (see the module docstring)."""
    width, height = int(camera.width), int(camera.height)
    world = np.asarray(centres, dtype=np.float32).reshape(-1, 3)
    rot = camera.pose[:3, :3].astype(np.float32)
    origin = camera.pose[:3, 3].astype(np.float32)
    # Camera-frame coordinates, one fused row per axis (structure of arrays, no BLAS call).
    dx, dy, dz = world[:, 0] - origin[0], world[:, 1] - origin[1], world[:, 2] - origin[2]
    cam = np.empty((3, world.shape[0]), dtype=np.float32)
    for axis in range(3):
        cam[axis] = dx * rot[0, axis] + dy * rot[1, axis] + dz * rot[2, axis]
    fx, skew, cx = (np.float32(x) for x in camera.k[0])
    fy, cy = np.float32(camera.k[1, 1]), np.float32(camera.k[1, 2])

    # Cull: voxel entirely beyond the near plane, bounding-sphere disc touching the image.
    half_diagonal = np.float32(0.5 * np.sqrt(3.0) * voxel_size)
    ids = np.flatnonzero(cam[2] > near + half_diagonal)
    x, y, z = cam[0, ids], cam[1, ids], cam[2, ids]
    inv_z = 1.0 / z
    u = (fx * x + skew * y) * inv_z + cx
    v = fy * y * inv_z + cy
    # Bound on the projected offset of any point within the bounding sphere (radius h) of a centre
    # (x, y, z): |du| <= fx h sqrt(1 + (x/z)^2) / (z - h) (+ the skew term), |dv| likewise.
    scale = half_diagonal / (z - half_diagonal)
    tan_x, tan_y = x * inv_z, y * inv_z
    radius_v = abs(fy) * scale * np.sqrt(1.0 + tan_y * tan_y)
    radius_u = abs(fx) * scale * np.sqrt(1.0 + tan_x * tan_x) + abs(skew) * scale * np.sqrt(1.0 + tan_y * tan_y)
    on_screen = ((u + radius_u >= -0.5) & (u - radius_u <= width - 0.5)
                 & (v + radius_v >= -0.5) & (v - radius_v <= height - 0.5))
    ids = ids[on_screen]
    x, y, z = x[on_screen], y[on_screen], z[on_screen]
    u, v, radius_u, radius_v = u[on_screen], v[on_screen], radius_u[on_screen], radius_v[on_screen]

    # Depth rank by Euclidean distance of the centre: the painter order of equal, disjoint cubes.
    sort = np.argsort(x * x + y * y + z * z)
    order = ids[sort]
    # Blocks touched by each voxel's conservative screen disc (bounding sphere), in depth order.
    blocks = (_block_ranges(u[sort], v[sort], radius_u[sort], radius_v[sort], width, height)
              if occlusion_cull else None)
    zbuffer = np.full(width * height, NO_VOXEL, dtype=np.uint32)
    offsets = ((voxel_size * _CORNER_SIGNS).astype(np.float32) @ rot)  # (8, 3) in camera frame
    ox, oy, oz = offsets[:, 0:1], offsets[:, 1:2], offsets[:, 2:3]

    for begin in range(0, order.size, chunk_size):
        chunk = order[begin:begin + chunk_size]
        ranks = np.arange(begin, begin + chunk.size, dtype=np.uint32)
        if occlusion_cull and begin > 0:
            # Hierarchical occlusion test: chunks come nearest first, so a voxel whose whole box lies
            # in blocks already fully drawn can own no pixel. Exact (conservative), never approximate.
            keep = ~_occluded(zbuffer, blocks[:, begin:begin + chunk_size], width, height)
            chunk, ranks = chunk[keep], ranks[keep]
            if chunk.size == 0:
                continue
        cc = cam[:, chunk]
        corner_y = cc[1] + oy  # (8, n) corners
        inv_z8 = 1.0 / (cc[2] + oz)
        cu = (fx * (cc[0] + ox) + skew * corner_y) * inv_z8 + cx
        cv = fy * corner_y * inv_z8 + cy
        umin, umax = cu.min(axis=0), cu.max(axis=0)
        vmin, vmax = cv.min(axis=0), cv.max(axis=0)
        # Small voxels: rounded bounding rectangle (always >= 1 pixel before clipping), no hull work.
        small = (umax - umin <= rect_max_px) & (vmax - vmin <= rect_max_px)
        s_ids = np.flatnonzero(small)
        if s_ids.size:
            _draw_rectangles(zbuffer, np.rint(umin[s_ids]), np.rint(umax[s_ids]), np.rint(vmin[s_ids]),
                             np.rint(vmax[s_ids]), ranks[s_ids], width, height)
        if s_ids.size == chunk.size:
            continue
        if s_ids.size:  # the rest: exact hulls
            h_ids = np.flatnonzero(~small)
            cu, cv, vmin, vmax, chunk, ranks = (cu[:, h_ids], cv[:, h_ids], vmin[h_ids], vmax[h_ids],
                                                chunk[h_ids], ranks[h_ids])
        lines = _edge_lines(cu, cv, origin[:, None] - world[chunk].T, voxel_size)
        first = np.clip(np.ceil(vmin), 0, height).astype(np.int32)
        n_rows = np.maximum(np.clip(np.floor(vmax), -1, height - 1).astype(np.int32) - first + 1, 0)
        owner, rows, left, right = _row_spans(*lines, first, n_rows)
        col0 = np.clip(np.ceil(left), 0, width).astype(np.int32)
        col1 = np.clip(np.floor(right), -1, width - 1).astype(np.int32)
        n_cols = np.maximum(col1 - col0 + 1, 0)
        # Spans -> pixel ids: span start + running offset inside the span.
        frag_pixel = np.arange(int(n_cols.sum()), dtype=np.int32) + np.repeat(
            rows * np.int32(width) + col0 - (np.cumsum(n_cols, dtype=np.int32) - n_cols), n_cols)
        np.minimum.at(zbuffer, frag_pixel, np.repeat(ranks[owner], n_cols))

    return _finish(zbuffer, order, cam[2], colours, width, height)


def _finish(zbuffer: np.ndarray, order: np.ndarray, depth_of: np.ndarray,
            colours: np.ndarray | None, width: int, height: int) -> RenderResult:
    """Turn a z-buffer of depth ranks into the index, depth and rgb images."""
    filled = np.flatnonzero(zbuffer != NO_VOXEL)
    winner = order[zbuffer[filled]]
    voxel_index = np.full(width * height, NO_VOXEL, dtype=np.uint32)
    voxel_index[filled] = winner
    depth = np.zeros(width * height, dtype=np.float32)
    depth[filled] = depth_of[winner]
    rgb = np.zeros((width * height, 3), dtype=np.uint8)
    if colours is not None:
        rgb[filled] = np.asarray(colours, dtype=np.uint8)[winner]
    return RenderResult(rgb=rgb.reshape(height, width, 3),
                        voxel_index=voxel_index.reshape(height, width),
                        depth=depth.reshape(height, width))


def render_points(points: np.ndarray, camera: PinholeCamera, colours: np.ndarray | None = None, *,
                  near: float = 0.05, radius_px: int = 0) -> RenderResult:
    """Plain point splat for comparison: each point (e.g. a voxel centre) fills the pixel its
    projection rounds to (plus a square of ``radius_px`` around it), z-buffered by distance."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    width, height = int(camera.width), int(camera.height)
    pts_cam = camera.world_to_camera(points)
    ids = np.flatnonzero(pts_cam[:, 2] > near)
    u, v = camera.project(pts_cam[ids])
    col, row = np.rint(u).astype(np.int64), np.rint(v).astype(np.int64)
    keep = (col >= -radius_px) & (col < width + radius_px) & (row >= -radius_px) & (row < height + radius_px)
    ids, col, row = ids[keep], col[keep], row[keep]
    dist2 = np.einsum("ij,ij->i", pts_cam[ids], pts_cam[ids])
    sort = np.argsort(dist2, kind="stable")
    order, col, row = ids[sort], col[sort], row[sort]
    ranks = np.arange(order.size, dtype=np.uint32)
    zbuffer = np.full(width * height, NO_VOXEL, dtype=np.uint32)
    offsets = np.arange(-radius_px, radius_px + 1)
    for dr in offsets:
        for dc in offsets:  # (2r+1)^2 vectorised passes, r is 0 or 1 in practice
            rr, cc = row + dr, col + dc
            inside = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width)
            np.minimum.at(zbuffer, rr[inside] * width + cc[inside], ranks[inside])
    return _finish(zbuffer, order, pts_cam[:, 2], colours, width, height)


def hole_fraction(filled: np.ndarray, kernel_px: int = 7) -> float:
    """Fraction of the pixels of the closed footprint (morphological closing of the filled mask with a
    ``kernel_px`` square) that are empty: small gaps inside surfaces, not the open background."""
    from scipy import ndimage

    structure = np.ones((kernel_px, kernel_px), dtype=bool)
    closed = ndimage.binary_closing(filled, structure=structure, border_value=0)
    closed |= filled
    area = int(closed.sum())
    if area == 0:
        return 0.0
    return float((closed & ~filled).sum()) / area
