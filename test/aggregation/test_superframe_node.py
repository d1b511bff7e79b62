"""Superframe node parameters, and the split -> cluster / superframe nodes end to end in one process."""

import os

import numpy as np
import pytest
from ros_helpers import spin_until

from salt_aggregation import superframe_node
from salt_common.params import ParameterValueError


def defaults() -> dict:
    return {spec.name: spec.default for spec in superframe_node.PARAMS}


def test_superframe_parameters():
    config = superframe_node.stage_config(defaults())
    assert (config.window_frames, config.voxel_size_m, config.half_window) == (7, 0.2, 3)
    spec = {s.name: s for s in superframe_node.PARAMS}
    with pytest.raises(ParameterValueError, match="'superframe.window_frames'.*below the minimum"):
        spec["window_frames"].validate(0, "superframe")
    with pytest.raises(ParameterValueError, match="'superframe.voxel_size_m'.*above the maximum"):
        spec["voxel_size_m"].validate(50.0, "superframe")
    assert all(s.description for s in superframe_node.PARAMS)


def synthetic_scan(index: int, n: int = 12000, seed: int = 0):
    """Flat ground 1.73 m below the base frame plus a box and a wall, robot 1 m further each frame."""
    from salt_aggregation.merge import MERGED_DTYPE

    rng = np.random.default_rng(seed + index)
    n_ground = n * 2 // 3
    radius = 3.0 + 17.0 * np.sqrt(rng.random(n_ground))
    angle = rng.random(n_ground) * 2 * np.pi
    ground = np.stack([radius * np.cos(angle), radius * np.sin(angle), np.full(n_ground, -1.73)], 1)
    box = rng.uniform([6, -2, -1.5], [8, 2, 0.0], (n - n_ground - 500, 3)) - [index, 0, 0]
    wall = np.stack([rng.uniform(-10, 10, 500), np.full(500, 12.0), rng.uniform(-1.7, 2.0, 500)], 1)
    xyz = np.concatenate([ground, box, wall])
    points = np.zeros(len(xyz), MERGED_DTYPE)
    points["x"], points["y"], points["z"] = xyz.T.astype(np.float32)
    points["intensity"] = rng.random(len(xyz))
    points["point_index"] = np.arange(len(xyz))
    return points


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


def test_nodes_end_to_end(ros):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from salt_common.pointcloud import field_as, pointcloud2_to_array
    from salt_common.ros_msgs import matrix_to_pose, to_ros_pointcloud2
    from salt_common.ros_stage import control_qos, data_qos
    from salt_ground.ground_cluster_node import GroundClusterNode
    from salt_ground.ground_split_node import GroundSplitNode
    from salt_msgs.msg import PointLabels, Scan, StreamEnd
    from salt_msgs.msg import Superframe as SuperframeMsg

    n_frames = 5
    stages = [
        GroundSplitNode(context=ros, parameter_overrides=[Parameter("sensor_height_m", value=1.73)]),
        GroundClusterNode(context=ros, parameter_overrides=[Parameter("regions.max_regions", value=4)]),
        superframe_node.SuperframeNode(context=ros, parameter_overrides=[Parameter("window_frames", value=3)]),
    ]
    probe = Node("probe", context=ros)
    received: dict[str, list] = {k: [] for k in ("split", "labels", "superframes", "ends")}
    scan_pub = probe.create_publisher(Scan, "/salt/scan", data_qos(50))
    end_pub = probe.create_publisher(StreamEnd, "/salt/scan/end", control_qos())
    probe.create_subscription(Scan, "/salt/scan_split", received["split"].append, data_qos(50))
    probe.create_subscription(PointLabels, "/salt/ground_labels", received["labels"].append, data_qos(50))
    probe.create_subscription(SuperframeMsg, "/salt/superframe", received["superframes"].append, data_qos(50))
    for topic in ("/salt/ground_labels/end", "/salt/superframe/end"):
        probe.create_subscription(StreamEnd, topic, received["ends"].append, control_qos())
    executor = SingleThreadedExecutor(context=ros)
    for node in [*stages, probe]:
        executor.add_node(node)

    spin_until(executor, lambda: scan_pub.get_subscription_count() >= 1 and end_pub.get_subscription_count() >= 1)
    sent = []
    for index in range(n_frames):
        points = synthetic_scan(index)
        pose = np.eye(4)
        pose[0, 3] = float(index)
        scan = Scan()
        scan.header.frame_id = "base_link"
        scan.header.stamp.sec = index
        scan.frame_index = index
        scan.cloud = to_ros_pointcloud2(points, scan.header)
        scan.source_topics = ["/lidar/top/points"]
        scan.raw_clouds = [to_ros_pointcloud2(points, scan.header)]  # the writer's; not forwarded by the split
        scan.pose = matrix_to_pose(pose)
        scan.pose_valid = True
        scan_pub.publish(scan)
        sent.append(points)
    end = StreamEnd(sender="probe", frames_sent=n_frames, topics=["/salt/scan"], counts=[n_frames])
    end_pub.publish(end)
    spin_until(executor, lambda: len(received["ends"]) == 2)

    assert [m.frame_index for m in received["split"]] == list(range(n_frames))
    assert [m.frame_index for m in received["labels"]] == list(range(n_frames))
    assert [m.frame_index for m in received["superframes"]] == list(range(n_frames))
    assert sorted(m.frames_sent for m in received["ends"]) == [n_frames, n_frames]
    for split, labels, superframe, points in zip(received["split"], received["labels"],
                                                  received["superframes"], sent, strict=True):
        cloud = pointcloud2_to_array(split.cloud)
        ground = field_as(cloud, "ground", np.uint8)
        assert list(split.source_topics) == ["/lidar/top/points"] and len(split.raw_clouds) == 0
        np.testing.assert_array_equal(cloud["x"], points["x"])  # the original fields untouched
        truth_ground = points["z"] < -1.72
        # random (not ring-shaped) points: a loose check, the split itself is tested elsewhere
        assert np.mean(ground[truth_ground] == 1) > 0.85 and np.mean(ground[~truth_ground] == 0) > 0.9
        ids = np.frombuffer(labels.labels, dtype=np.uint32)
        assert labels.encoding == "segment_id" and len(ids) == len(points)
        assert np.all(ids[ground == 0] == 0) and np.all((ids[ground == 1] >= 1) & (ids[ground == 1] <= 4))
        point_voxel = np.frombuffer(superframe.point_voxel, dtype=np.uint32)
        assert len(point_voxel) == len(points)
        assert np.all(point_voxel[ground != 0] == 0xFFFFFFFF)
        n_voxels = superframe.voxels.width * superframe.voxels.height
        assert np.all(point_voxel[ground == 0] < n_voxels)
        voxels = pointcloud2_to_array(superframe.voxels)
        assert set(voxels.dtype.names) == {"x", "y", "z", "intensity", "count"}
        assert superframe.voxel_size_m == pytest.approx(0.2)
    assert list(received["superframes"][0].member_frames) == [0, 1]
    assert list(received["superframes"][-1].member_frames) == [3, 4]
    for node in [*stages, probe]:
        executor.remove_node(node)
        node.destroy_node()


@pytest.mark.parametrize("argument,name", [("window_frames:=0", "superframe.window_frames"),
                                           ("voxel_size_m:=-1.0", "superframe.voxel_size_m")])
def test_main_refuses_a_bad_parameter_at_start(argument, name, capsys):
    assert superframe_node.main(["node", "--ros-args", "-p", argument]) == 2
    assert name in capsys.readouterr().err
