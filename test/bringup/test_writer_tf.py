"""labels.mcap carries the TF that relates the labelled cloud (base frame) to the raw clouds (sensor
frames) and to the odometry frame, so Foxglove overlays them: /tf_static from the odometry's
extrinsics, /tf from each frame's pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ros_helpers import spin_until


def test_labels_mcap_has_tf_static_and_tf(tmp_path: Path) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Header

    from salt_aggregation.merge import MERGED_DTYPE
    from salt_bringup.domain import DomainLease
    from salt_bringup.writer_node import WriterNode
    from salt_common.bag import read_messages
    from salt_common.pointcloud import structured
    from salt_common.ros_msgs import matrix_to_pose, ns_to_time, to_ros_pointcloud2, u32_array
    from salt_msgs.msg import PointLabels, Scan

    topics = ["/lidar/front/points", "/lidar/rear/points"]

    def scan(index: int) -> Scan:
        header = Header(frame_id="base_link", stamp=ns_to_time(1_000_000_000 * (index + 1)))
        points = np.zeros(10, MERGED_DTYPE)
        points["x"] = np.arange(10, dtype=np.float32)
        points["point_index"] = np.arange(10) % 5
        points["lidar_id"] = np.arange(10) // 5
        raw = [to_ros_pointcloud2(structured(x=np.zeros(5, np.float32), y=np.zeros(5, np.float32),
                                             z=np.zeros(5, np.float32)),
                                  Header(frame_id=name, stamp=header.stamp)) for name in ("front", "rear")]
        pose = np.eye(4)
        pose[0, 3] = 2.0 * index
        return Scan(header=header, frame_index=index, cloud=to_ros_pointcloud2(points, header), source_topics=topics,
                    source_stamps=[header.stamp] * 2, source_point_counts=[5, 5], raw_clouds=raw,
                    odom_frame_id="odom", pose_valid=True, pose=matrix_to_pose(pose))

    lease = DomainLease()
    rclpy.init(args=["salt", "--ros-args", "-p", f"out_dir:={tmp_path / 'run'}", "-p", "write_kitti:=false",
                     "-p", "end_timeout_s:=0.0"], domain_id=lease.domain_id)
    try:
        writer = WriterNode()
        odometry = Node("odometry")  # what the writer asks: the odometry's own parameters
        odometry.declare_parameter("lidar_topics", topics)
        odometry.declare_parameter("lidar_extrinsics", [1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0,
                                                        -1.0, 0.0, 2.0, 0.0, 0.0, 1.0, 0.0])  # rear: yaw 180
        executor = SingleThreadedExecutor()
        executor.add_node(writer)
        executor.add_node(odometry)
        spin_until(executor, lambda: writer.extrinsics is not None, timeout_s=60.0)
        for index in range(3):
            writer.on_scan(scan(index))
            writer.on_labels(PointLabels(frame_index=index, encoding="segment_id",
                                         labels=u32_array(np.arange(10, dtype=np.uint32))))
        writer.destroy_node()
        odometry.destroy_node()
    finally:
        rclpy.shutdown()
        lease.release()
    messages = list(read_messages(tmp_path / "run" / "labels.mcap", ["/tf_static", "/tf"]))
    static = [m for t, _, _, m in messages if t == "/tf_static"]
    assert len(static) == 1
    frames = {t.child_frame_id: t for t in static[0].transforms}
    assert sorted(frames) == ["front", "rear"]
    assert {t.header.frame_id for t in frames.values()} == {"base_link"}
    front, rear = frames["front"].transform, frames["rear"].transform
    assert (front.translation.x, front.translation.z, front.rotation.w) == (1.0, 2.0, 1.0)
    assert rear.translation.x == -1.0 and abs(rear.rotation.z) == 1.0
    tf = [(stamp, m.transforms[0]) for t, _, stamp, m in messages if t == "/tf"]
    assert [stamp for stamp, _ in tf] == [1_000_000_000, 2_000_000_000, 3_000_000_000]
    assert all(t.header.frame_id == "odom" and t.child_frame_id == "base_link" for _, t in tf)
    assert [t.transform.translation.x for _, t in tf] == [0.0, 2.0, 4.0]
    assert [t.header.stamp.sec for _, t in tf] == [1, 2, 3]


def test_writer_stopped_before_its_first_frame_leaves_no_partial_mcap(tmp_path: Path) -> None:
    """Ctrl-C during start-up used to leave labels.mcap.partial/ with an 8-byte MCAP: the bag opens at
    the first frame now, and a run stopped before it gets an empty, valid labels.mcap."""
    import rclpy

    from salt_bringup.domain import DomainLease
    from salt_bringup.writer_node import WriterNode
    from salt_common.bag import list_topics

    lease = DomainLease()
    rclpy.init(args=["salt", "--ros-args", "-p", f"out_dir:={tmp_path / 'run'}", "-p", "odometry_node:=''"],
               domain_id=lease.domain_id)
    try:
        writer = WriterNode()
        assert not (tmp_path / "run" / "labels.mcap.partial").exists()
        writer.destroy_node()
    finally:
        rclpy.shutdown()
        lease.release()
    assert list_topics(tmp_path / "run" / "labels.mcap") == {}
    assert not (tmp_path / "run" / "labels.mcap.partial").exists()


def test_salt_label_copies_the_rigs_extrinsics_into_labels_mcap(tmp_path: Path) -> None:
    """Through the real graph: the writer asks the odometry for the extrinsics it merged with."""
    import json
    import subprocess
    import sys

    from salt_common.bag import read_messages

    bag = Path(__file__).resolve().parents[2] / "bags" / "campus3.mcap"  # three LiDARs, /tf_static
    run = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "salt_bringup.cli", "label", str(bag), "--out", str(run),
                             "--graph", "baseline"], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]

    def static(path: Path) -> dict:
        out = {}
        for _, _, _, msg in read_messages(path, ["/tf_static"]):
            for t in msg.transforms:
                v, q = t.transform.translation, t.transform.rotation
                out[t.child_frame_id] = (t.header.frame_id, *np.round([v.x, v.y, v.z, q.x, q.y, q.z, q.w], 6))
        return out

    assert static(run / "labels.mcap") == static(bag) and len(static(bag)) == 3
    frames = json.loads((run / "run.json").read_text())["frames_out"]
    tf = [m.transforms[0] for _, _, _, m in read_messages(run / "labels.mcap", ["/tf"])]
    assert len(tf) == frames and {(t.header.frame_id, t.child_frame_id) for t in tf} == {("odom", "base_link")}
