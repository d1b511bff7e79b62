"""A tree of static transforms (what /tf_static holds), composed along chains (pure numpy, no rclpy).

TF convention: a TransformStamped with ``header.frame_id = parent`` and ``child_frame_id = child``
gives the pose of ``child`` in ``parent`` (``T_parent_child``: it maps child coordinates to parent
coordinates). Every frame has at most one parent, so the frames form a forest; the transform
between two frames of one tree goes up from both to their common root.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np


def normalise_frame(frame: str) -> str:
    """tf2 ignores a leading '/' (a ROS 1 habit): '/velodyne' and 'velodyne' are one frame."""
    return frame.strip().lstrip("/")


def quaternion_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """3x3 rotation of a quaternion (x, y, z, w); normalised first (recorded ones drift off unit length)."""
    q = np.array([x, y, z, w], dtype=float)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion {tuple(q)} has zero length or is not finite")
    x, y, z, w = q / norm
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ])


def transform_matrix(translation: Iterable[float], quaternion_xyzw: Iterable[float]) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_to_matrix(*quaternion_xyzw)
    matrix[:3, 3] = np.asarray(list(translation), dtype=float)
    return matrix


def rigid_inverse(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 (R^T, -R^T t): exact, unlike a general inverse."""
    out = np.eye(4)
    out[:3, :3] = matrix[:3, :3].T
    out[:3, 3] = -matrix[:3, :3].T @ matrix[:3, 3]
    return out


@dataclass
class StaticTfTree:
    """child frame -> (parent frame, T_parent_child); a later transform of the same child replaces
    the earlier one (as tf2 does)."""

    edges: dict[str, tuple[str, np.ndarray]] = field(default_factory=dict)

    def add(self, parent: str, child: str, matrix: np.ndarray) -> None:
        parent, child = normalise_frame(parent), normalise_frame(child)
        if not parent or not child or parent == child:
            raise ValueError(f"transform '{parent}' -> '{child}': needs two different, non-empty frame ids")
        if child in self._chain(parent):  # a cycle: tf2 refuses it too
            raise ValueError(f"transform '{parent}' -> '{child}' would close a loop in the TF tree")
        self.edges[child] = (parent, np.asarray(matrix, dtype=float))

    def add_message(self, msg) -> list[str]:
        """Every transform of a tf2_msgs/TFMessage (rclpy or rosbags); returns what was refused."""
        refused = []
        for stamped in msg.transforms:
            t, q = stamped.transform.translation, stamped.transform.rotation
            try:
                self.add(stamped.header.frame_id, stamped.child_frame_id,
                         transform_matrix((t.x, t.y, t.z), (q.x, q.y, q.z, q.w)))
            except ValueError as error:
                refused.append(str(error))
        return refused

    def __contains__(self, frame: str) -> bool:
        frame = normalise_frame(frame)
        return frame in self.edges or any(parent == frame for parent, _ in self.edges.values())

    def __bool__(self) -> bool:
        return bool(self.edges)

    @property
    def frames(self) -> set[str]:
        return set(self.edges) | {parent for parent, _ in self.edges.values()}

    def root(self, frame: str) -> str:
        return self._chain(normalise_frame(frame))[-1]

    @property
    def roots(self) -> list[str]:
        return sorted({self.root(f) for f in self.frames})

    def _chain(self, frame: str) -> list[str]:
        """``frame``, its parent, its parent's parent ... up to the root."""
        chain = [frame]
        while chain[-1] in self.edges:
            chain.append(self.edges[chain[-1]][0])
        return chain

    def _to_root(self, frame: str) -> np.ndarray:
        """T_root_frame: the chain's transforms multiplied from the root down."""
        matrix = np.eye(4)
        for child in self._chain(frame)[:-1]:
            matrix = self.edges[child][1] @ matrix
        return matrix

    def lookup(self, target: str, source: str) -> np.ndarray | None:
        """T_target_source (the pose of ``source`` in ``target``; maps source points into target),
        or None when the two frames are not in one tree."""
        target, source = normalise_frame(target), normalise_frame(source)
        if target == source:
            return np.eye(4)
        if target not in self or source not in self or self.root(target) != self.root(source):
            return None
        return rigid_inverse(self._to_root(target)) @ self._to_root(source)
