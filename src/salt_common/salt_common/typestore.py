"""rosbags typestore with the salt_msgs types, and builders for common messages.

The .msg text registered here is the same text rosidl builds into ``salt_msgs``,
so bags written without ROS decode in rclpy subscribers and vice versa.
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg
from rosbags.typesys import get_typestore as _rosbags_typestore

from salt_common.pointcloud import pointcloud2_layout

SALT_MSG_NAMES = (
    "Scan", "Superframe", "PseudoImage", "SkippedFrame", "PointLabels", "StreamEnd", "FrameAck",
)


def salt_msg_dir() -> Path:
    """Folder with the salt_msgs .msg files (installed share dir, else the source tree)."""
    candidates = [
        Path(sys.prefix) / "share" / "salt_msgs" / "msg",
        Path(__file__).resolve().parents[2] / "salt_msgs" / "msg",
    ]
    for candidate in candidates:
        if (candidate / "PointLabels.msg").is_file():
            return candidate
    raise FileNotFoundError(f"salt_msgs .msg files not found in {[str(c) for c in candidates]}")


@lru_cache(maxsize=1)
def get_typestore() -> Any:
    """The ROS 2 Jazzy typestore plus every salt_msgs type."""
    store = _rosbags_typestore(Stores.ROS2_JAZZY)
    folder = salt_msg_dir()
    types: dict[str, Any] = {}
    for name in SALT_MSG_NAMES:
        types.update(get_types_from_msg((folder / f"{name}.msg").read_text(), f"salt_msgs/msg/{name}"))
    store.register(types)
    return store


def msg_class(msgtype: str) -> Any:
    return get_typestore().types[msgtype]


def ns_to_stamp(stamp_ns: int) -> Any:
    Time = msg_class("builtin_interfaces/msg/Time")
    return Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))


def stamp_to_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def make_header(stamp_ns: int, frame_id: str) -> Any:
    return msg_class("std_msgs/msg/Header")(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def make_pointcloud2(points: np.ndarray, stamp_ns: int, frame_id: str) -> Any:
    """A rosbags PointCloud2 holding ``points`` (structured array)."""
    layout = pointcloud2_layout(points)
    PointField = msg_class("sensor_msgs/msg/PointField")
    fields = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
              for f in layout.pop("fields")]
    return msg_class("sensor_msgs/msg/PointCloud2")(
        header=make_header(stamp_ns, frame_id), fields=fields, **layout)


def make_point_labels(labels: np.ndarray, stamp_ns: int, frame_id: str, frame_index: int,
                      source_topic: str, encoding: str) -> Any:
    """A rosbags salt_msgs/PointLabels aligned with the cloud stamped ``stamp_ns``."""
    return msg_class("salt_msgs/msg/PointLabels")(
        header=make_header(stamp_ns, frame_id),
        frame_index=int(frame_index),
        source_topic=source_topic,
        source_stamp=ns_to_stamp(stamp_ns),
        encoding=encoding,
        labels=np.ascontiguousarray(labels, dtype=np.uint32),
    )


def pose_msg(matrix: np.ndarray) -> Any:
    """geometry_msgs/Pose from a 4x4 homogeneous matrix."""
    from salt_common.transforms import matrix_to_quaternion

    qx, qy, qz, qw = matrix_to_quaternion(matrix[:3, :3])
    Point = msg_class("geometry_msgs/msg/Point")
    Quaternion = msg_class("geometry_msgs/msg/Quaternion")
    return msg_class("geometry_msgs/msg/Pose")(
        position=Point(x=float(matrix[0, 3]), y=float(matrix[1, 3]), z=float(matrix[2, 3])),
        orientation=Quaternion(x=qx, y=qy, z=qz, w=qw),
    )


TF_MESSAGE = "tf2_msgs/msg/TFMessage"


def tf_message(transforms: list[tuple[str, str, int, np.ndarray]]) -> Any:
    """tf2_msgs/TFMessage (rosbags) from (parent frame, child frame, stamp ns, 4x4 child pose in parent)."""
    from salt_common.transforms import matrix_to_quaternion

    Vector3 = msg_class("geometry_msgs/msg/Vector3")
    Quaternion = msg_class("geometry_msgs/msg/Quaternion")
    out = []
    for parent, child, stamp_ns, matrix in transforms:
        qx, qy, qz, qw = matrix_to_quaternion(np.asarray(matrix)[:3, :3])
        x, y, z = (float(v) for v in np.asarray(matrix)[:3, 3])
        out.append(msg_class("geometry_msgs/msg/TransformStamped")(
            header=make_header(stamp_ns, parent), child_frame_id=child,
            transform=msg_class("geometry_msgs/msg/Transform")(translation=Vector3(x=x, y=y, z=z),
                                                               rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))))
    return msg_class(TF_MESSAGE)(transforms=out)
