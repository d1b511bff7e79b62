"""Bad input to `salt label`: a clear one-line error naming the file and exit 2, never a traceback
(issue 19, item 8). None of these cases starts the graph, so each takes a second or two."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from salt_common.bag import BagWriter
from salt_common.pointcloud import structured
from salt_common.typestore import make_pointcloud2

pytestmark = pytest.mark.faults
TOPIC = "/lidar/velodyne/points"
START = 1_700_000_000_000_000_000


def salt(*argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run([sys.executable, "-m", "salt_bringup.cli", *argv], capture_output=True, text=True,
                          timeout=timeout, check=False, env=env)


def points(seed: int, n: int = 4000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xyz = np.column_stack([rng.uniform(-30, 30, (n, 2)), rng.uniform(-2, 3, n)]).astype(np.float32)
    return structured(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], intensity=rng.random(n).astype(np.float32))


def write_bag(path: Path, frames: int = 3, storage: str | None = None) -> Path:
    with BagWriter(path, storage=storage) as writer:
        for i in range(frames):
            stamp = START + i * 100_000_000
            writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", stamp, make_pointcloud2(points(i), stamp, "velodyne"))
    return path


def assert_clear_error(result: subprocess.CompletedProcess, *words: str) -> None:
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    assert result.returncode == 2, result.stderr[-3000:]
    lines = [line for line in result.stderr.splitlines() if line.startswith("salt label: error: ")]
    assert lines, result.stderr[-3000:]
    for word in words:
        assert word in lines[-1], lines[-1]


def bad_bag(tmp_path: Path, kind: str) -> Path:
    if kind == "text_file":
        path = tmp_path / "notes.txt"
        path.write_text("this is not a bag\n")
    elif kind == "random_mcap":
        path = tmp_path / "random.mcap"
        path.write_bytes(np.random.default_rng(0).bytes(5000))
    elif kind == "random_db3":
        path = tmp_path / "random.db3"
        path.write_bytes(np.random.default_rng(1).bytes(5000))
    elif kind == "random_no_suffix":
        path = tmp_path / "blob"
        path.write_bytes(np.random.default_rng(2).bytes(5000))
    elif kind == "empty_folder":
        path = tmp_path / "empty_bag"
        path.mkdir()
    elif kind == "folder_without_metadata":
        path = tmp_path / "bag_folder"
        write_bag(path)
        (path / "metadata.yaml").unlink()
    elif kind == "folder_with_bad_metadata":
        path = tmp_path / "bad_meta"
        write_bag(path)
        (path / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    else:
        raise AssertionError(kind)
    return path


@pytest.mark.parametrize("kind", ["text_file", "random_mcap", "random_db3", "random_no_suffix", "empty_folder",
                                  "folder_without_metadata", "folder_with_bad_metadata"])
def test_something_that_is_not_a_bag_gets_a_clear_error(tmp_path, kind):
    bag = bad_bag(tmp_path, kind)
    result = salt("label", str(bag), "--out", str(tmp_path / "run"), "--graph", "baseline")
    assert_clear_error(result, str(bag))
    assert not (tmp_path / "run").exists()  # nothing touched before the arguments are checked


def test_a_truncated_mcap_inside_a_bag_folder_is_salvaged(tmp_path):
    bag = write_bag(tmp_path / "folder_bag", frames=6)
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])
    result = salt("label", str(bag), "--out", str(tmp_path / "run"), "--graph", "baseline")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "truncated or damaged" in result.stderr
    import json

    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert 1 <= summary["frames_out"] == summary["frames_in"] < 6


def test_malformed_params_yaml_is_a_clear_error(tmp_path):
    bag = write_bag(tmp_path / "ok.mcap", frames=1)
    params = tmp_path / "params.yaml"
    params.write_text("odometry:\n  ros__parameters:\n    voxel_size_m: [1.0\n")
    result = salt("label", str(bag), "--out", str(tmp_path / "run"), "--params", str(params))
    assert_clear_error(result, str(params))
    missing = tmp_path / "missing.yaml"
    assert_clear_error(salt("label", str(bag), "--out", str(tmp_path / "run"), "--params", str(missing)),
                       str(missing))
    params.write_text("- just\n- a list\n")
    assert_clear_error(salt("label", str(bag), "--out", str(tmp_path / "run"), "--params", str(params)),
                       str(params))


def test_an_out_folder_that_cannot_be_written_is_a_clear_error(tmp_path):
    bag = write_bag(tmp_path / "ok.mcap", frames=1)
    too_long = tmp_path / ("r" * 300)
    assert_clear_error(salt("label", str(bag), "--out", str(too_long)), str(too_long))
    not_a_folder = tmp_path / "a_file"
    not_a_folder.write_text("x")
    assert_clear_error(salt("label", str(bag), "--out", str(not_a_folder / "run")), str(not_a_folder))
    read_only = Path("/sys/salt_run")  # sysfs: no one creates folders there, root included
    assert_clear_error(salt("label", str(bag), "--out", str(read_only)), str(read_only))
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        try:
            assert_clear_error(salt("label", str(bag), "--out", str(locked / "run")), str(locked / "run"))
        finally:
            locked.chmod(0o755)
    shutil.rmtree(tmp_path / "run", ignore_errors=True)


def test_a_bag_without_a_usable_point_exits_non_zero(tmp_path):
    """Issue 19 item 7: empty and all-NaN clouds give 'labelled' frames of 0 points: not a success."""
    nan = np.full(1000, np.nan, np.float32)
    unusable = structured(x=nan, y=nan, z=nan, intensity=np.zeros(1000, np.float32))
    bag = tmp_path / "unusable.mcap"
    with BagWriter(bag) as writer:
        for i in range(3):
            stamp = START + i * 100_000_000
            cloud = unusable if i % 2 else unusable[:0]
            writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", stamp, make_pointcloud2(cloud, stamp, "velodyne"))
    result = salt("label", str(bag), "--out", str(tmp_path / "run"), "--graph", "baseline")
    assert result.returncode == 5, result.stderr[-3000:]
    assert "salt label: error: none of the 3 frames has a usable point" in result.stderr
    import json

    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["complete"] is False
    assert any("none of the 3 frames has a usable point" in p for p in summary["problems"])
