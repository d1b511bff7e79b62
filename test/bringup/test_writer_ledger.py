"""writer_core.RunLedger (pure): run.json's account of the frames written, skipped and lost, without ROS; and
WriterConfig, the writer's parameters, under the names users' files have always used."""

from __future__ import annotations

import pytest

from salt_bringup.writer_core import RunLedger, WriterConfig
from salt_common.config import param_specs


def test_a_run_with_a_drop_a_lost_frame_and_a_frame_without_labels_is_counted_honestly() -> None:
    ledger = RunLedger()
    ledger.frame_written(0, 50, 3, {"/lidar/a": 50}, [])
    ledger.skipped_before(2, 1_500_000_000, ["/lidar/a"], "odometry", "overload_policy drop_oldest")
    ledger.frame_written(2, 50, 1, {"/lidar/a": 50}, ["frame 2: a real problem"])
    ledger.scan_stream_ended(dropped=2, lost={"/lidar/a": 0})  # one notice lost with its Scan
    ledger.labels_stream_ended("segmentation", failed=1)
    ledger.end_of_stream(4, [(3, "labels")])  # frame 1: a gap, frame 3: its scan came, no labels
    dropped = ledger.account_for_drops()
    summary = ledger.summary(4 + dropped, dropped, interrupted=False)
    assert (summary["frames_in"], summary["frames_out"], summary["frames_dropped"]) == (6, 2, 2)
    assert summary["complete"] is False and summary["clouds_lost"] == {}
    assert [(e["frame"], e["stage"]) for e in summary["skipped_frames"]] == [
        (None, "odometry"), (3, "writer"), (1, "writer"), (None, "odometry")]
    assert summary["problems"] == [
        "frame 2: a real problem",
        "node 'segmentation': processing failed on 1 frames; their labels are fallbacks (ground clusters, "
        "objects 0); see logs/segmentation.log",
        "frame 3: no labels arrived before the end of stream; not written",
        "frame 1: neither its scan nor its labels arrived (lost between the stages); not written",
        "2 frames written, 4 frames in the stream",
        "4 frames not labelled, listed in skipped_frames (2 by odometry, 2 by writer)"]
    assert [f["frame"] for f in summary["frames"]] == [0, 2] and summary["frames"][1]["segments"] == 1


def test_clouds_lost_before_the_odometry_make_the_run_incomplete() -> None:
    ledger = RunLedger()
    ledger.frame_written(0, 10, 1, {"/t": 10}, [])
    ledger.scan_stream_ended(0, {"/t": 69})
    ledger.end_of_stream(1, [])
    summary = ledger.summary(1, ledger.account_for_drops(), interrupted=False)
    assert summary["clouds_lost"] == {"/t": 69} and summary["complete"] is False
    assert "69 clouds of '/t'" in summary["problems"][0]


def test_writer_config_knobs_are_the_writer_parameters() -> None:
    names = [spec.name for spec in param_specs(WriterConfig)]
    assert names == ["out_dir", "source_bag", "labels_topic", "write_mcap", "mcap_compression", "write_kitti",
                     "lidar_topics", "stage_end_topics", "end_timeout_s", "odometry_node"]
    WriterConfig(out_dir="/tmp/run").validate()
    with pytest.raises(ValueError, match=r"mcap_compression='lz4': 'lz4' is not one of"):
        WriterConfig(mcap_compression="lz4").validate()
