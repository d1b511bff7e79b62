"""Fast conversions between numpy and rclpy messages (imports rclpy message types)."""

from __future__ import annotations

import array
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from salt_common.pointcloud import pointcloud2_layout
from salt_common.transforms import matrix_to_quaternion, pose_msg_to_matrix


def _typed_array(typecode: str, values: np.ndarray) -> array.array:
    """array(typecode) holding a copy of the bytes of ``values`` (one copy: frombytes reads the numpy
    buffer itself; ``tobytes`` first would copy twice, ~27 MB a frame over the graph's messages)."""
    out = array.array(typecode)
    if values.size:
        out.frombytes(memoryview(values).cast("B"))
    return out


def u8_array(data: np.ndarray) -> array.array:
    """array('B') over the bytes of ``data``: the fast path for uint8[] message fields."""
    return _typed_array("B", np.ascontiguousarray(data))


def u32_array(values: np.ndarray) -> array.array:
    return _typed_array("I", np.ascontiguousarray(values, dtype=np.uint32))


def f32_array(values: np.ndarray) -> array.array:
    return _typed_array("f", np.ascontiguousarray(values, dtype=np.float32))


def as_u32(values: Any) -> np.ndarray:
    """Zero-copy numpy view of a uint32[] message field."""
    return np.frombuffer(values, dtype=np.uint32) if len(values) else np.zeros(0, np.uint32)


def stamp_to_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_time(stamp_ns: int) -> Time:
    return Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))


def to_ros_pointcloud2(points: np.ndarray, header: Header) -> PointCloud2:
    layout = pointcloud2_layout(points)
    msg = PointCloud2()
    msg.header = header
    msg.height = layout["height"]
    msg.width = layout["width"]
    msg.fields = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
                  for f in layout["fields"]]
    msg.is_bigendian = layout["is_bigendian"]
    msg.point_step = layout["point_step"]
    msg.row_step = layout["row_step"]
    msg.data = u8_array(layout["data"])
    msg.is_dense = layout["is_dense"]
    return msg


def matrix_to_pose(matrix: np.ndarray) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in matrix[:3, 3])
    (pose.orientation.x, pose.orientation.y, pose.orientation.z,
     pose.orientation.w) = matrix_to_quaternion(matrix[:3, :3])
    return pose


__all__ = [
    "as_u32", "f32_array", "matrix_to_pose", "ns_to_time", "pose_msg_to_matrix", "stamp_to_ns",
    "to_ros_pointcloud2", "u32_array", "u8_array",
]
