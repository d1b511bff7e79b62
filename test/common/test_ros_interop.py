"""The same bytes in rclpy and rosbags: salt_msgs types, PointCloud2 through both."""

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from salt_common.pointcloud import pointcloud2_to_array, structured
from salt_common.ros_msgs import as_u32, to_ros_pointcloud2, u32_array
from salt_common.typestore import get_typestore, make_point_labels, make_pointcloud2


def test_rosbags_point_labels_decode_in_rclpy():
    from salt_msgs.msg import PointLabels

    store = get_typestore()
    msg = make_point_labels(np.arange(7), 123, "hdl64", 4, "/lidar/hdl64/points", "semantic_kitti")
    decoded = deserialize_message(bytes(store.serialize_cdr(msg, "salt_msgs/msg/PointLabels")), PointLabels)
    assert decoded.frame_index == 4 and decoded.source_topic == "/lidar/hdl64/points"
    np.testing.assert_array_equal(as_u32(decoded.labels), np.arange(7))


def test_rclpy_scan_decodes_in_rosbags():
    from salt_msgs.msg import Scan

    scan = Scan()
    scan.frame_index = 9
    scan.source_topics = ["/lidar/a/points"]
    points = structured(x=np.arange(3, dtype=np.float32), y=np.zeros(3, np.float32), z=np.ones(3, np.float32))
    scan.cloud = to_ros_pointcloud2(points, scan.header)
    decoded = get_typestore().deserialize_cdr(bytes(serialize_message(scan)), "salt_msgs/msg/Scan")
    assert decoded.frame_index == 9
    np.testing.assert_array_equal(pointcloud2_to_array(decoded.cloud)["x"], [0, 1, 2])


def test_rosbags_cloud_decodes_in_rclpy():
    from sensor_msgs.msg import PointCloud2

    points = structured(x=np.arange(4, dtype=np.float32), y=np.zeros(4, np.float32), z=np.zeros(4, np.float32),
                        ring=np.arange(4, dtype=np.uint16))
    cdr = get_typestore().serialize_cdr(make_pointcloud2(points, 5, "a"), "sensor_msgs/msg/PointCloud2")
    back = pointcloud2_to_array(deserialize_message(bytes(cdr), PointCloud2))
    np.testing.assert_array_equal(back["ring"], np.arange(4))


def test_u32_array_round_trip():
    values = np.array([0, 1, 2**32 - 1], np.uint32)
    np.testing.assert_array_equal(as_u32(u32_array(values)), values)
