"""`salt label` runs the real multi-process graph on real KITTI scans and writes
labels for every frame: label messages out == frames in, every label array has its
cloud's point count, and the SemanticKITTI folder and the output MCAP read back."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from salt_bringup.convert import kitti_to_bag
from salt_common import semantic_kitti as kitti
from salt_common.bag import BagWriter, read_messages
from salt_common.pointcloud import pointcloud2_to_array
from salt_common.typestore import make_point_labels

KITTI_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "kitti-00-real" / "velodyne"


def kitti_files() -> list[Path]:
    files = sorted(KITTI_DIR.glob("*.bin"))
    if not files:
        pytest.skip(f"real KITTI scans not found in {KITTI_DIR}")
    return files


def salt(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "salt_bringup.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def check_run(run: Path, bag: Path, frames: int) -> None:
    summary = json.loads((run / "run.json").read_text())
    assert summary["frames_in"] == frames and summary["frames_out"] == frames
    clouds = {stamp: msg for topic, _, stamp, msg in read_messages(bag) if topic.startswith("/lidar/")}
    labels = [(stamp, msg) for topic, _, stamp, msg in read_messages(run / "labels.mcap")
              if topic.startswith("/salt/labels/")]
    assert len(labels) == frames
    for stamp, msg in labels:
        cloud = clouds[stamp]
        assert len(msg.labels) == cloud.width * cloud.height
        assert msg.encoding == "segment_id"
    labeled = [msg for topic, _, _, msg in read_messages(run / "labels.mcap") if topic == "/salt/labeled_cloud"]
    assert len(labeled) == frames and "label" in pointcloud2_to_array(labeled[0]).dtype.names
    sequence = run / "semantic_kitti" / "sequences" / "00"
    assert kitti.frame_indices(sequence) == list(range(frames))
    for index in range(frames):
        points = kitti.read_scan(sequence, index)
        segments = kitti.read_labels(sequence, index, "presegments")
        assert len(points) == len(segments) == len(kitti.read_labels(sequence, index))
        assert len(np.unique(segments)) > 5  # real segments, not one blob
    assert len(kitti.read_poses(sequence)) == frames


def test_label_kitti_bag_multi_process(tmp_path):
    bag = tmp_path / "kitti.mcap"
    kitti_to_bag(kitti_files(), bag)
    result = salt("label", str(bag), "--out", str(tmp_path / "run"))
    assert result.returncode == 0, result.stderr
    check_run(tmp_path / "run", bag, 3)
    poses = kitti.read_poses(tmp_path / "run" / "semantic_kitti" / "sequences" / "00")
    assert 0.5 < poses[1][0, 3] < 1.2  # KISS-ICP sees the ~0.86 m/frame forward motion


def test_label_sqlite3_bag_single_process(tmp_path):
    bag = tmp_path / "kitti.db3"
    kitti_to_bag(kitti_files()[:2], bag)
    result = salt("label", str(bag), "--out", str(tmp_path / "run"), "--single-process")
    assert result.returncode == 0, result.stderr
    check_run(tmp_path / "run", bag, 2)


def test_existing_run_is_refused_without_force(tmp_path):
    bag = tmp_path / "kitti.mcap"
    kitti_to_bag(kitti_files()[:1], bag)
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text("{}")
    result = salt("label", str(bag), "--out", str(tmp_path / "run"))
    assert result.returncode == 2 and "--force" in result.stderr


def test_bag_without_lidar_topic_is_a_clear_error(tmp_path):
    bag = tmp_path / "nolidar.mcap"
    with BagWriter(bag) as writer:
        writer.write("/gt/x/labels", "salt_msgs/msg/PointLabels", 1,
                     make_point_labels(np.zeros(3), 1, "x", 0, "/x", "segment_id"))
    result = salt("label", str(bag), "--out", str(tmp_path / "run"))
    assert result.returncode == 2
    assert "no PointCloud2 (LiDAR) topic" in result.stderr
