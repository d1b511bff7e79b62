"""Synthetic object superframes (ground removed) for tests and benchmarks of the alignment core.

A street in the base frame of the platform (x forward, y left, z up, ground plane z = 0): building
facades on both sides, parked cars, poles, trees and a fence, sampled on their surfaces and
voxelised like a superframe's ``V_object``. Each material has its own normalised intensity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class VoxelScene:
    """Voxel centres (V, 3) float32 in the base frame, per-voxel normalised intensity (V,) float32 in
    [0, 1], per-voxel material id (V,) int16, the voxel edge (m) and the ground plane (n, d) with
    n . p + d = 0 (n pointing up)."""

    centres: np.ndarray
    intensity: np.ndarray
    material: np.ndarray
    voxel_size: float
    ground_normal: np.ndarray
    ground_offset: float

    def shifted(self, dx: float, dy: float = 0.0) -> VoxelScene:
        """The same world seen from a platform moved by (dx, dy): centres expressed in the new base."""
        c = self.centres - np.array([dx, dy, 0.0], dtype=np.float32)
        return VoxelScene(c, self.intensity, self.material, self.voxel_size, self.ground_normal,
                          self.ground_offset)


MATERIAL_INTENSITY = {0: 0.35, 1: 0.8, 2: 0.55, 3: 0.15, 4: 0.6, 5: 0.9}  # facade, car, pole, tree, trunk, fence


def _box_surface(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    area = 2 * ((hi[0] - lo[0]) * (hi[1] - lo[1]) + (hi[1] - lo[1]) * (hi[2] - lo[2])
                + (hi[0] - lo[0]) * (hi[2] - lo[2]))
    n = max(int(area / spacing**2), 8)
    p = rng.uniform(lo, hi, size=(n, 3))
    axis = rng.integers(0, 3, n)
    snap = rng.integers(0, 2, n).astype(bool)
    p[np.arange(n), axis] = np.where(snap, lo[axis], hi[axis])
    return p


def make_street_scene(seed: int = 0, voxel_size: float = 0.2, length_m: float = 120.0,
                      half_width_m: float = 11.0, n_cars: int = 24, n_trees: int = 14,
                      n_poles: int = 16) -> VoxelScene:
    """A street scene of about 100k voxels at the defaults."""
    rng = np.random.default_rng(seed)
    spacing = voxel_size * 0.5
    parts: list[np.ndarray] = []
    materials: list[np.ndarray] = []

    def add(points: np.ndarray, material: int) -> None:
        parts.append(points)
        materials.append(np.full(len(points), material, dtype=np.int16))

    x0, x1 = -0.4 * length_m, 0.6 * length_m
    for side in (-1.0, 1.0):  # facades of varying height with recessed blocks
        x = x0
        while x < x1:
            block = rng.uniform(8.0, 20.0)
            height = rng.uniform(6.0, 16.0)
            y = side * (half_width_m + rng.uniform(0.0, 1.5))
            n = int(block * height / spacing**2)
            add(np.column_stack([rng.uniform(x, x + block, n), np.full(n, y),
                                 rng.uniform(0.0, height, n)]), 0)
            x += block + rng.uniform(0.0, 2.0)
    for _ in range(n_cars):
        cx = rng.uniform(x0, x1)
        cy = rng.choice([-1.0, 1.0]) * rng.uniform(4.0, 7.0)
        size = np.array([rng.uniform(3.8, 4.8), rng.uniform(1.7, 1.9), rng.uniform(1.4, 1.7)])
        lo = np.array([cx - size[0] / 2, cy - size[1] / 2, 0.15])
        add(_box_surface(rng, lo, lo + size, spacing), 1)
    for _ in range(n_poles):
        px, py = rng.uniform(x0, x1), rng.choice([-1.0, 1.0]) * rng.uniform(8.0, 9.5)
        n = int(2 * np.pi * 0.12 * 6.0 / spacing**2) + 10
        ang = rng.uniform(0, 2 * np.pi, n)
        add(np.column_stack([px + 0.12 * np.cos(ang), py + 0.12 * np.sin(ang), rng.uniform(0, 6.0, n)]), 2)
    for _ in range(n_trees):
        tx, ty = rng.uniform(x0, x1), rng.choice([-1.0, 1.0]) * rng.uniform(8.0, 10.0)
        n = int(2 * np.pi * 0.2 * 2.5 / spacing**2) + 10
        ang = rng.uniform(0, 2 * np.pi, n)
        add(np.column_stack([tx + 0.2 * np.cos(ang), ty + 0.2 * np.sin(ang), rng.uniform(0, 2.5, n)]), 4)
        radius = rng.uniform(1.8, 3.0)
        n = int(4 * np.pi * radius**2 / spacing**2 * 0.35)
        d = rng.normal(size=(n, 3))
        d *= (radius * rng.uniform(0.75, 1.0, n) / np.linalg.norm(d, axis=1))[:, None]
        add(d + np.array([tx, ty, 2.5 + radius]), 3)
    for side in (-1.0, 1.0):  # low fence along the sidewalk
        n = int(length_m * 1.0 / spacing**2 * 0.5)
        add(np.column_stack([rng.uniform(x0, x1, n), np.full(n, side * 7.8), rng.uniform(0.0, 1.0, n)]), 5)

    points = np.concatenate(parts)
    material = np.concatenate(materials)
    keys = np.floor(points / voxel_size).astype(np.int64)
    uniq, first = np.unique(keys, axis=0, return_index=True)
    centres = ((uniq + 0.5) * voxel_size).astype(np.float32)
    mat = material[first]
    base = np.array([MATERIAL_INTENSITY[int(m)] for m in range(6)], dtype=np.float32)[mat]
    intensity = np.clip(base + rng.normal(0.0, 0.04, len(mat)), 0.0, 1.0).astype(np.float32)
    return VoxelScene(centres=centres, intensity=intensity, material=mat, voxel_size=voxel_size,
                      ground_normal=np.array([0.0, 0.0, 1.0]), ground_offset=0.0)
