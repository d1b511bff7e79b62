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
            heights = [ground.height(g[:, 0] + a * hu, g[:, 1] + b * hv) if ground else np.zeros(len(g))
                       for a, b in ((0, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))]
            zmin = np.min(heights, axis=0) - 0.1
            zmax = np.max(heights, axis=0) + g[:, 5] + 0.1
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


def _safe(d: np.ndarray) -> np.ndarray:
    return np.where(np.abs(d) < 1e-12, 1e-12, d)


def _box_hits(o: np.ndarray, d: np.ndarray, g: np.ndarray):
    c, s = np.cos(g[:, 6]), np.sin(g[:, 6])
    px, py, pz = o[0] - g[:, 0], o[1] - g[:, 1], o[2] - g[:, 2]
    lx, ly = c * px + s * py, -s * px + c * py
    dx, dy = _safe(c * d[:, 0] + s * d[:, 1]), _safe(-s * d[:, 0] + c * d[:, 1])
    dz = _safe(d[:, 2])
    ax = [(lx, dx, g[:, 3]), (ly, dy, g[:, 4]), (pz, dz, g[:, 5])]
    near, far = [], []
    for lo_, dd, hh in ax:
        t1, t2 = (-hh - lo_) / dd, (hh - lo_) / dd
        near.append(np.minimum(t1, t2))
        far.append(np.maximum(t1, t2))
    t_enter = np.maximum(np.maximum(near[0], near[1]), near[2])
    t_exit = np.minimum(np.minimum(far[0], far[1]), far[2])
    axis = np.where(t_enter == near[0], 0, np.where(t_enter == near[1], 1, 2))
    nx_l = np.where(axis == 0, -np.sign(dx), 0.0)
    ny_l = np.where(axis == 1, -np.sign(dy), 0.0)
    nz = np.where(axis == 2, -np.sign(dz), 0.0)
    normal = np.stack([c * nx_l - s * ny_l, s * nx_l + c * ny_l, nz], axis=1)
    hit = t_enter <= t_exit
    return np.where(hit, t_enter, np.inf), np.where(hit, t_exit, -np.inf), normal


def _ellipsoid_hits(o: np.ndarray, d: np.ndarray, g: np.ndarray):
    r = g[:, 3:6]
    q = (o[None, :] - g[:, 0:3]) / r
    e = d / r
    a = np.einsum("ij,ij->i", e, e)
    b = np.einsum("ij,ij->i", q, e)
    cc = np.einsum("ij,ij->i", q, q) - 1.0
    disc = b * b - a * cc
    sq = np.sqrt(np.maximum(disc, 0.0))
    t0, t1 = (-b - sq) / a, (-b + sq) / a
    hit = disc >= 0
    point = o[None, :] + t0[:, None] * d
    normal = (point - g[:, 0:3]) / (r * r)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), EPS)
    return np.where(hit, t0, np.inf), np.where(hit, t1, -np.inf), normal


def _cylinder_hits(o: np.ndarray, d: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cx, cy, z0, z1, r = (g[:, i] for i in range(5))
    px, py = o[0] - cx, o[1] - cy
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    a = np.maximum(dx * dx + dy * dy, 1e-12)
    b = px * dx + py * dy
    cc = px * px + py * py - r * r
    disc = b * b - a * cc
    t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    z_side = o[2] + t_side * dz
    side_ok = (disc >= 0) & (t_side > EPS) & (z_side >= z0) & (z_side <= z1)
    t = np.where(side_ok, t_side, np.inf)
    normal = np.stack([(px + t_side * dx) / r, (py + t_side * dy) / r, np.zeros_like(r)], axis=1)
    dz_safe = _safe(dz)
    for z_cap, facing, sign in ((z1, (o[2] > z1) & (dz < 0), 1.0), (z0, (o[2] < z0) & (dz > 0), -1.0)):
        t_cap = (z_cap - o[2]) / dz_safe
        on_disc = (px + t_cap * dx) ** 2 + (py + t_cap * dy) ** 2 <= r * r
        better = facing & on_disc & (t_cap > EPS) & (t_cap < t)
        t = np.where(better, t_cap, t)
        normal[better] = (0.0, 0.0, sign)
    return t, normal


def _slab_hits(o: np.ndarray, d: np.ndarray, g: np.ndarray, ground: Ground | None
               ) -> tuple[np.ndarray, np.ndarray]:
    cx, cy, hu, hv, yaw, off = (g[:, i] for i in range(6))
    c, s = np.cos(yaw), np.sin(yaw)
    px, py = o[0] - cx, o[1] - cy
    ou, ov = c * px + s * py, -s * px + c * py
    du, dv = _safe(c * d[:, 0] + s * d[:, 1]), _safe(-s * d[:, 0] + c * d[:, 1])
    height = ground.height if ground is not None else (lambda x, y: np.zeros_like(x))
    # Top surface (ground height + offset) for downward rays.
    if ground is not None:
        t_top = ground.intersect(o, d, offset=off)
    else:
        t_top = np.where(d[:, 2] < 0, (off - o[2]) / _safe(d[:, 2]), np.inf)
    top_u, top_v = ou + t_top * du, ov + t_top * dv
    top_ok = np.isfinite(t_top) & (np.abs(top_u) <= hu) & (np.abs(top_v) <= hv)
    t = np.where(top_ok, t_top, np.inf)
    normal = np.zeros((len(g), 3))
    normal[:, 2] = 1.0
    # Curb faces: only the faces a ray can enter through.
    for face_u, base_o, along, half_other, other_o, other_d, n_local in (
        (-np.sign(du) * hu, ou, du, hv, ov, dv, (-np.sign(du), 0.0)),
        (-np.sign(dv) * hv, ov, dv, hu, ou, du, (0.0, -np.sign(dv))),
    ):
        t_face = (face_u - base_o) / along
        x, y, z = o[0] + t_face * d[:, 0], o[1] + t_face * d[:, 1], o[2] + t_face * d[:, 2]
        ok = (t_face > EPS) & (np.abs(other_o + t_face * other_d) <= half_other)
        ok &= z <= height(x, y) + off
        better = ok & (t_face < t)
        t = np.where(better, t_face, t)
        nu, nv = n_local
        nx = c * nu - s * nv
        ny = s * nu + c * nv
        normal[better, 0] = np.broadcast_to(nx, t.shape)[better]
        normal[better, 1] = np.broadcast_to(ny, t.shape)[better]
        normal[better, 2] = 0.0
    return t, normal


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

    cand_ray, cand_t, cand_normal = [], [], []
    cand_attr: list[tuple[np.ndarray, ...]] = []
    for shape in SHAPES:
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
        d = dirs[ray]
        g = table.geometry[prim]
        diffuse = np.zeros(ray.size, dtype=bool)
        if shape in ("box", "ellipsoid"):
            t_enter, t_exit, normal = (_box_hits if shape == "box" else _ellipsoid_hits)(origin, d, g)
            mfp = table.mean_free_path[prim]
            volumetric = mfp > 0
            t = np.where(t_enter > EPS, t_enter, np.inf)
            if volumetric.any():
                depth = rng.exponential(1.0, ray.size) * mfp
                t_vol = np.maximum(t_enter, 0.0) + depth
                t_vol = np.where((t_vol < t_exit) & (t_exit > EPS), t_vol, np.inf)
                t = np.where(volumetric, t_vol, t)
                diffuse = volumetric
        elif shape == "cylinder":
            t, normal = _cylinder_hits(origin, d, g)
        else:
            t, normal = _slab_hits(origin, d, g, ground)
        ok = np.isfinite(t) & (t <= max_range)
        if not ok.any():
            continue
        cand_ray.append(ray[ok])
        cand_t.append(t[ok])
        cand_normal.append(normal[ok])
        cand_attr.append((table.semantic[prim[ok]], table.instance[prim[ok]], table.material[prim[ok]],
                          table.scale[prim[ok]], diffuse[ok]))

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
        all_normal = np.concatenate(cand_normal)
        attrs = [np.concatenate([a[i] for a in cand_attr]) for i in range(5)]
        winner = np.isfinite(all_t) & (all_t == final[all_ray])
        rays_won = all_ray[winner]
        hits.normal[rays_won] = all_normal[winner]
        for target, values in zip((hits.semantic, hits.instance, hits.material, hits.scale, hits.diffuse),
                                  attrs, strict=True):
            target[rays_won] = values[winner]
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
