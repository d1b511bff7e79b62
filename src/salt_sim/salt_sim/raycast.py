"""Vectorised ray casting with occlusion: the nearest hit over every primitive.

Culling: for one ray origin, every primitive gets an azimuth window (from its
footprint corners or circle) and a conservative elevation window; rays are sorted
by azimuth, so the rays inside a window are one or two index ranges found with
``searchsorted``. Only these (ray, primitive) pairs are intersected, then the nearest
hit per ray wins (``np.minimum.at``). The ground height field and an optional ceiling
plane are intersected with every ray.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from salt_sim.ground import Ground
from salt_sim.primitives import SHAPES, Primitives

EPS = 1e-6
TWO_PI = 2.0 * np.pi


@dataclass
class Ceiling:
    height: float
    semantic: int
    material: int


@dataclass
class Hits:
    t: np.ndarray            # (N,) ray parameter (= range for unit rays), inf = no return
    normal: np.ndarray       # (N, 3) world unit normal at the hit
    semantic: np.ndarray     # (N,) int32
    instance: np.ndarray     # (N,) int32
    material: np.ndarray     # (N,) int32
    scale: np.ndarray        # (N,) reflectivity multiplier
    diffuse: np.ndarray      # (N,) bool: volumetric hit (foliage), incidence is random


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % TWO_PI - np.pi


def _rect_windows(origin: np.ndarray, cx: np.ndarray, cy: np.ndarray, hu: np.ndarray, hv: np.ndarray,
                  yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Azimuth window (lo, hi), full flag, min and max horizontal distance of rectangles."""
    c, s = np.cos(yaw), np.sin(yaw)
    px, py = origin[0] - cx, origin[1] - cy
    u, v = c * px + s * py, -s * px + c * py
    inside = (np.abs(u) <= hu) & (np.abs(v) <= hv)
    dmin = np.hypot(np.maximum(np.abs(u) - hu, 0.0), np.maximum(np.abs(v) - hv, 0.0))
    center_az = np.arctan2(cy - origin[1], cx - origin[0])
    lo = np.full(cx.shape, np.inf)
    hi = np.full(cx.shape, -np.inf)
    dmax = np.zeros(cx.shape)
    for su, sv in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        kx = cx + c * (su * hu) - s * (sv * hv) - origin[0]
        ky = cy + s * (su * hu) + c * (sv * hv) - origin[1]
        rel = _wrap(np.arctan2(ky, kx) - center_az)
        lo, hi = np.minimum(lo, rel), np.maximum(hi, rel)
        dmax = np.maximum(dmax, np.hypot(kx, ky))
    return center_az + lo, center_az + hi, inside, dmin, dmax


def _circle_windows(origin: np.ndarray, cx: np.ndarray, cy: np.ndarray, r: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    dx, dy = cx - origin[0], cy - origin[1]
    d = np.hypot(dx, dy)
    inside = d <= r
    half = np.arcsin(np.clip(r / np.maximum(d, EPS), 0.0, 1.0))
    center_az = np.arctan2(dy, dx)
    return center_az - half, center_az + half, inside, np.maximum(d - r, 0.0), d + r


def _elevation_window(origin_z: float, zmin: np.ndarray, zmax: np.ndarray, dmin: np.ndarray,
                      dmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    top, bottom = zmax - origin_z, zmin - origin_z
    el_hi = np.arctan2(top, np.where(top > 0, dmin, dmax))
    el_lo = np.arctan2(bottom, np.where(bottom < 0, dmin, dmax))
    return el_lo - 1e-4, el_hi + 1e-4


def _windows(shape: str, geometry: np.ndarray, origin: np.ndarray, ground: Ground | None):
    g = geometry
    if shape in ("box", "slab"):
        hu, hv, yaw = (g[:, 3], g[:, 4], g[:, 6]) if shape == "box" else (g[:, 2], g[:, 3], g[:, 4])
        lo, hi, inside, dmin, dmax = _rect_windows(origin, g[:, 0], g[:, 1], hu, hv, yaw)
        if shape == "box":
            zmin, zmax = g[:, 2] - g[:, 5], g[:, 2] + g[:, 5]
        else:
            zmin, zmax = _slab_z_range(g, ground)
    elif shape == "cylinder":
        lo, hi, inside, dmin, dmax = _circle_windows(origin, g[:, 0], g[:, 1], g[:, 4])
        zmin, zmax = g[:, 2], g[:, 3]
    else:
        lo, hi, inside, dmin, dmax = _circle_windows(origin, g[:, 0], g[:, 1], np.maximum(g[:, 3], g[:, 4]))
        zmin, zmax = g[:, 2] - g[:, 5], g[:, 2] + g[:, 5]
    lo = np.where(inside, -np.pi, lo)
    hi = np.where(inside, np.pi, hi)
    el_lo, el_hi = _elevation_window(float(origin[2]), zmin, zmax, dmin, dmax)
    return lo, hi, el_lo, el_hi, dmin


ELEVATION_BANDS = 24
_BAND_STRIDE = 8.0  # > 2 pi: a band's azimuth keys never reach the next band's


def _pairs(key_sorted: np.ndarray, band_lo: np.ndarray, band_hi: np.ndarray, lo: np.ndarray,
           hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position in the key-sorted ray list, primitive index) for rays inside each window.

    Rays are sorted by ``band * 8 + azimuth + pi``: for each primitive and each
    elevation band its window overlaps, the rays in its azimuth interval are one index
    range (two when the interval wraps around +-pi).
    """
    n_bands = band_hi - band_lo + 1
    prim = np.repeat(np.arange(lo.size), n_bands)
    band = np.repeat(band_lo, n_bands) + (np.arange(prim.size) - np.repeat(np.cumsum(n_bands) - n_bands, n_bands))
    base = band * _BAND_STRIDE + np.pi
    lo_w = _wrap(lo)[prim]
    width = np.minimum(hi - lo, TWO_PI)[prim]
    hi_w = lo_w + width
    s1 = np.searchsorted(key_sorted, base + lo_w, "left")
    e1 = np.searchsorted(key_sorted, base + np.minimum(hi_w, np.pi), "right")
    wraps = hi_w > np.pi
    s2 = np.searchsorted(key_sorted, base - np.pi, "left")
    e2 = np.where(wraps, np.searchsorted(key_sorted, base + hi_w - TWO_PI, "right"), s2)
    starts = np.concatenate([s1, s2])
    lengths = np.concatenate([e1 - s1, e2 - s2])
    prim = np.concatenate([prim, prim])
    keep = lengths > 0
    starts, lengths, prim = starts[keep], lengths[keep], prim[keep]
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    offsets = np.cumsum(lengths) - lengths
    position = np.arange(total) - np.repeat(offsets - starts, lengths)
    return position, np.repeat(prim, lengths)


_SLAB_CACHE: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}


def _slab_static(geometry: np.ndarray, ground: Ground | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(plane rows h gx gy, zmin, zmax) of slabs; slabs are static, so this is cached."""
    key = (id(geometry), id(ground))
    cached = _SLAB_CACHE.get(key)
    if cached is not None and cached[0] is geometry:
        return cached[1:]
    g = geometry
    if ground is None:
        planes = np.zeros((len(g), 3))
        zmin, zmax = np.full(len(g), -0.1), g[:, 5] + 0.1
    else:
        planes = np.stack(ground.height_and_gradient(g[:, 0], g[:, 1]), axis=1)
        heights = [ground.height(g[:, 0] + a * g[:, 2], g[:, 1] + b * g[:, 3])
                   for a, b in ((0, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))]
        zmin = np.min(heights, axis=0) - 0.1
        zmax = np.max(heights, axis=0) + g[:, 5] + 0.1
    if len(_SLAB_CACHE) > 32:
        _SLAB_CACHE.clear()
    _SLAB_CACHE[key] = (geometry, planes, zmin, zmax)
    return planes, zmin, zmax


def _slab_planes(geometry: np.ndarray, ground: Ground | None) -> np.ndarray:
    return _slab_static(geometry, ground)[0]


def _slab_z_range(geometry: np.ndarray, ground: Ground | None) -> tuple[np.ndarray, np.ndarray]:
    return _slab_static(geometry, ground)[1:]


def _prepare(shape: str, g: np.ndarray, origin: np.ndarray, slab_plane: np.ndarray | None) -> np.ndarray:
    """Per-primitive constants of the ray test, relative to the ray origin (float32).

    Everything that does not depend on the ray direction is computed once per
    primitive here, so the per-pair kernels are a handful of float32 operations.
    """
    if shape == "box":
        c, s = np.cos(g[:, 6]), np.sin(g[:, 6])
        px, py, pz = origin[0] - g[:, 0], origin[1] - g[:, 1], origin[2] - g[:, 2]
        ou, ov = c * px + s * py, -s * px + c * py
        cols = [c, s, -g[:, 3] - ou, g[:, 3] - ou, -g[:, 4] - ov, g[:, 4] - ov, -g[:, 5] - pz, g[:, 5] - pz]
    elif shape == "cylinder":
        px, py = origin[0] - g[:, 0], origin[1] - g[:, 1]
        r2 = g[:, 4] ** 2
        cols = [px, py, px * px + py * py - r2, g[:, 2] - origin[2], g[:, 3] - origin[2], r2]
    elif shape == "ellipsoid":
        q = (origin[None, :] - g[:, 0:3]) / g[:, 3:6]
        inv = 1.0 / g[:, 3:6]
        cols = [q[:, 0], q[:, 1], q[:, 2], inv[:, 0], inv[:, 1], inv[:, 2], np.einsum("ij,ij->i", q, q) - 1.0]
    else:
        c, s = np.cos(g[:, 4]), np.sin(g[:, 4])
        px, py = origin[0] - g[:, 0], origin[1] - g[:, 1]
        h_c, gx, gy = slab_plane[:, 0], slab_plane[:, 1], slab_plane[:, 2]
        top_at_origin = h_c + g[:, 5] + gx * px + gy * py - origin[2]
        cols = [c, s, c * px + s * py, -s * px + c * py, g[:, 2], g[:, 3], top_at_origin, gx, gy]
    return np.stack(cols, axis=1).astype(np.float32)


def _box_kernel(d: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    c, s = p[:, 0], p[:, 1]
    du = c * dx + s * dy
    dv = c * dy - s * dx
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / du
        a, b = p[:, 2] * inv, p[:, 3] * inv
        t_enter, t_exit = np.minimum(a, b), np.maximum(a, b)
        inv = 1.0 / dv
        a, b = p[:, 4] * inv, p[:, 5] * inv
        t_enter, t_exit = np.maximum(t_enter, np.minimum(a, b)), np.minimum(t_exit, np.maximum(a, b))
        inv = 1.0 / dz
        a, b = p[:, 6] * inv, p[:, 7] * inv
        t_enter, t_exit = np.maximum(t_enter, np.minimum(a, b)), np.minimum(t_exit, np.maximum(a, b))
    hit = t_enter <= t_exit
    return np.where(hit, t_enter, np.inf), np.where(hit, t_exit, -np.inf)


def _box_normal(d: np.ndarray, p: np.ndarray, t: np.ndarray) -> np.ndarray:
    c, s = p[:, 0], p[:, 1]
    half = np.stack([(p[:, 3] - p[:, 2]) / 2, (p[:, 5] - p[:, 4]) / 2, (p[:, 7] - p[:, 6]) / 2], axis=1)
    local_o = -np.stack([(p[:, 2] + p[:, 3]) / 2, (p[:, 4] + p[:, 5]) / 2, (p[:, 6] + p[:, 7]) / 2], axis=1)
    dl = np.stack([c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0], d[:, 2]], axis=1)
    hit = local_o + t[:, None] * dl
    axis = np.argmax(np.abs(hit) / np.maximum(half, 1e-6), axis=1)
    n_local = np.zeros_like(hit)
    rows = np.arange(len(t))
    n_local[rows, axis] = np.sign(hit[rows, axis])
    return np.stack([c * n_local[:, 0] - s * n_local[:, 1], s * n_local[:, 0] + c * n_local[:, 1], n_local[:, 2]],
                    axis=1)


def _ellipsoid_kernel(d: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ex, ey, ez = d[:, 0] * p[:, 3], d[:, 1] * p[:, 4], d[:, 2] * p[:, 5]
    a = ex * ex + ey * ey + ez * ez
    b = p[:, 0] * ex + p[:, 1] * ey + p[:, 2] * ez
    disc = b * b - a * p[:, 6]
    sq = np.sqrt(np.maximum(disc, 0.0))
    hit = disc >= 0
    return np.where(hit, (-b - sq) / a, np.inf), np.where(hit, (-b + sq) / a, -np.inf)


def _ellipsoid_normal(d: np.ndarray, p: np.ndarray, t: np.ndarray) -> np.ndarray:
    q = p[:, 0:3] + t[:, None] * d * p[:, 3:6]
    n = q * p[:, 3:6]
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), EPS)


def _cylinder_kernel(d: np.ndarray, p: np.ndarray) -> np.ndarray:
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    px, py, cc, zb, zt, r2 = (p[:, i] for i in range(6))
    a = np.maximum(dx * dx + dy * dy, 1e-12)
    b = px * dx + py * dy
    disc = b * b - a * cc
    t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    z = t_side * dz
    t = np.where((disc >= 0) & (t_side > EPS) & (z >= zb) & (z <= zt), t_side, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for z_cap, facing in ((zt, (zt < 0) & (dz < 0)), (zb, (zb > 0) & (dz > 0))):
            t_cap = z_cap / dz
            on_disc = (px + t_cap * dx) ** 2 + (py + t_cap * dy) ** 2 <= r2
            t = np.where(facing & on_disc & (t_cap > EPS) & (t_cap < t), t_cap, t)
    return t


def _cylinder_normal(d: np.ndarray, p: np.ndarray, t: np.ndarray) -> np.ndarray:
    z = t * d[:, 2]
    x, y = p[:, 0] + t * d[:, 0], p[:, 1] + t * d[:, 1]
    r = np.sqrt(p[:, 5])
    n = np.stack([x / r, y / r, np.zeros_like(x)], axis=1)
    top = np.abs(z - p[:, 4]) < 1e-4
    bottom = np.abs(z - p[:, 3]) < 1e-4
    n[top] = (0.0, 0.0, 1.0)
    n[bottom] = (0.0, 0.0, -1.0)
    return n


def _slab_kernel(d: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Raised areas: a top plane (tangent to the ground at the slab centre, + offset) and
    the curb faces a ray can enter through."""
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    c, s, ou, ov, hu, hv, a, gx, gy = (p[:, i] for i in range(9))
    du = c * dx + s * dy
    dv = c * dy - s * dx
    denom = dz - gx * dx - gy * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = a / denom
        top_ok = (denom < 0) & (t_top > EPS) & (np.abs(ou + t_top * du) <= hu) & (np.abs(ov + t_top * dv) <= hv)
        t = np.where(top_ok, t_top, np.inf)
        for face, base, along, other_o, other_d, other_h in ((-np.sign(du) * hu, ou, du, ov, dv, hv),
                                                             (-np.sign(dv) * hv, ov, dv, ou, du, hu)):
            t_face = (face - base) / along
            ok = (t_face > EPS) & (np.abs(other_o + t_face * other_d) <= other_h) & (t_face * denom <= a)
            t = np.where(ok & (t_face < t), t_face, t)
    return t


def _slab_normal(d: np.ndarray, p: np.ndarray, t: np.ndarray) -> np.ndarray:
    c, s, ou, ov, hu, hv, a, gx, gy = (p[:, i] for i in range(9))
    denom = d[:, 2] - gx * d[:, 0] - gy * d[:, 1]
    u = ou + t * (c * d[:, 0] + s * d[:, 1])
    v = ov + t * (c * d[:, 1] - s * d[:, 0])
    on_u = np.abs(u) / hu >= np.abs(v) / hv
    nu = np.where(on_u, np.sign(u), 0.0)
    nv = np.where(on_u, 0.0, np.sign(v))
    n = np.stack([c * nu - s * nv, s * nu + c * nv, np.zeros_like(nu)], axis=1)
    top = np.abs(t * denom - a) < 1e-3
    n_top = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
    n[top] = n_top[top] / np.linalg.norm(n_top[top], axis=1, keepdims=True)
    return n


_KERNELS = {"box": (_box_kernel, _box_normal), "cylinder": (_cylinder_kernel, _cylinder_normal),
            "ellipsoid": (_ellipsoid_kernel, _ellipsoid_normal), "slab": (_slab_kernel, _slab_normal)}


def cast_rays(origin: np.ndarray, dirs: np.ndarray, prims: Primitives, ground: Ground | None,
              ceiling: Ceiling | None, max_range: float, rng: np.random.Generator) -> Hits:
    """Nearest hit of unit rays ``dirs`` (N, 3) from ``origin`` (3,) in the world frame."""
    origin = np.asarray(origin, dtype=np.float64)
    n = dirs.shape[0]
    azimuth = np.arctan2(dirs[:, 1], dirs[:, 0])
    elevation = np.arcsin(np.clip(dirs[:, 2], -1.0, 1.0))
    el_min, el_max = float(elevation.min(initial=0.0)), float(elevation.max(initial=0.0))
    band_width = max((el_max - el_min) / ELEVATION_BANDS, 1e-9)
    band = np.minimum(((elevation - el_min) / band_width).astype(np.int64), ELEVATION_BANDS - 1)
    key = band * _BAND_STRIDE + (azimuth + np.pi)
    order = np.argsort(key, kind="stable")
    key_sorted = key[order]

    dirs32 = dirs.astype(np.float32)
    cand_ray, cand_t, cand_shape, cand_prim, cand_diffuse = [], [], [], [], []
    prepared: dict[str, np.ndarray] = {}
    for shape_id, shape in enumerate(SHAPES):
        table = prims.tables[shape]
        if len(table) == 0:
            continue
        lo, hi, el_lo, el_hi, dmin = _windows(shape, table.geometry, origin, ground)
        reachable = (dmin < max_range) & (el_hi >= el_min) & (el_lo <= el_max)
        if not reachable.any():
            continue
        index = np.flatnonzero(reachable)
        band_lo = np.clip(((el_lo[index] - el_min) / band_width).astype(np.int64), 0, ELEVATION_BANDS - 1)
        band_hi = np.clip(((el_hi[index] - el_min) / band_width).astype(np.int64), 0, ELEVATION_BANDS - 1)
        position, local = _pairs(key_sorted, band_lo, band_hi, lo[index], hi[index])
        if position.size == 0:
            continue
        prim = index[local]
        ray = order[position]
        el = elevation[ray]
        keep = (el >= el_lo[prim]) & (el <= el_hi[prim])
        ray, prim = ray[keep], prim[keep]
        if ray.size == 0:
            continue
        params = _prepare(shape, table.geometry, origin,
                          _slab_planes(table.geometry, ground) if shape == "slab" else None)
        prepared[shape] = params
        d = dirs32[ray]
        p = params[prim]
        kernel = _KERNELS[shape][0]
        diffuse = None
        if shape in ("box", "ellipsoid"):
            t_enter, t_exit = kernel(d, p)
            t = np.where(t_enter > EPS, t_enter, np.inf)
            mfp = table.mean_free_path[prim]
            volumetric = mfp > 0
            if volumetric.any():
                depth = (rng.exponential(1.0, ray.size) * mfp).astype(np.float32)
                t_vol = np.maximum(t_enter, 0.0) + depth
                t_vol = np.where((t_vol < t_exit) & (t_exit > EPS), t_vol, np.inf)
                t = np.where(volumetric, t_vol, t)
                diffuse = volumetric
        else:
            t = kernel(d, p)
        ok = t <= max_range
        if not ok.any():
            continue
        cand_ray.append(ray[ok])
        cand_t.append(t[ok].astype(np.float64))
        cand_shape.append(np.full(int(ok.sum()), shape_id, np.int8))
        cand_prim.append(prim[ok])
        cand_diffuse.append(diffuse[ok] if diffuse is not None else np.zeros(int(ok.sum()), bool))

    best = np.full(n, np.inf)
    if cand_ray:
        all_ray = np.concatenate(cand_ray)
        all_t = np.concatenate(cand_t)
        np.minimum.at(best, all_ray, all_t)
    t_ground = np.full(n, np.inf)
    if ground is not None:
        down = dirs[:, 2] < 0.12
        if down.any():
            t_ground[down] = ground.intersect(origin, dirs[down])
    t_ceiling = np.full(n, np.inf)
    if ceiling is not None:
        up = dirs[:, 2] > 1e-6
        t_ceiling[up] = (ceiling.height - origin[2]) / dirs[up, 2]
    final = np.minimum(np.minimum(best, t_ground), t_ceiling)
    final = np.where(final <= max_range, final, np.inf)

    hits = Hits(final, np.zeros((n, 3)), np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros(n, np.int32),
                np.ones(n), np.zeros(n, bool))
    if cand_ray:
        all_shape = np.concatenate(cand_shape)
        all_prim = np.concatenate(cand_prim)
        all_diffuse = np.concatenate(cand_diffuse)
        winner = np.flatnonzero(np.isfinite(all_t) & (all_t == final[all_ray]))
        for shape_id, shape in enumerate(SHAPES):
            mine = winner[all_shape[winner] == shape_id]
            if mine.size == 0:
                continue
            rays_won, prim = all_ray[mine], all_prim[mine]
            table = prims.tables[shape]
            hits.semantic[rays_won] = table.semantic[prim]
            hits.instance[rays_won] = table.instance[prim]
            hits.material[rays_won] = table.material[prim]
            hits.scale[rays_won] = table.scale[prim]
            hits.diffuse[rays_won] = all_diffuse[mine]
            hits.normal[rays_won] = _KERNELS[shape][1](dirs32[rays_won], prepared[shape][prim],
                                                      all_t[mine].astype(np.float32))
    on_ground = np.isfinite(t_ground) & (t_ground == final) & (t_ground < best)
    if on_ground.any():
        p = origin[None, :] + t_ground[on_ground, None] * dirs[on_ground]
        sem, mat = ground.classify(p[:, 0], p[:, 1])
        hits.semantic[on_ground], hits.material[on_ground] = sem, mat
        hits.instance[on_ground] = 0
        hits.scale[on_ground] = 1.0
        hits.diffuse[on_ground] = False
        hits.normal[on_ground] = ground.normal(p[:, 0], p[:, 1])
    on_ceiling = np.isfinite(t_ceiling) & (t_ceiling == final) & (t_ceiling < best) & (t_ceiling < t_ground)
    if on_ceiling.any():
        hits.semantic[on_ceiling] = ceiling.semantic
        hits.material[on_ceiling] = ceiling.material
        hits.instance[on_ceiling] = 0
        hits.scale[on_ceiling] = 1.0
        hits.diffuse[on_ceiling] = False
        hits.normal[on_ceiling] = (0.0, 0.0, -1.0)
    return hits
