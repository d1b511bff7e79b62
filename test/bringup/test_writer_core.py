"""Splitting merged labels back to raw clouds; compact instance ids; output folder."""

import numpy as np
import pytest

from salt_bringup.writer_core import CompactIds, SemanticKittiWriter, split_labels
from salt_common import semantic_kitti as kitti


def test_split_labels_restores_raw_order_with_zeros_for_dropped_points():
    lidar_id = np.array([0, 0, 1, 1, 1], np.uint8)
    point_index = np.array([2, 0, 1, 3, 0], np.uint32)
    labels = np.array([5, 6, 7, 8, 9], np.uint32)
    a, b = split_labels(labels, lidar_id, point_index, [3, 4])
    np.testing.assert_array_equal(a, [6, 0, 5])
    np.testing.assert_array_equal(b, [9, 7, 0, 8])


def test_compact_ids_are_stable_across_frames():
    compact = CompactIds()
    first = compact(np.array([0, 1_000_000, 7, 7]))
    second = compact(np.array([7, 42, 1_000_000]))
    np.testing.assert_array_equal(first, [0, 2, 1, 1])
    np.testing.assert_array_equal(second, [1, 3, 2])


def test_compact_ids_past_65535_get_instance_0_and_are_counted():
    compact = CompactIds()
    out = compact(np.arange(1, 70_000))
    assert out.max() == 65_535 and (out == 0).sum() == 70_000 - 1 - 65_535 and compact.overflow == 70_000 - 1 - 65_535


def test_semantic_kitti_folder_reads_back(tmp_path):
    writer = SemanticKittiWriter(tmp_path)
    for i in range(2):
        xyzi = np.full((4, 4), i, np.float32)
        pose = np.eye(4)
        pose[0, 3] = i
        writer.write_frame(i, xyzi, np.array([0, 3, 3, 900], np.uint32), pose, 10.0 + i)
    writer.finish()
    seq = writer.sequence_dir
    assert kitti.frame_indices(seq) == [0, 1]
    np.testing.assert_array_equal(kitti.read_labels(seq, 1, "presegments"), [0, 3, 3, 900])
    semantic, instance = kitti.decode_label(kitti.read_labels(seq, 1))
    np.testing.assert_array_equal(semantic, 0)
    np.testing.assert_array_equal(instance, [0, 1, 1, 2])
    np.testing.assert_allclose(kitti.read_poses(seq)[1][0, 3], 1.0)
    assert (seq / "calib.txt").read_text().count("Tr:") == 1
    assert not list(seq.rglob("*.tmp"))


def test_remote_nodes_are_not_started_here():
    from salt_bringup.graph import GRAPHS
    from salt_bringup.runner import nodes_to_start

    names = [n.name for n in nodes_to_start(GRAPHS["salt"], True, ("segmentation",))]
    assert "segmentation" not in names and names[-1] == "player" and "writer" in names
    with pytest.raises(ValueError, match="not nodes of graph"):
        nodes_to_start(GRAPHS["salt"], True, ("tracker",))
    with pytest.raises(ValueError, match="writer runs where"):
        nodes_to_start(GRAPHS["salt"], True, ("writer",))
