"""Live extrinsics (issue 19, item 5): the odometry node reads /tf_static (transient local, as tf2
broadcasts it) and moves each LiDAR's points into base_link by the cloud's frame_id, composing
chains; clouds that come before the transforms wait for them (tf_wait_s), and without any transform
the rig is merged with identity and a warning."""

import os

import numpy as np
import pytest
from ros_helpers import spin_until

from salt_common.tf_tree import transform_matrix

pytest.importorskip("tf2_msgs.msg", reason="tf2_msgs is built by scripts/setup.sh")

S = np.sqrt(0.5)
MOUNT = transform_matrix((1.0, 0.0, 2.0), (0.0, 0.0, S, S))         # base_link -> mount: 90 deg about z
A_IN_MOUNT = transform_matrix((0.5, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))  # mount -> a_optical: 180 deg about x
B_IN_BASE = transform_matrix((0.0, 0.3, 1.0), (0.0, 0.0, 0.0, 1.0))   # base_link -> b_link
TOPICS = ["/front/points", "/rear/points"]


@pytest.fixture
def ros():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from rclpy.context import Context

    from salt_bringup.domain import DomainLease

    lease = DomainLease()  # a domain no other run on this machine holds: no cross-talk
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    yield context
    rclpy.shutdown(context=context)
    lease.release()


def cloud_points(seed: int, n: int = 300) -> np.ndarray:
    rng = np.random.default_rng(seed)
    points = np.zeros(n, dtype=[("x", np.float32), ("y", np.float32), ("z", np.float32),
                                ("intensity", np.float32)])
    points["x"], points["y"], points["z"] = rng.uniform(-10, 10, (3, n)).astype(np.float32)
    points["intensity"] = rng.random(n).astype(np.float32)
    return points


def tf_message(edges):
    from geometry_msgs.msg import TransformStamped

    from salt_common.transforms import matrix_to_quaternion
    from tf2_msgs.msg import TFMessage

    msg = TFMessage()
    for parent, child, matrix in edges:
        stamped = TransformStamped()
        stamped.header.frame_id, stamped.child_frame_id = parent, child
        t = stamped.transform
        t.translation.x, t.translation.y, t.translation.z = (float(v) for v in matrix[:3, 3])
        t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = matrix_to_quaternion(matrix[:3, :3])
        msg.transforms.append(stamped)
    return msg


def run_rig(ros, publish_tf, overrides=(), frames: int = 2):
    """Clouds of two LiDARs (frame ids 'a_optical' and '/b_link') into the odometry node; ``publish_tf``
    (probe, time of the first cloud) may broadcast /tf_static. Returns (node, received scans, sent clouds)."""
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud2

    from salt_aggregation.odometry_node import OdometryNode
    from salt_common.ros_msgs import to_ros_pointcloud2
    from salt_common.ros_stage import data_qos
    from salt_msgs.msg import Scan

    node = OdometryNode(context=ros, parameter_overrides=[
        Parameter("lidar_topics", value=TOPICS), Parameter("odometry_backend", value="none"),
        Parameter("tf_wait_s", value=5.0), *overrides])
    probe = Node("probe", context=ros)
    received: list = []
    probe.create_subscription(Scan, "/salt/scan", received.append, data_qos(50))
    pubs = [probe.create_publisher(PointCloud2, topic, data_qos(50)) for topic in TOPICS]
    executor = SingleThreadedExecutor(context=ros)
    executor.add_node(node)
    executor.add_node(probe)
    spin_until(executor, lambda: all(p.get_subscription_count() >= 1 for p in pubs), 60.0)
    sent = []
    for index in range(frames):
        clouds = [cloud_points(2 * index), cloud_points(2 * index + 1)]
        for pub, points, frame in zip(pubs, clouds, ["a_optical", "/b_link"], strict=True):
            msg = to_ros_pointcloud2(points, PointCloud2().header)
            msg.header.frame_id = frame
            msg.header.stamp.sec = 100 + index
            pub.publish(msg)
        sent.append(clouds)
        if index == 0:
            publish_tf(probe, time.monotonic())
    return node, executor, received, sent


def merged_xyz(scan) -> tuple[np.ndarray, np.ndarray]:
    from salt_common.pointcloud import pointcloud2_to_array

    points = pointcloud2_to_array(scan.cloud)
    return np.stack([points["x"], points["y"], points["z"]], axis=1).astype(float), points["lidar_id"]


def expected(clouds, transforms) -> list[np.ndarray]:
    out = []
    for points, matrix in zip(clouds, transforms, strict=True):
        xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(float)
        out.append(xyz @ matrix[:3, :3].T + matrix[:3, 3])
    return out


def test_late_tf_static_from_two_broadcasters_moves_each_lidar_by_its_frame_id(ros):
    from salt_common.ros_stage import tf_static_qos

    holders = []

    def publish_tf(probe, _):
        from tf2_msgs.msg import TFMessage

        # after the first clouds, from two broadcasters (robot_state_publisher, a driver), latched
        for edges in ([("base_link", "mount", MOUNT), ("mount", "a_optical", A_IN_MOUNT)],
                      [("base_link", "b_link", B_IN_BASE)]):
            pub = probe.create_publisher(TFMessage, "/tf_static", tf_static_qos())
            pub.publish(tf_message(edges))
            holders.append(pub)

    node, executor, received, sent = run_rig(ros, publish_tf)
    spin_until(executor, lambda: len(received) == 2, 60.0)
    for scan, clouds in zip(received, sent, strict=True):
        xyz, lidar = merged_xyz(scan)
        front, rear = expected(clouds, [MOUNT @ A_IN_MOUNT, B_IN_BASE])
        np.testing.assert_allclose(xyz[lidar == 0], front, atol=1e-4)
        np.testing.assert_allclose(xyz[lidar == 1], rear, atol=1e-4)
    assert not node.tf_gave_up
    node.destroy_node()


def test_without_tf_static_the_rig_is_merged_with_identity_after_the_wait(ros):
    node, executor, received, sent = run_rig(ros, lambda *_: None, overrides=[])
    node.tf.wait_s = 0.5
    spin_until(executor, lambda: len(received) == 2, 60.0)
    assert node.tf_gave_up
    xyz, lidar = merged_xyz(received[0])
    np.testing.assert_allclose(xyz[lidar == 0], expected(sent[0], [np.eye(4), np.eye(4)])[0], atol=1e-5)
    node.destroy_node()


def test_given_extrinsics_win_and_tf_static_is_not_read(ros):
    from rclpy.parameter import Parameter

    flat = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] * 2
    node, executor, received, sent = run_rig(ros, lambda *_: None,
                                             overrides=[Parameter("lidar_extrinsics", value=flat)])
    spin_until(executor, lambda: len(received) == 2, 60.0)
    assert not node.tf_live
    xyz, lidar = merged_xyz(received[1])
    lift = transform_matrix((0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(xyz[lidar == 1], expected(sent[1], [lift, lift])[1], atol=1e-5)
    node.destroy_node()
