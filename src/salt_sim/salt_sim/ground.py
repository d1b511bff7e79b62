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
        _, gx, gy = self.height_and_gradient(x, y)
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray, offset: np.ndarray | float = 0.0,
                  iterations: int = 3) -> np.ndarray:
        """Ray parameter t where each ray meets height + offset (inf where it does not).

        Newton on f(t) = z(t) - h(x(t), y(t)) - offset, started on the tangent plane
        below the ray origin; a root is accepted only where |f| is below 5 mm.
        """
        ox, oy, oz = (origin[..., i] for i in range(3))
        dx, dy, dz = dirs[:, 0], dirs[:, 1], dirs[:, 2]
        ox = np.broadcast_to(ox, dx.shape)
        oy = np.broadcast_to(oy, dx.shape)
        oz = np.broadcast_to(oz, dx.shape)
        h0, gx0, gy0 = self.height_and_gradient(ox, oy)
        denom = dz - (gx0 * dx + gy0 * dy)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (h0 + offset - oz) / denom
        t = np.where(np.isfinite(t) & (t > 0), t, 1e4)
        for _ in range(iterations):
            x, y = ox + t * dx, oy + t * dy
            h, gx, gy = self.height_and_gradient(x, y)
            f = oz + t * dz - h - offset
            df = dz - (gx * dx + gy * dy)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = f / df
            t = t - np.where(np.isfinite(step), step, 0.0)
        x, y = ox + t * dx, oy + t * dy
        residual = np.abs(oz + t * dz - self.height(x, y) - offset)
        ok = (t > 0) & (residual < 5e-3) & (t < 1e4)
        return np.where(ok, t, np.inf)

    def classify(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(semantic, material) of ground points; the last region containing a point wins."""
        semantic = np.full(x.shape, self.default_semantic, dtype=np.int32)
        material = np.full(x.shape, self.default_material, dtype=np.int32)
        remaining = np.arange(x.shape[0])
        xr, yr = x.astype(np.float32), y.astype(np.float32)
        for cx, cy, hu, hv, yaw, sem, mat, period, on in self.regions[::-1]:
            if remaining.size == 0:
                break
            c, s = np.float32(np.cos(yaw)), np.float32(np.sin(yaw))
            px, py = xr - np.float32(cx), yr - np.float32(cy)
            u = c * px + s * py
            inside = np.abs(u) <= hu
            inside &= np.abs(c * py - s * px) <= hv
            if period > 0:
                inside &= np.mod(u + np.float32(hu), np.float32(period)) < on
            if not inside.any():
                continue
            chosen = remaining[inside]
            semantic[chosen] = int(sem)
            material[chosen] = int(mat)
            keep = ~inside
            remaining, xr, yr = remaining[keep], xr[keep], yr[keep]
        return semantic, material

def add_region(regions: list[tuple], cx: float, cy: float, length: float, width: float, yaw: float,
               semantic: int, material: int, dash_period: float = 0.0, dash_on: float = 0.0) -> None:
    regions.append((cx, cy, length / 2, width / 2, yaw, semantic, material, dash_period, dash_on))
