"""Overload: input faster than the graph. Without lockstep the odometry's overload_policy
drop_oldest keeps at most max_queued_frames waiting and in_flight_frames unacknowledged; every frame
it drops is logged with its stamp, topic and reason and listed in run.json, so frames in == labels
out + skipped frames, exactly. With lockstep (the `salt label` default) the policy is block and
nothing is dropped, however small the queue. Run alone with `pytest -m faults`."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from salt_common.bag import read_messages

pytestmark = pytest.mark.faults
BAG = Path(__file__).resolve().parents[2] / "bags" / "urban64.mcap"
PRIMARY = "/lidar/hdl64/points"
SMALL_QUEUES = "odometry:\n  ros__parameters:\n    max_queued_frames: 2\n    in_flight_frames: 2\n"


def label(tmp_path: Path, *extra: str) -> tuple[subprocess.CompletedProcess, Path]:
    params = tmp_path / "small_queues.yaml"
    params.write_text(SMALL_QUEUES)
    run = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "salt_bringup.cli", "label", str(BAG), "--out", str(run),
                             "--graph", "baseline", "--params", str(params), "--stall-timeout", "60", *extra],
                            capture_output=True, text=True, timeout=120)
    return result, run


def stamps(path: Path, topic: str) -> list[int]:
    return [stamp for _, _, stamp, _ in read_messages(path, [topic])]


def test_drop_oldest_lists_every_dropped_frame(tmp_path):
    if not BAG.exists():
        pytest.skip(f"demo bag {BAG} missing (bags/make_demo_bags.sh)")
    # 20 frames in about 0.1 s of wall time: far faster than KISS-ICP and the labeler.
    result, run = label(tmp_path, "--no-lockstep", "--rate", "20")
    assert result.returncode == 0, result.stderr  # a drop by policy is listed, not a failure
    assert yaml.safe_load((run / "params.yaml").read_text())["odometry"]["ros__parameters"][
        "overload_policy"] == "drop_oldest"
    summary = json.loads((run / "run.json").read_text())
    bag_stamps = stamps(BAG, PRIMARY)
    skipped = summary["skipped_frames"]
    assert summary["player_messages"][PRIMARY] == summary["frames_in"] == len(bag_stamps) == 20
    assert summary["frames_dropped"] == len(skipped) >= 1
    assert summary["frames_out"] + len(skipped) == summary["frames_in"]
    assert summary["complete"] is False
    for entry in skipped:
        assert entry["stage"] == "odometry" and entry["topics"] == [PRIMARY]
        assert "overload_policy drop_oldest" in entry["reason"] and "max_queued_frames 2" in entry["reason"]
        assert 0 <= entry["before_frame"] < summary["frames_out"]
    # Every frame of the bag is accounted for exactly once: labelled (its labeled cloud is in the
    # output MCAP, stamped like the frame) or listed as skipped.
    written = stamps(run / "labels.mcap", "/salt/labeled_cloud")
    assert len(written) == summary["frames_out"]
    assert sorted(written + [e["stamp_ns"] for e in skipped]) == sorted(bag_stamps)
    assert any("frames not labelled, listed in skipped_frames" in p for p in summary["problems"])
    log = (run / "logs" / "odometry.log").read_text()
    assert "overload_policy drop_oldest: at most 2 frames wait here" in log
    drop_lines = [line for line in log.splitlines() if "WARN" in line and "skipped frame stamped" in line]
    assert len(drop_lines) == len(skipped)
    assert all(f"stamped {e['stamp_ns']} ns (topics '{PRIMARY}')" in line for e, line in zip(skipped, drop_lines,
                                                                                             strict=True))
    assert f"{len(skipped)} dropped so far" in drop_lines[-1]
    assert f"{len(skipped)} frames dropped by overload_policy drop_oldest" in log


def test_lockstep_blocks_and_drops_nothing(tmp_path):
    if not BAG.exists():
        pytest.skip(f"demo bag {BAG} missing (bags/make_demo_bags.sh)")
    result, run = label(tmp_path)
    assert result.returncode == 0, result.stderr
    assert yaml.safe_load((run / "params.yaml").read_text())["odometry"]["ros__parameters"][
        "overload_policy"] == "block"
    summary = json.loads((run / "run.json").read_text())
    assert summary["frames_in"] == summary["frames_out"] == 20 and summary["complete"] is True
    assert summary["frames_dropped"] == 0 and summary["skipped_frames"] == []
    log = (run / "logs" / "odometry.log").read_text()
    assert "overload_policy block" in log and "Live input cannot be blocked" in log
    assert "skipped frame" not in log


def test_writer_lists_drops_and_frames_that_never_arrived(tmp_path):
    """The writer in-process, fed by hand: frame 1 never arrives (a gap), frame 2 carries (as a
    salt_msgs/SkippedFrame) one frame the odometry dropped, and the odometry's end says it dropped two
    (one notice lost)."""
    import numpy as np
    import rclpy
    from std_msgs.msg import Header

    from salt_aggregation.merge import MERGED_DTYPE
    from salt_bringup.domain import DomainLease
    from salt_bringup.writer_node import WriterNode
    from salt_common.pointcloud import structured
    from salt_common.ros_msgs import ns_to_time, to_ros_pointcloud2, u32_array
    from salt_msgs.msg import PointLabels, Scan, SkippedFrame, StreamEnd

    def scan(index: int, warnings: list[str], skipped: list[SkippedFrame]) -> Scan:
        stamp = 1_000_000_000 * (index + 1)
        header = Header(frame_id="base_link", stamp=ns_to_time(stamp))
        points = np.zeros(50, MERGED_DTYPE)
        points["x"] = np.arange(50, dtype=np.float32) + 1.0
        points["point_index"] = np.arange(50)
        raw_points = structured(x=points["x"], y=points["y"], z=points["z"], intensity=points["intensity"])
        raw = to_ros_pointcloud2(raw_points, Header(frame_id="hdl64", stamp=header.stamp))
        return Scan(header=header, frame_index=index, cloud=to_ros_pointcloud2(points, header),
                    source_topics=[PRIMARY], source_stamps=[header.stamp], source_point_counts=[50],
                    raw_clouds=[raw], odom_frame_id="odom", pose_valid=True, warnings=warnings,
                    skipped_before=skipped)

    def labels(index: int) -> PointLabels:
        return PointLabels(frame_index=index, encoding="segment_id", labels=u32_array(np.ones(50, np.uint32)))

    lease = DomainLease()
    rclpy.init(args=["salt", "--ros-args", "-p", f"out_dir:={tmp_path / 'run'}", "-p", "write_mcap:=false",
                     "-p", "end_timeout_s:=0.0"],
               domain_id=lease.domain_id)
    try:
        writer = WriterNode()
        dropped = SkippedFrame(stamp_ns=1_500_000_000, topics=[PRIMARY], stage="odometry",
                               reason="overload_policy drop_oldest: test")
        for index, warnings, skipped in ((0, [], []), (2, ["frame 2: a real problem"], [dropped])):
            writer.on_scan(scan(index, warnings, skipped))
            writer.on_labels(labels(index))
        writer.on_scan_end(StreamEnd(frames_sent=3, topics=["/salt/scan", StreamEnd.DROPPED_FRAMES], counts=[3, 2]))
        writer.on_labels_end(StreamEnd(frames_sent=2))
        writer.check_end()
        assert writer.finished and not writer.ok  # a frame lost inside the graph is an error (exit 1)
        writer.destroy_node()
    finally:
        rclpy.shutdown()
        lease.release()
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert (summary["frames_in"], summary["frames_out"], summary["frames_dropped"]) == (5, 2, 2)
    skipped = summary["skipped_frames"]
    assert len(skipped) == 3 and summary["frames_out"] + len(skipped) == summary["frames_in"]
    told, lost, gap = sorted(skipped, key=lambda e: (e["stage"], e["stamp_ns"] is None))
    assert (told["stamp_ns"], told["topics"], told["before_frame"]) == (1_500_000_000, [PRIMARY], 2)
    assert lost["stage"] == "odometry" and "details were lost" in lost["reason"]
    assert gap["stage"] == "writer" and gap["frame"] == 1 and "neither its scan nor its labels" in gap["reason"]
    assert summary["frames"][1]["warnings"] == ["frame 2: a real problem"]  # the notice is not frame 2's problem
    assert any("frame 1: neither" in p for p in summary["problems"])
