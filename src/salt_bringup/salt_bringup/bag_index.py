"""What a bag holds, for planning a replay (pure core, no ROS)."""

from __future__ import annotations

from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from salt_common.bag import BagDamage, is_damaged_mcap, open_reader, read_messages
from salt_common.tf_tree import StaticTfTree, normalise_frame

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
# Types the player republishes besides clouds; anything else is ignored with a note.
REPLAYED_TYPES = {
    CLOUD_TYPE, "sensor_msgs/msg/Imu", "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/NavSatFix",
}
GROUND_TRUTH_PREFIX = "/gt/"
DEFAULT_BASE_FRAME = "base_link"  # the graph's (odometry.base_frame in the graph files)


@dataclass
class BagSummary:
    path: Path
    topics: dict[str, str]  # topic -> msgtype
    counts: dict[str, int]
    lidar_topics: list[str]  # PointCloud2 topics, sorted, ground truth excluded
    extrinsics: dict[str, np.ndarray] = field(default_factory=dict)  # lidar topic -> 4x4 in base frame
    base_frame: str = DEFAULT_BASE_FRAME
    tf_tree: StaticTfTree = field(default_factory=StaticTfTree)  # every /tf_static transform of the bag
    cloud_frames: dict[str, str] = field(default_factory=dict)  # lidar topic -> frame_id of its first cloud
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
    if "/tf_static" in topics:
        for _, _, _, msg in read_messages(path, ["/tf_static"]):
            summary.notes += [f"/tf_static: {refused}" for refused in summary.tf_tree.add_message(msg)]
    summary.cloud_frames = first_frame_ids(path, lidar_topics)
    if summary.tf_tree:
        summary.base_frame = default_base_frame(summary.tf_tree, list(summary.cloud_frames.values()))
        if summary.base_frame != DEFAULT_BASE_FRAME:
            summary.notes.append(f"the bag's /tf_static tree has no '{DEFAULT_BASE_FRAME}': its root "
                                 f"'{summary.base_frame}' is the base frame (odometry.base_frame sets another)")
    summary.extrinsics, _ = lidar_extrinsics(summary, lidar_topics, summary.base_frame)
    return summary


def first_frame_ids(path: str | Path, topics: list[str]) -> dict[str, str]:
    """topic -> header.frame_id of its first message (drivers keep one frame id per topic)."""
    frames: dict[str, str] = {}
    if not topics:
        return frames
    with closing(read_messages(path, topics)) as messages:  # closes the reader on the early stop
        for topic, _, _, msg in messages:
            frames.setdefault(topic, normalise_frame(str(getattr(getattr(msg, "header", None), "frame_id", ""))))
            if len(frames) == len(topics):
                break
    return frames


def default_base_frame(tree: StaticTfTree, sensor_frames: list[str]) -> str:
    """The graph's base frame (base_link) when the tree has it, else the root of the tree holding
    the sensors (a tree rooted in e.g. 'base_footprint' or 'vehicle')."""
    if DEFAULT_BASE_FRAME in tree:
        return DEFAULT_BASE_FRAME
    roots = [tree.root(f) for f in sensor_frames if f in tree] or tree.roots
    return max(sorted(set(roots)), key=roots.count)


def lidar_extrinsics(summary: BagSummary, topics: list[str], base_frame: str
                     ) -> tuple[dict[str, np.ndarray], list[str]]:
    """(topic -> T_base_sensor, notes) for ``topics``: each cloud's frame_id looked up in the bag's
    static TF tree (composing chains such as base_link -> sensor_mount -> velodyne). A frame the tree
    lacks falls back to the old ``/lidar/<name>/points`` -> ``<name>`` naming convention; what is
    left is merged untransformed (identity), which the notes say: merged with wrong extrinsics, a rig's
    clouds silently fall apart (the campus bag, topics renamed: PQ 65.4 -> 40.8)."""
    tree, base = summary.tf_tree, normalise_frame(base_frame)
    extrinsics: dict[str, np.ndarray] = {}
    notes: list[str] = []
    unresolved: list[str] = []
    for topic in topics:
        frame = summary.cloud_frames.get(topic, "")
        if frame == base:
            continue  # the clouds are already in the base frame
        matrix = tree.lookup(base, frame) if frame in tree else None
        named = _frame_of_topic(topic)
        if matrix is None and frame not in tree and named in tree:
            matrix = tree.lookup(base, named)
            if matrix is not None:
                notes.append(f"topic '{topic}': frame_id '{frame}' is not in /tf_static; took the transform of "
                             f"frame '{named}' (named after the topic)")
        if matrix is not None:
            extrinsics[topic] = matrix
            continue
        unresolved.append(topic)
        if not tree and len(topics) == 1:
            continue  # one LiDAR and no TF at all: its frame is the base frame (KITTI's convention)
        if not frame:
            where = "its clouds have no frame_id"
        elif not tree:
            where = f"frame_id '{frame}', and the bag has no /tf_static"
        elif frame in tree:
            where = f"frame_id '{frame}' is not connected to the base frame '{base}' in /tf_static"
        else:
            where = f"frame_id '{frame}' is not in the bag's /tf_static tree (frames: {', '.join(sorted(tree.frames))})"
        notes.append(f"topic '{topic}': {where}; its points are taken as in the base frame '{base}' (identity)")
    if len(topics) > 1 and unresolved:
        notes.append(f"{len(unresolved)} of {len(topics)} LiDARs ({', '.join(unresolved)}) would be merged with "
                     f"identity extrinsics into '{base}': give odometry.lidar_extrinsics in --params (7 numbers "
                     "[x, y, z, qx, qy, qz, qw] per topic) or record their transforms on /tf_static")
    return extrinsics, notes


def _frame_of_topic(topic: str) -> str:
    """/lidar/<name>/points -> <name> (the naming convention of recorded and simulated bags)."""
    parts = [p for p in topic.split("/") if p]
    return parts[1] if len(parts) >= 3 and parts[0] == "lidar" else parts[-1] if parts else topic
