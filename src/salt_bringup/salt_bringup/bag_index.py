"""What a bag holds, for planning a replay (pure core, no ROS)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from salt_common.bag import open_reader
from salt_common.transforms import pose_msg_to_matrix

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
# Types the player republishes besides clouds; anything else is ignored with a note.
REPLAYED_TYPES = {
    CLOUD_TYPE, "sensor_msgs/msg/Imu", "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/NavSatFix",
}
GROUND_TRUTH_PREFIX = "/gt/"


@dataclass
class BagSummary:
    path: Path
    topics: dict[str, str]  # topic -> msgtype
    counts: dict[str, int]
    lidar_topics: list[str]  # PointCloud2 topics, sorted, ground truth excluded
    extrinsics: dict[str, np.ndarray] = field(default_factory=dict)  # lidar topic -> 4x4 in base frame
    base_frame: str = "base_link"
    notes: list[str] = field(default_factory=list)

    @property
    def replayed_topics(self) -> list[str]:
        return sorted(t for t, ty in self.topics.items()
                      if ty in REPLAYED_TYPES and not t.startswith(GROUND_TRUTH_PREFIX))


def summarise_bag(path: str | Path) -> BagSummary:
    """Topics, counts, LiDAR topics and static extrinsics (from /tf_static) of a bag."""
    reader = open_reader(path)
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
        lidar_topics = sorted(t for t, ty in topics.items()
                              if ty == CLOUD_TYPE and not t.startswith(GROUND_TRUTH_PREFIX))
        summary = BagSummary(Path(path), topics, counts, lidar_topics)
        for topic, msgtype in sorted(topics.items()):
            if msgtype not in REPLAYED_TYPES and msgtype != "tf2_msgs/msg/TFMessage" \
                    and not topic.startswith(GROUND_TRUTH_PREFIX):
                summary.notes.append(f"topic '{topic}' ({msgtype}) is not replayed")
        static = [c for c in reader.connections if c.topic == "/tf_static"]
        frames: dict[str, tuple[str, np.ndarray]] = {}
        # An empty connection list would mean 'every message' to rosbags.
        for connection, _, data in (reader.messages(connections=static) if static else ()):
            for transform in reader.deserialize(data, connection.msgtype).transforms:
                t = transform.transform
                frames[transform.child_frame_id] = (
                    transform.header.frame_id,
                    pose_msg_to_matrix(_PoseLike(t.translation, t.rotation)))
    finally:
        reader.close()
    if frames:
        summary.base_frame = next(iter(frames.values()))[0]
    for topic in lidar_topics:
        child = _frame_of_topic(topic)
        if child in frames:
            summary.extrinsics[topic] = frames[child][1]
    return summary


def _frame_of_topic(topic: str) -> str:
    """/lidar/<name>/points -> <name> (the naming convention of recorded and simulated bags)."""
    parts = [p for p in topic.split("/") if p]
    return parts[1] if len(parts) >= 3 and parts[0] == "lidar" else parts[-1] if parts else topic


@dataclass
class _PoseLike:
    position: object
    orientation: object
