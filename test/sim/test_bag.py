"""`salt sim` bag and SemanticKITTI output."""

from __future__ import annotations

import numpy as np
import pytest

from salt_common import semantic_kitti as sk
from salt_common.bag import list_topics, read_messages
from salt_common.pointcloud import pointcloud2_to_array
from salt_common.typestore import stamp_to_ns
from salt_sim.cli import main


def _run(tmp_path, name, *extra):
    out = tmp_path / name
    assert main(["--scenario", "campus", "--lidar", "campus_rig", "--frames", "2", "--seed", "1", "--density", "0.1",
                 "--out", str(out), "--quiet", *extra]) == 0
    return out


def test_bag_topics_labels_align_and_tf(tmp_path):
    out = _run(tmp_path, "campus.mcap", "--kitti-dir", str(tmp_path / "seq"))
    topics = list_topics(out)
    names = ["hap", "mid360", "vlp32"]
    expected = {"/tf_static": "tf2_msgs/msg/TFMessage", "/gt/pose": "geometry_msgs/msg/PoseStamped",
                "/imu": "sensor_msgs/msg/Imu"}
    for name in names:
        expected[f"/lidar/{name}/points"] = "sensor_msgs/msg/PointCloud2"
        expected[f"/gt/{name}/labels"] = "salt_msgs/msg/PointLabels"
    assert topics == expected
    messages = list(read_messages(out))
    assert messages[0][0] == "/tf_static"
    tf = messages[0][3]
    assert sorted(t.child_frame_id for t in tf.transforms) == names
    assert all(t.header.frame_id == "base_link" for t in tf.transforms)
    assert sum(1 for m in messages if m[0] == "/tf_static") == 1
    clouds = {(m[0].split("/")[2], m[2]): m[3] for m in messages if m[0].endswith("/points")}
    labels = {(m[0].split("/")[2], m[2]): m[3] for m in messages if m[0].endswith("/labels")}
    assert clouds.keys() == labels.keys() and len(clouds) == 6
    merged_counts = {}
    for (name, stamp), cloud in clouds.items():
        points = pointcloud2_to_array(cloud)
        label = labels[(name, stamp)]
        assert cloud.header.frame_id == name and cloud.is_dense
        assert stamp_to_ns(cloud.header.stamp) == stamp == stamp_to_ns(label.header.stamp)
        assert stamp_to_ns(label.source_stamp) == stamp
        assert label.encoding == "semantic_kitti" and label.source_topic == f"/lidar/{name}/points"
        assert len(label.labels) == len(points) > 0
        semantic = np.asarray(label.labels) & 0xFFFF
        assert np.all(semantic > 0)
        fields = set(points.dtype.names)
        assert {"x", "y", "z", "intensity", "time"} <= fields and (("ring" in fields) == (name == "vlp32"))
        merged_counts.setdefault(label.frame_index, 0)
        merged_counts[label.frame_index] += len(points)
    poses = [m for m in messages if m[0] == "/gt/pose"]
    assert len(poses) == 2 and poses[0][3].header.frame_id == "world"
    assert sum(1 for m in messages if m[0] == "/imu") == 20
    # SemanticKITTI ground truth: merged scan in base_link, LiDARs sorted by name.
    seq = tmp_path / "seq"
    assert sk.frame_indices(seq) == [0, 1]
    for index in (0, 1):
        scan, lab = sk.read_scan(seq, index), sk.read_labels(seq, index)
        assert len(scan) == len(lab) == merged_counts[index]
        first = pointcloud2_to_array(clouds[("hap", poses[index][2])])
        first_labels = np.asarray(labels[("hap", poses[index][2])].labels)
        np.testing.assert_array_equal(lab[:len(first)], first_labels)
        assert np.allclose(scan[:len(first), 3], first["intensity"])
    kitti_poses = sk.read_poses(seq)
    assert len(kitti_poses) == 2 and np.allclose(kitti_poses[0], np.eye(4))


def test_same_arguments_give_byte_identical_bags(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = _run(tmp_path / "a", "x.mcap")
    b = _run(tmp_path / "b", "x.mcap")
    assert a.read_bytes() == b.read_bytes()


def test_sqlite3_storage_and_overwrite_guard(tmp_path):
    out = tmp_path / "indoor.db3"
    args = ["--scenario", "indoor", "--lidar", "vlp16", "--frames", "1", "--density", "0.1", "--out", str(out),
            "--storage", "sqlite3", "--quiet", "--no-imu"]
    assert main(args) == 0
    assert "/imu" not in list_topics(out) and "/lidar/vlp16/points" in list_topics(out)
    assert main(args) == 1                       # exists, no --force
    assert main([*args, "--force"]) == 0


@pytest.mark.parametrize("bad", [["--lidar", "nope"], ["--scenario", "mars"]])
def test_cli_rejects_bad_choices(bad, tmp_path):
    args = {"--scenario": "urban", "--lidar": "hdl64"}
    args[bad[0]] = bad[1]
    with pytest.raises(SystemExit):
        main([*sum(([k, v] for k, v in args.items()), []), "--out", str(tmp_path / "x.mcap")])


def test_kitti_only_output(tmp_path):
    seq = tmp_path / "seq"
    assert main(["--scenario", "indoor", "--lidar", "vlp16,mid360", "--frames", "2", "--density", "0.1",
                 "--kitti-dir", str(seq), "--quiet"]) == 0
    assert sk.frame_indices(seq) == [0, 1]
    assert (seq / "times.txt").read_text().split()[1] == f"{0.1:.9e}"
    semantic, instance = sk.decode_label(sk.read_labels(seq, 0))
    assert 53 in set(semantic.tolist()) and np.all(instance[semantic == 49] == 0)
    assert main(["--scenario", "indoor", "--lidar", "vlp16", "--frames", "1"]) == 2     # no output given
