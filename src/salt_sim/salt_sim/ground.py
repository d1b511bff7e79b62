"""The ground: a smooth height field (slopes and gentle bumps) with labelled regions.

Regions are yaw-rotated rectangles, optionally dashed along their length (lane
markings), applied in order so later ones win. Raised areas with curbs (sidewalks,
flower beds) are ``slab`` primitives whose top follows this height field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Ground:
    slope: tuple[float, float] = (0.0, 0.0)
    # rows: amplitude, kx, ky, phase_x, phase_y -> amplitude * sin(kx x + px) * sin(ky y + py)
    bumps: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    default_semantic: int = 72
    default_material: int = 0
    # rows: cx, cy, half_u, half_v, yaw, semantic, material, dash_period, dash_on
    regions: np.ndarray = field(default_factory=lambda: np.zeros((0, 9)))

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        h = self.slope[0] * x + self.slope[1] * y
        for amp, kx, ky, px, py in self.bumps:
            # float32 trigonometry: SIMD-fast, and 1e-5 m precise over the scene.
            sx = np.sin((kx * x + px).astype(np.float32))
            sy = np.sin((ky * y + py).astype(np.float32))
            h = h + amp * (sx * sy)
        return h

    def height_and_gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h = self.slope[0] * x + self.slope[1] * y
        gx = np.full(np.shape(x), self.slope[0])
        gy = np.full(np.shape(x), self.slope[1])
        for amp, kx, ky, px, py in self.bumps:
            ax = (kx * x + px).astype(np.float32)
            ay = (ky * y + py).astype(np.float32)
            sx, cx = np.sin(ax), np.cos(ax)
            sy, cy = np.sin(ay), np.cos(ay)
            h = h + amp * (sx * sy)
            gx = gx + (amp * kx) * (cx * sy)
            gy = gy + (amp * ky) * (sx * cy)
        return h, gx, gy

    def normal(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        _, gx, gy = self._height_gradient32(np.asarray(x, np.float32), np.asarray(y, np.float32))
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def _height_gradient32(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f32 = np.float32
        h = f32(self.slope[0]) * x + f32(self.slope[1]) * y
        gx = np.full(x.shape, self.slope[0], dtype=np.float32)
        gy = np.full(x.shape, self.slope[1], dtype=np.float32)
        for amp, kx, ky, px, py in self.bumps:
            ax = f32(kx) * x + f32(px)
            ay = f32(ky) * y + f32(py)
            sx, cx = np.sin(ax), np.cos(ax)
            sy, cy = np.sin(ay), np.cos(ay)
            h += f32(amp) * (sx * sy)
            gx += f32(amp * kx) * (cx * sy)
            gy += f32(amp * ky) * (sx * cy)
        return h, gx, gy

    def intersect(self, origin: np.ndarray, dirs: np.ndarray, iterations: int = 3) -> np.ndarray:
        """Ray parameter t where each ray from ``origin`` meets the ground (inf where it does not).

        Newton on f(t) = z(t) - h(x(t), y(t)) in float32 (micrometre precise at 100 m),
        started on the tangent plane below the origin; a root is accepted where the
        last Newton step was below 2 cm (the error after it is far smaller).
        """
        f32 = np.float32
        o = np.asarray(origin, dtype=np.float64)
        h0, gx0, gy0 = self.height_and_gradient(o[:1], o[1:2])
        d = np.asarray(dirs, dtype=np.float32)
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        ox, oy, oz = f32(o[0]), f32(o[1]), f32(o[2])
        denom = dz - (f32(gx0[0]) * dx + f32(gy0[0]) * dy)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = (f32(h0[0]) - oz) / denom
            t = np.where((t > 0) & (t < 1e4), t, f32(1e4))
            step = np.zeros_like(t)
            for _ in range(iterations):
                h, gx, gy = self._height_gradient32(ox + t * dx, oy + t * dy)
                f = oz + t * dz - h
                df = dz - (gx * dx + gy * dy)
                step = f / df
                t = t - np.where(np.isfinite(step), step, f32(0))
        ok = (t > 0) & (t < 1e4) & (np.abs(step) < 0.02)
        return np.where(ok, t.astype(np.float64), np.inf)

    def classify(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(semantic, material) of ground points; the last region containing a point wins.

        Points are sorted by x and by y once; each region tests only the points inside
        its bounding box along its narrower axis.
        """
        n = x.shape[0]
        semantic = np.full(n, self.default_semantic, dtype=np.int32)
        material = np.full(n, self.default_material, dtype=np.int32)
        if n == 0 or len(self.regions) == 0:
            return semantic, material
        assigned = np.zeros(n, dtype=bool)
        xr, yr = x.astype(np.float32), y.astype(np.float32)
        by_x, by_y = np.argsort(xr), np.argsort(yr)
        sorted_x, sorted_y = xr[by_x], yr[by_y]
        for cx, cy, hu, hv, yaw, sem, mat, period, on in self.regions[::-1]:
            c, s = np.cos(yaw), np.sin(yaw)
            ex = abs(c) * hu + abs(s) * hv
            ey = abs(s) * hu + abs(c) * hv
            if ex <= ey:
                lo, hi = np.searchsorted(sorted_x, [cx - ex, cx + ex])
                candidates = by_x[lo:hi]
            else:
                lo, hi = np.searchsorted(sorted_y, [cy - ey, cy + ey])
                candidates = by_y[lo:hi]
            if candidates.size == 0:
                continue
            candidates = candidates[~assigned[candidates]]
            px, py = xr[candidates] - np.float32(cx), yr[candidates] - np.float32(cy)
            u = np.float32(c) * px + np.float32(s) * py
            inside = (np.abs(u) <= hu) & (np.abs(np.float32(c) * py - np.float32(s) * px) <= hv)
            if period > 0:
                inside &= np.mod(u + np.float32(hu), np.float32(period)) < on
            chosen = candidates[inside]
            semantic[chosen] = int(sem)
            material[chosen] = int(mat)
            assigned[chosen] = True
        return semantic, material

def add_region(regions: list[tuple], cx: float, cy: float, length: float, width: float, yaw: float,
               semantic: int, material: int, dash_period: float = 0.0, dash_on: float = 0.0) -> None:
    regions.append((cx, cy, length / 2, width / 2, yaw, semantic, material, dash_period, dash_on))
