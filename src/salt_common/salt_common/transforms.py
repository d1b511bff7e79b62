"""Rigid transforms as 4x4 numpy matrices (pure core)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def matrix_to_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a 3x3 rotation matrix."""
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return float(x), float(y), float(z), float(w)


def pose_to_matrix(position: tuple[float, float, float],
                   quaternion_xyzw: tuple[float, float, float, float]) -> np.ndarray:
    matrix = np.eye(4)
    q = np.asarray(quaternion_xyzw, dtype=float)
    if np.linalg.norm(q) < 1e-9:
        raise ValueError("quaternion of zero length")
    matrix[:3, :3] = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
    matrix[:3, 3] = position
    return matrix


def pose_msg_to_matrix(pose) -> np.ndarray:
    """4x4 matrix from any geometry_msgs/Pose-like object (rclpy or rosbags)."""
    p, q = pose.position, pose.orientation
    return pose_to_matrix((p.x, p.y, p.z), (q.x, q.y, q.z, q.w))


def transform_points(matrix: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (N, 3) points; keeps float32 input float32."""
    out = xyz @ matrix[:3, :3].T.astype(xyz.dtype) + matrix[:3, 3].astype(xyz.dtype)
    return out.astype(xyz.dtype, copy=False)


def xyzquat_to_matrix(values: list[float]) -> np.ndarray:
    """[x, y, z, qx, qy, qz, qw] (the extrinsics parameter format) to 4x4."""
    if len(values) != 7:
        raise ValueError(f"expected 7 numbers [x, y, z, qx, qy, qz, qw], got {len(values)}")
    return pose_to_matrix(tuple(values[:3]), tuple(values[3:]))


def transforms_by_key(keys: list[str], flat: list[float], parameter: str, per: str = "topic") -> dict[str, np.ndarray]:
    """An extrinsics parameter (7 numbers [x, y, z, qx, qy, qz, qw] per key; [0.0] or empty: none) by key."""
    if flat == [0.0] or not flat:
        return {}
    if len(flat) != 7 * len(keys):
        raise ValueError(f"parameter '{parameter}': expected 7 numbers per {per} ({7 * len(keys)} for {len(keys)} "
                         f"{per}s), got {len(flat)}")
    return {key: xyzquat_to_matrix(flat[7 * i: 7 * i + 7]) for i, key in enumerate(keys)}
