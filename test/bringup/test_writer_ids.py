"""Any sequence length: more than 65,535 segment ids in a run split the SemanticKITTI output into
LABELER-sized sequences (00, 01, ...), each with its own compact instance ids, poses, times and calib;
presegments and the ROS / MCAP labels keep the full 32-bit segment ids."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ros_helpers import single_lidar_scan

from salt_bringup.writer_core import MAX_INSTANCE_IDS, SemanticKittiWriter
from salt_common import semantic_kitti as kitti


def id_stream(frames: int, new_per_frame: int, visible_frames: int = 3, start: int = 1_000_000) -> list[np.ndarray]:
    """Segment ids per frame as a tracker makes them: each frame sees the segments born in the last
    ``visible_frames`` frames (a few hundred thousand points in all would do the same)."""
    out = []
    for frame in range(frames):
        first = max(0, frame - visible_frames + 1) * new_per_frame
        ids = np.arange(first, (frame + 1) * new_per_frame, dtype=np.uint32) + start
        out.append(np.concatenate([np.zeros(5, np.uint32), ids, ids[:7]]))  # unlabelled and repeated points
    return out


def part_lines(seq: Path, name: str) -> int:
    return len((seq / name).read_text().splitlines())


def test_more_than_65535_ids_split_into_sequences_each_within_16_bits(tmp_path: Path) -> None:
    frames = id_stream(40, 4_000)  # 160,000 segment ids, > 2 x 65,535
    writer = SemanticKittiWriter(tmp_path)
    for index, ids in enumerate(frames):
        pose = np.eye(4)
        pose[0, 3] = index
        writer.write_frame(index, np.zeros((len(ids), 4), np.float32), ids, pose, 100.0 + 0.1 * index)
    writer.finish()

    sequences = sorted(p.name for p in (tmp_path / "semantic_kitti" / "sequences").iterdir())
    assert sequences == ["00", "01", "02"]
    table = writer.sequences()
    assert [entry["sequence"] for entry in table] == sequences
    assert sum(entry["frames"] for entry in table) == len(frames)
    assert [entry["first_frame"] for entry in table] == [0, *np.cumsum([e["frames"] for e in table])[:-1].tolist()]
    written = 0
    for entry in table:
        seq = tmp_path / "semantic_kitti" / "sequences" / entry["sequence"]
        names = kitti.frame_indices(seq)
        assert names == list(range(entry["frames"]))  # LABELER: file i <-> line i of poses.txt
        assert part_lines(seq, "poses.txt") == part_lines(seq, "times.txt") == len(names)
        assert (seq / "calib.txt").read_text().count("Tr:") == 1
        assert kitti.frame_indices(seq, "labels") == kitti.frame_indices(seq, "presegments") == names
        times = np.loadtxt(seq / "times.txt", ndmin=1)
        assert times[0] == 0.0 and np.all(np.diff(times) > 0)
        np.testing.assert_allclose(kitti.read_poses(seq)[:, 0, 3], np.arange(len(names)) + entry["first_frame"])
        segment = np.concatenate([kitti.read_labels(seq, i, "presegments") for i in names])
        semantic, instance = kitti.decode_label(np.concatenate([kitti.read_labels(seq, i) for i in names]))
        assert not semantic.any()
        # within a sequence an instance id names exactly one segment, and every segment has one
        pairs = np.unique(np.stack([segment, instance], axis=1), axis=0)
        assert len(np.unique(pairs[:, 0])) == len(np.unique(pairs[:, 1])) == len(pairs)
        assert np.array_equal(segment == 0, instance == 0)
        assert 0 < instance.max() <= MAX_INSTANCE_IDS and instance.max() == entry["instance_ids"]
        for i in names:  # presegments keep the full 32-bit segment id
            np.testing.assert_array_equal(kitti.read_labels(seq, i, "presegments"), frames[written])
            written += 1
    assert written == len(frames)


def test_a_frame_with_more_ids_than_fit_is_still_written(tmp_path: Path) -> None:
    writer = SemanticKittiWriter(tmp_path)
    ids = np.arange(1, MAX_INSTANCE_IDS + 11, dtype=np.uint32)
    writer.write_frame(0, np.zeros((len(ids), 4), np.float32), ids, np.eye(4), 1.0)
    writer.finish()
    semantic, instance = kitti.decode_label(kitti.read_labels(writer.sequence_dir, 0))
    assert instance.max() == MAX_INSTANCE_IDS and (instance == 0).sum() == 10
    assert any("do not fit" in problem for problem in writer.problems)


def test_writer_node_keeps_32_bit_ids_on_topics_and_mcap_and_splits_the_kitti_output(tmp_path: Path) -> None:
    import json

    import rclpy

    from salt_bringup.domain import DomainLease
    from salt_bringup.writer_node import WriterNode
    from salt_common.bag import read_messages
    from salt_common.pointcloud import pointcloud2_to_array
    from salt_common.ros_msgs import u32_array
    from salt_msgs.msg import PointLabels, Scan

    n, topic = 40_000, "/lidar/hdl64/points"

    def scan(index: int) -> Scan:
        return single_lidar_scan(index, n, topic)

    segment_ids = [np.arange(n, dtype=np.uint32) + 3_000_000_000 + index * n for index in range(2)]
    lease = DomainLease()
    rclpy.init(args=["salt", "--ros-args", "-p", f"out_dir:={tmp_path / 'run'}", "-p", "odometry_node:=''"],
               domain_id=lease.domain_id)
    try:
        writer = WriterNode()
        for index, ids in enumerate(segment_ids):  # 80,000 segment ids: more than one sequence holds
            writer.on_scan(scan(index))
            writer.on_labels(PointLabels(frame_index=index, encoding="segment_id", labels=u32_array(ids)))
        writer.destroy_node()
    finally:
        rclpy.shutdown()
        lease.release()
    run = tmp_path / "run"
    labels = [m for t, _, _, m in read_messages(run / "labels.mcap", ["/salt/labels/hdl64"])]
    for message, ids in zip(labels, segment_ids, strict=True):
        np.testing.assert_array_equal(np.asarray(message.labels), ids)
    clouds = [m for t, _, _, m in read_messages(run / "labels.mcap", ["/salt/labeled_cloud"])]
    np.testing.assert_array_equal(pointcloud2_to_array(clouds[1], "c")["label"], segment_ids[1])
    summary = json.loads((run / "run.json").read_text())
    assert [(s["sequence"], s["first_frame"], s["frames"]) for s in summary["semantic_kitti_sequences"]] == \
        [("00", 0, 1), ("01", 1, 1)]
    seq_01 = run / "semantic_kitti" / "sequences" / "01"
    np.testing.assert_array_equal(kitti.read_labels(seq_01, 0, "presegments"), segment_ids[1])
    assert kitti.decode_label(kitti.read_labels(seq_01, 0))[1].max() == n
