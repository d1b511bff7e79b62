"""Synthetic scans for the ground tests: a ray-cast room and a flat street."""

from __future__ import annotations

import numpy as np


def ray_directions(beams: int, fov_deg: tuple[float, float], azimuth_step_deg: float) -> np.ndarray:
    """Unit ray directions (R, 3) of a spinning LiDAR."""
    elevation = np.deg2rad(np.linspace(fov_deg[0], fov_deg[1], beams))
    azimuth = np.deg2rad(np.arange(0.0, 360.0, azimuth_step_deg))
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)


def room_scan(
    half_x: float = 10.0,
    half_y: float = 8.0,
    floor_z: float = -1.0,
    ceiling_z: float = 1.6,
    beams: int = 16,
    azimuth_step_deg: float = 0.2,
    noise_m: float = 0.005,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """16-beam scan of a box room from the origin: xyz (N, 3) and truth 0 wall / 1 floor / 2 ceiling."""
    rays = ray_directions(beams, (-15.0, 15.0), azimuth_step_deg)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_x = np.where(rays[:, 0] != 0, half_x / np.abs(rays[:, 0]), np.inf)
        t_y = np.where(rays[:, 1] != 0, half_y / np.abs(rays[:, 1]), np.inf)
        t_floor = np.where(rays[:, 2] < 0, floor_z / rays[:, 2], np.inf)
        t_ceiling = np.where(rays[:, 2] > 0, ceiling_z / rays[:, 2], np.inf)
    t_all = np.stack([t_x, t_y, t_floor, t_ceiling], 1)
    hit = np.argmin(t_all, 1)
    t = t_all[np.arange(len(rays)), hit]
    xyz = rays * t[:, None]
    rng = np.random.default_rng(seed)
    xyz += rng.normal(0.0, noise_m, xyz.shape)
    truth = np.select([hit == 2, hit == 3], [1, 2], 0).astype(np.uint8)
    return xyz.astype(np.float32), truth


def street_ground(
    centre_xy: tuple[float, float],
    radius_m: float = 20.0,
    n_points: int = 30000,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground points around a robot on a world plane made of two materials.

    Asphalt (material 0, dark, intensity ~0.15) with a 4 m wide painted band (material 1,
    bright, ~0.8) along y in 10 <= x < 14, plus grass (material 2, mid and rough, 0.3-0.6)
    for y > 8. Returns world xyz (N, 3), intensity (N,), material (N,).
    """
    rng = np.random.default_rng(seed)
    radius = radius_m * np.sqrt(rng.random(n_points))
    angle = rng.random(n_points) * 2 * np.pi
    x = centre_xy[0] + radius * np.cos(angle)
    y = centre_xy[1] + radius * np.sin(angle)
    material = np.zeros(n_points, dtype=np.int64)
    material[(x >= 10.0) & (x < 14.0)] = 1
    material[y > 8.0] = 2
    intensity = np.select(
        [material == 0, material == 1],
        [rng.normal(0.15, 0.02, n_points), rng.normal(0.8, 0.03, n_points)],
        rng.uniform(0.3, 0.6, n_points),
    )
    xyz = np.stack([x, y, rng.normal(0.0, 0.01, n_points)], 1)
    return xyz, np.clip(intensity, 0, 1).astype(np.float32), material
