"""The graph's topic names, in one place (every node's defaults and the launcher's wiring read them).

A stage's end of stream goes out on ``end_topic(<its output>)`` (``ros_stage.end_topic``: ``.../end``).
"""

from __future__ import annotations

__all__ = ["ACK", "GROUND_LABELS", "LABELED_CLOUD", "LABELS", "LIDAR_LABELS_PREFIX", "LIDAR_ONLY_LABELS", "ODOMETRY",
           "PATH", "PLAYER", "PSEUDO_IMAGE", "READY", "SCAN", "SCAN_SPLIT", "SUPERFRAME", "WRITER", "end_of"]

SCAN = "/salt/scan"  # salt_msgs/Scan: the merged cloud of a frame with its pose (odometry)
SCAN_SPLIT = "/salt/scan_split"  # the same Scan with the uint8 `ground` field (ground_split)
GROUND_LABELS = "/salt/ground_labels"  # salt_msgs/PointLabels: ground region ids (ground_cluster)
SUPERFRAME = "/salt/superframe"  # salt_msgs/Superframe (superframe)
PSEUDO_IMAGE = "/salt/pseudo_image"  # salt_msgs/PseudoImage, one per pseudo-camera (pseudo_camera)
LABELS = "/salt/labels"  # salt_msgs/PointLabels on the merged cloud (segmentation / baseline)
# with cameras (salt_camera): the LiDAR path's labels, which the camera stage refines into LABELS
LIDAR_ONLY_LABELS = "/salt/lidar_only_labels"
LIDAR_LABELS_PREFIX = "/salt/labels/"  # + LiDAR name: PointLabels aligned with that LiDAR's raw cloud (writer)
LABELED_CLOUD = "/salt/labeled_cloud"  # PointCloud2 with a `label` field, for RViz / Foxglove (writer)
ODOMETRY = "/salt/odometry"  # nav_msgs/Odometry (odometry)
PATH = "/salt/path"  # nav_msgs/Path (odometry)
ACK = "/salt/ack"  # salt_msgs/FrameAck: a frame is written (writer -> player, odometry's in-flight window)
READY = "/salt/ready"  # std_msgs/String: a node's publishers are matched (the player starts then)
PLAYER = "/salt/player"  # the player's stream (its end: end_of(PLAYER))
WRITER = "/salt/writer"  # the writer's stream (its end: end_of(WRITER))


def end_of(topic: str) -> str:
    """The end-of-stream topic of a stream (salt_msgs/StreamEnd)."""
    return topic.rstrip("/") + "/end"
