"""Small hand-made voxel scenes for the segmentation tests (no ground: object voxels only)."""

from __future__ import annotations

import numpy as np

VOXEL = 0.2


def box_voxels(lo: tuple[float, float, float], hi: tuple[float, float, float], voxel: float = VOXEL,
               solid: bool = False) -> np.ndarray:
    """Voxel centres of an axis-aligned box surface (or solid) in the world frame."""
    lo_k = np.floor(np.asarray(lo) / voxel).astype(int)
    hi_k = np.floor(np.asarray(hi) / voxel).astype(int)
    grid = np.stack(np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo_k, hi_k, strict=True)],
                                indexing="ij"), axis=-1).reshape(-1, 3)
    if not solid:
        on_face = ((grid == lo_k) | (grid == hi_k)).any(axis=1)
        grid = grid[on_face]
    return ((grid + 0.5) * voxel).astype(np.float64)


def pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    """4x4 base-in-odom pose."""
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    out = np.eye(4)
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    out[:3, 3] = [x, y, z]
    return out


def to_base(world: np.ndarray, base_pose: np.ndarray) -> np.ndarray:
    inv = np.linalg.inv(base_pose)
    return world @ inv[:3, :3].T + inv[:3, 3]


def forward_camera(height_m: float = 1.5) -> np.ndarray:
    """Camera-in-base pose: at (0, 0, height) looking along base +x (optical z = base x, x = -y, y = -z)."""
    cam = np.eye(4)
    cam[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cam[:3, 3] = [0.0, 0.0, height_m]
    return cam


def intrinsics(width: int = 320, height: int = 240, focal: float = 200.0) -> np.ndarray:
    return np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])
