"""LiDAR extrinsics from a live /tf_static, by each cloud's frame id (pure core: the odometry node and
the live profile's node both feed it; no rclpy).

A robot's static transforms may come after its first clouds: a frame waits (at most ``wait_s``) until
every LiDAR in it has its transform to the base frame, then goes on with identity for the missing ones,
saying so; a transform that comes later still corrects the frames after it.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from salt_common.tf_tree import StaticTfTree, normalise_frame

__all__ = ["TfExtrinsics"]


class TfExtrinsics:
    """Fills ``extrinsics`` (topic -> T_base_sensor, the dict the odometry merges with, kept by reference)."""

    def __init__(self, topics: list[str], base_frame: str, extrinsics: dict[str, np.ndarray], wait_s: float,
                 source: str = "/tf_static") -> None:
        self.topics, self.base_frame, self.extrinsics = list(topics), base_frame, extrinsics
        self.wait_s, self.source = float(wait_s), source
        self.tree = StaticTfTree()
        self.cloud_frames: dict[str, str] = {}
        self.wait_started: float | None = None
        self.gave_up = False

    def add_message(self, msg: Any) -> tuple[list[str], list[str]]:
        """A tf2_msgs/TFMessage (rclpy's or rosbags'): (warnings about refused transforms, info lines)."""
        refused = [f"topic '{self.source}': {problem}" for problem in self.tree.add_message(msg)]
        return refused, self.resolve()

    def saw_cloud(self, topic: str, frame_id: str) -> list[str]:
        """The first cloud of a topic tells its frame id: info lines of the transforms found by it."""
        if topic in self.cloud_frames:
            return []
        self.cloud_frames[topic] = normalise_frame(frame_id)
        return self.resolve()

    def resolve(self) -> list[str]:
        """T_base_sensor for every LiDAR whose frame is known and now in the tree (also after a give-up)."""
        said = []
        for topic, frame in self.cloud_frames.items():
            if topic in self.extrinsics:
                continue
            matrix = self.tree.lookup(self.base_frame, frame) if frame else None
            if matrix is not None:
                self.extrinsics[topic] = matrix
                x, y, z = matrix[:3, 3]
                said.append(f"topic '{topic}': frame '{frame}' at ({x:.3f}, {y:.3f}, {z:.3f}) m in "
                            f"'{self.base_frame}' from {self.source}")
        return said

    def waiting(self, frame_topics: list[str], now: float | None = None) -> tuple[bool, list[str]]:
        """(hold the frame, warnings): hold while a LiDAR of the frame lacks its transform and ``wait_s`` has
        not passed since the first such frame; then go on (identity), with one warning per LiDAR."""
        if self.gave_up:
            return False, []
        base = normalise_frame(self.base_frame)
        missing = [t for t in frame_topics if t not in self.extrinsics and self.cloud_frames.get(t) != base]
        if not missing:
            return False, []
        now = time.monotonic() if now is None else now
        self.wait_started = self.wait_started or now
        if now - self.wait_started < self.wait_s:
            return True, []
        self.gave_up = True
        tree = ", ".join(sorted(self.tree.frames)) or "nothing received"
        warnings = [f"topic '{topic}': frame_id '{self.cloud_frames.get(topic, '')}' has no transform to "
                    f"'{self.base_frame}' on {self.source} after {self.wait_s:.1f} s (frames: {tree}); its points "
                    "are merged as in the base frame (identity) until it comes" for topic in missing]
        if len(self.topics) > 1:
            warnings.append(f"{len(missing)} of {len(self.topics)} LiDARs merged with identity extrinsics: give "
                            "odometry.lidar_extrinsics (7 numbers [x, y, z, qx, qy, qz, qw] per topic) or publish "
                            "/tf_static")
        return False, warnings
