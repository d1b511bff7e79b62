"""What a bag holds, for planning a replay (pure core, no ROS)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from salt_common.bag import BagDamage, is_damaged_mcap, open_reader, read_messages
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
    """Topics, counts, LiDAR topics and static extrinsics (from /tf_static) of a bag.

    A damaged MCAP file (truncated, corrupt chunk) is summarised from what can be
    salvaged, and the damage is listed in ``notes``.
    """
    topics: dict[str, str] = {}
    counts: dict[str, int] = {}
    damage = BagDamage()
    if is_damaged_mcap(path):
        for topic, msgtype, _, _ in read_messages(path, raw=True, damage=damage):
            topics[topic] = msgtype
            counts[topic] = counts.get(topic, 0) + 1
    else:
        reader = open_reader(path)
        try:
            for c in reader.connections:
                topics[c.topic] = c.msgtype
                counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
        finally:
            reader.close()
    lidar_topics = sorted(t for t, ty in topics.items() if ty == CLOUD_TYPE and not t.startswith(GROUND_TRUTH_PREFIX))
    summary = BagSummary(Path(path), topics, counts, lidar_topics, notes=list(damage))
    for topic, msgtype in sorted(topics.items()):
        if msgtype not in REPLAYED_TYPES and msgtype != "tf2_msgs/msg/TFMessage" \
                and not topic.startswith(GROUND_TRUTH_PREFIX):
            summary.notes.append(f"topic '{topic}' ({msgtype}) is not replayed (ignored)")
    frames: dict[str, tuple[str, np.ndarray]] = {}
    if "/tf_static" in topics:
        for _, _, _, msg in read_messages(path, ["/tf_static"]):
            for transform in msg.transforms:
                t = transform.transform
                frames[transform.child_frame_id] = (
                    transform.header.frame_id, pose_msg_to_matrix(_PoseLike(t.translation, t.rotation)))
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
