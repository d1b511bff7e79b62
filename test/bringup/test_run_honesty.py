"""Honest run reports (issue 19 item 7): clouds the player sent that never reached the odometry are
counted in run.json (with --no-lockstep, 160 sent and 91 in read as a complete run of 91 frames)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from ros_helpers import single_lidar_scan


def test_clouds_lost_between_player_and_odometry_are_counted_and_the_run_is_not_complete(tmp_path: Path) -> None:
    import rclpy

    from salt_bringup.domain import DomainLease
    from salt_bringup.writer_node import WriterNode
    from salt_common.ros_msgs import u32_array
    from salt_msgs.msg import PointLabels, Scan, StreamEnd

    n, topic = 100, "/lidar/hdl64/points"

    def scan(index: int) -> Scan:
        stamp_problems = [f"frame {index}: duplicate stamp 5 ns (the same as frame 0)"] * index
        return single_lidar_scan(index, n, topic, warnings=stamp_problems)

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
