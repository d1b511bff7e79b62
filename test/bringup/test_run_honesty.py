"""Honest run reports (issue 19 item 7): clouds the player sent that never reached the odometry are
counted in run.json (with --no-lockstep, 160 sent and 91 in read as a complete run of 91 frames)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def test_clouds_lost_between_player_and_odometry_are_counted_and_the_run_is_not_complete(tmp_path: Path) -> None:
    import rclpy
    from std_msgs.msg import Header

    from salt_aggregation.merge import MERGED_DTYPE
    from salt_bringup.domain import DomainLease
    from salt_bringup.writer_node import WriterNode
    from salt_common.pointcloud import structured
    from salt_common.ros_msgs import ns_to_time, to_ros_pointcloud2, u32_array
    from salt_msgs.msg import PointLabels, Scan, StreamEnd

    n, topic = 100, "/lidar/hdl64/points"

    def scan(index: int) -> Scan:
        header = Header(frame_id="base_link", stamp=ns_to_time(1_000_000_000 * (index + 1)))
        points = np.zeros(n, MERGED_DTYPE)
        points["point_index"] = np.arange(n)
        raw = to_ros_pointcloud2(structured(x=points["x"], y=points["y"], z=points["z"]),
                                 Header(frame_id="hdl64", stamp=header.stamp))
        return Scan(header=header, frame_index=index, cloud=to_ros_pointcloud2(points, header), source_topics=[topic],
                    source_stamps=[header.stamp], source_point_counts=[n], raw_clouds=[raw], odom_frame_id="odom",
                    pose_valid=True, warnings=[f"frame {index}: duplicate stamp 5 ns (the same as frame 0)"] * index)

    lease = DomainLease()
    rclpy.init(args=["salt", "--ros-args", "-p", f"out_dir:={tmp_path / 'run'}", "-p", "odometry_node:=''"],
               domain_id=lease.domain_id)
    try:
        writer = WriterNode()
        for index in range(2):
            writer.on_scan(scan(index))
            writer.on_labels(PointLabels(frame_index=index, encoding="segment_id",
                                         labels=u32_array(np.full(n, 1001, np.uint32))))
        writer.on_scan_end(StreamEnd(sender="odometry", frames_sent=2, topics=["/salt/scan", StreamEnd.DROPPED_FRAMES,
                                     StreamEnd.LOST_PREFIX + topic], counts=[2, 0, 69]))
        writer.finish(2)
        writer.destroy_node()
    finally:
        rclpy.shutdown()
        lease.release()
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["clouds_lost"] == {topic: 69}
    assert summary["complete"] is False and summary["frames_out"] == 2
    assert any(f"69 clouds of '{topic}' that the player sent never reached the odometry" in p
               for p in summary["problems"])
    assert any("duplicate stamp" in p for p in summary["problems"])  # the odometry's stamp checks reach run.json
