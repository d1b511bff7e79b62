"""The fault suite: crafted bags replayed through the real multi-process graph. For every
case the run finishes, labels out == frames in, and the problem is reported naming the
topic, the frame index and the field. Run alone with `pytest -m faults`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from salt_common.bag import BagWriter, read_messages
from salt_common.pointcloud import structured
from salt_common.typestore import make_pointcloud2, msg_class

pytestmark = pytest.mark.faults
TOPIC = "/lidar/velodyne/points"
START = 1_700_000_000_000_000_000
KITTI = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "kitti-00-real" / "velodyne" / "000003.bin"


def good_points(n: int = 20_000, seed: int = 0) -> np.ndarray:
    if KITTI.exists():
        scan = np.fromfile(KITTI, dtype=np.float32).reshape(-1, 4)[:n]
    else:
        rng = np.random.default_rng(seed)
        scan = np.column_stack([rng.uniform(-30, 30, (n, 2)), rng.uniform(-2, 3, n), rng.random(n)]).astype(np.float32)
    return structured(x=scan[:, 0], y=scan[:, 1], z=scan[:, 2], intensity=scan[:, 3])


def cloud(points: np.ndarray, stamp: int, height: int = 1):
    msg = make_pointcloud2(points, stamp, "velodyne")
    if height > 1:
        msg.height, msg.width = height, len(points) // height
        msg.row_step = msg.width * msg.point_step
    return msg


def retyped(points: np.ndarray, name: str, dtype: str) -> np.ndarray:
    return structured(**{n: (points[n].astype(dtype) if n == name else points[n]) for n in points.dtype.names})


def without(points: np.ndarray, name: str) -> np.ndarray:
    return structured(**{n: points[n] for n in points.dtype.names if n != name})


def padded(points: np.ndarray) -> np.ndarray:
    dtype = np.dtype({"names": list(points.dtype.names), "formats": ["<f4"] * 4,
                      "offsets": [0, 4, 8, 16], "itemsize": 32})
    out = np.zeros(len(points), dtype)
    for name in points.dtype.names:
        out[name] = points[name]
    return out


def big_endian(points: np.ndarray) -> np.ndarray:
    return points.astype(np.dtype([(n, ">f4") for n in points.dtype.names]))


# (case, cloud builder, stamp offset in frames, expected words in a warning or None)
def cases() -> list[tuple[str, object, float, str | None]]:
    base = good_points()
    nan = base.copy()
    nan["x"][::7] = np.nan
    nan["y"][1::11] = np.inf
    all_nan = base.copy()
    for n in "xyz":
        all_nan[n] = np.nan
    return [
        ("clean", lambda s: cloud(base, s), 0, None),
        ("nan_and_inf", lambda s: cloud(nan, s), 1, "non-finite coordinates"),
        ("all_nan", lambda s: cloud(all_nan, s), 2, "non-finite coordinates"),
        ("empty", lambda s: cloud(base[:0], s), 3, "points; pose kept"),
        ("one_point", lambda s: cloud(base[:1], s), 4, "points; pose kept"),
        ("missing_x", lambda s: cloud(without(base, "x"), s), 5, "field 'x': missing"),
        ("missing_intensity", lambda s: cloud(without(base, "intensity"), s), 6, "field 'intensity': missing"),
        ("intensity_uint8", lambda s: cloud(retyped(base, "intensity", "u1"), s), 7, None),
        ("intensity_uint16", lambda s: cloud(retyped(base, "intensity", "u2"), s), 8, None),
        ("intensity_float64", lambda s: cloud(retyped(base, "intensity", "f8"), s), 9, None),
        ("x_as_uint8", lambda s: cloud(retyped(base, "x", "u1"), s), 10, "field 'x': has type uint8"),
        ("big_endian", lambda s: cloud(big_endian(base), s), 11, None),
        ("point_step_padding", lambda s: cloud(padded(base), s), 12, None),
        ("organised", lambda s: cloud(base[: 64 * 300], s, height=64), 13, None),
        ("duplicate_stamp", lambda s: cloud(base, s), 13, "duplicate stamp"),
        ("zero_stamp", lambda s: cloud(base, 0), 14, "stamp 0 (the driver sets no time)"),
        ("after_5s_gap", lambda s: cloud(base, s), 64, None),
        ("out_of_order", lambda s: cloud(base, s), 63, "out of order"),
    ]


def write_fault_bag(path: Path) -> list[str]:
    names = []
    with BagWriter(path) as writer:
        for index, (name, build, offset, _) in enumerate(cases()):
            stamp = START + int(offset * 1e8)
            msg = build(stamp)
            # Log time in replay order; the header stamp says what the case is about.
            writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", START + index * 100_000_000, msg)
            names.append(name)
        string = msg_class("std_msgs/msg/String")(data="an extra topic of a type the graph does not replay")
        writer.write("/extra/notes", "std_msgs/msg/String", START, string)
    return names


def salt_label(bag: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "salt_bringup.cli", "label", str(bag), "--out", str(out), *options],
                          capture_output=True, text=True, timeout=600, check=False)


@pytest.fixture(scope="module")
def fault_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("faults")
    bag = folder / "faults.mcap"
    names = write_fault_bag(bag)
    result = salt_label(bag, folder / "run", "--graph", "baseline")
    return folder, bag, names, result


def test_every_frame_of_the_fault_bag_gets_labels(fault_run):
    folder, bag, names, result = fault_run
    assert result.returncode == 0, result.stderr[-3000:]
    assert "topic '/extra/notes' (std_msgs/msg/String) is not replayed (ignored)" in result.stderr
    summary = json.loads((folder / "run" / "run.json").read_text())
    assert summary["frames_in"] == summary["frames_out"] == len(names)
    clouds = [m for t, _, _, m in read_messages(bag) if t == TOPIC]
    labels = [m for t, _, _, m in read_messages(folder / "run" / "labels.mcap") if t == "/salt/labels/velodyne"]
    assert len(labels) == len(clouds)
    assert sorted(len(m.labels) for m in labels) == sorted(c.width * c.height for c in clouds)


@pytest.mark.parametrize("case", [c[0] for c in cases() if c[3]])
def test_problem_is_reported_with_topic_frame_and_field(fault_run, case):
    folder, _, names, _ = fault_run
    expected = {c[0]: c[3] for c in cases()}[case]
    summary = json.loads((folder / "run" / "run.json").read_text())
    warnings = [w for f in summary["frames"] for w in f["warnings"] if expected in w]
    assert warnings, f"no warning containing {expected!r} for case {case}"
    assert all(w.startswith("frame ") for w in warnings)
    assert any(TOPIC in w for w in warnings) or "pose kept" in expected


def test_truncated_mcap_labels_what_it_holds(tmp_path):
    bag = tmp_path / "full.mcap"
    with BagWriter(bag) as writer:
        for i in range(6):
            stamp = START + i * 100_000_000
            writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", stamp, cloud(good_points(seed=i), stamp))
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(bag.read_bytes()[: int(bag.stat().st_size * 0.6)])
    result = salt_label(truncated, tmp_path / "run", "--graph", "baseline")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "truncated or damaged" in result.stderr
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert 1 <= summary["frames_out"] == summary["frames_in"] < 6


def test_bag_without_lidar_is_refused(tmp_path):
    bag = tmp_path / "no_lidar.mcap"
    with BagWriter(bag) as writer:
        writer.write("/notes", "std_msgs/msg/String", START, msg_class("std_msgs/msg/String")(data="no clouds"))
    result = salt_label(bag, tmp_path / "run")
    assert result.returncode == 2 and "no PointCloud2 (LiDAR) topic" in result.stderr


@pytest.mark.parametrize(("node", "param", "value", "words"), [
    ("odometry", "sync_tolerance_ms", -5.0, "odometry.sync_tolerance_ms"),
    ("baseline_labeler", "voxel_size_m", "big", "baseline_labeler.voxel_size_m"),
    ("odometry", "odometry_backend", "icp", "odometry.odometry_backend"),
])
def test_bad_parameters_are_refused_at_start_with_their_name(tmp_path, node, param, value, words):
    bag = tmp_path / "one.mcap"
    with BagWriter(bag) as writer:
        writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", START, cloud(good_points(2000), START))
    params = tmp_path / "bad.yaml"
    params.write_text(json.dumps({node: {"ros__parameters": {param: value}}}))
    result = salt_label(bag, tmp_path / "run", "--graph", "baseline", "--params", str(params))
    assert result.returncode != 0
    assert words in result.stderr, result.stderr[-3000:]


def test_same_bag_same_parameters_give_byte_identical_labels(tmp_path):
    bag = Path(__file__).resolve().parents[2] / "bags" / "urban64.mcap"
    runs = [tmp_path / "first", tmp_path / "second"]
    for run in runs:
        result = salt_label(bag, run, "--graph", "baseline_ground")
        assert result.returncode == 0, result.stderr[-3000:]
    for folder in ("presegments", "labels"):
        first = sorted((runs[0] / "semantic_kitti/sequences/00" / folder).glob("*.label"))
        second = sorted((runs[1] / "semantic_kitti/sequences/00" / folder).glob("*.label"))
        assert len(first) == len(second) == 20
        assert all(a.read_bytes() == b.read_bytes() for a, b in zip(first, second, strict=True))
    # The bag has /imu: the gyroscope prior must not make the poses depend on message timing.
    poses = [(run / "semantic_kitti/sequences/00/poses.txt").read_bytes() for run in runs]
    assert poses[0] == poses[1]


def test_a_killed_stage_is_named_and_what_was_written_stays_valid(tmp_path):
    import os
    import signal
    import time

    bag = tmp_path / "slow.mcap"
    with BagWriter(bag) as writer:
        for i in range(40):
            stamp = START + i * 200_000_000
            writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", stamp, cloud(good_points(seed=i), stamp))
    run = tmp_path / "run"
    salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "label", str(bag), "--out", str(run),
                             "--graph", "baseline", "--rate", "1.0"], stderr=subprocess.PIPE, text=True)
    try:
        velodyne = run / "semantic_kitti" / "sequences" / "00" / "velodyne"
        deadline = time.monotonic() + 120
        while len(list(velodyne.glob("*.bin"))) < 3 and time.monotonic() < deadline:
            time.sleep(0.2)
        ps = subprocess.run(["ps", "-ww", "-eo", "pid,args"], capture_output=True, text=True, check=True).stdout
        (pid,) = [int(line.split()[0]) for line in ps.splitlines()
                  if "baseline_node" in line and str(run) in line]
        os.kill(pid, signal.SIGKILL)
        _, stderr = salt.communicate(timeout=120)
    finally:
        if salt.poll() is None:
            salt.kill()
    assert salt.returncode == 3
    assert "node 'baseline_labeler'" in stderr and "SIGKILL" in stderr
    summary = json.loads((run / "run.json").read_text())
    assert summary["complete"] is False and summary["frames_out"] >= 3
    labelled = [m for t, _, _, m in read_messages(run / "labels.mcap") if t == "/salt/labels/velodyne"]
    assert len(labelled) == summary["frames_out"]
    sequence = run / "semantic_kitti" / "sequences" / "00"
    for path in sorted((sequence / "presegments").glob("*.label")):
        points = np.fromfile(sequence / "velodyne" / f"{path.stem}.bin", dtype=np.float32).reshape(-1, 4)
        assert len(np.fromfile(path, dtype=np.uint32)) == len(points)


def six_frame_bag(path: Path) -> Path:
    with BagWriter(path) as writer:
        for i in range(6):
            stamp = START + i * 100_000_000
            writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", stamp, cloud(good_points(seed=i), stamp))
    return path


def test_corrupt_chunk_is_reported_and_the_rest_labelled(tmp_path):
    import struct

    data = bytearray(six_frame_bag(tmp_path / "six.mcap").read_bytes())
    position, chunk = 8, None
    while position + 9 < len(data):
        opcode, length = data[position], struct.unpack_from("<Q", data, position + 1)[0]
        if opcode == 0x06:  # the first chunk
            chunk = (position, length)
            break
        position += 9 + length
    start, length = chunk
    for k in range(start + 200, start + length - 200, 997):
        data[k] ^= 0xFF
    bag = tmp_path / "corrupt.mcap"
    bag.write_bytes(bytes(data))
    result = salt_label(bag, tmp_path / "run", "--graph", "baseline")
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["frames_in"] == summary["frames_out"] >= 1
    if summary["frames_in"] < 6:  # lost messages are listed, never silent
        assert any("6 messages" in p for p in summary["bag_problems"])


def test_sqlite3_bag_with_a_missing_message(tmp_path):
    import sqlite3

    bag = tmp_path / "six"  # a rosbag2 folder with metadata.yaml
    with BagWriter(bag, storage="sqlite3") as writer:
        for i in range(6):
            stamp = START + i * 100_000_000
            writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", stamp, cloud(good_points(seed=i), stamp))
    (db,) = bag.glob("*.db3")
    with sqlite3.connect(db) as connection:
        connection.execute("DELETE FROM messages WHERE id = "
                           "(SELECT id FROM messages ORDER BY timestamp LIMIT 1 OFFSET 2)")
    result = salt_label(bag, tmp_path / "run", "--graph", "baseline")
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["frames_in"] == summary["frames_out"] == 5
    assert any("lists 6 messages" in p for p in summary["bag_problems"]), summary.get("bag_problems")


def test_two_million_point_cloud(tmp_path):
    rng = np.random.default_rng(0)
    n = 2_000_000
    xyz = np.column_stack([rng.uniform(-60, 60, (n, 2)), rng.uniform(-2, 4, n)]).astype(np.float32)
    big = structured(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], intensity=rng.random(n).astype(np.float32))
    bag = tmp_path / "big.mcap"
    with BagWriter(bag) as writer:
        for i, points in enumerate([good_points(), big, good_points(seed=1)]):
            stamp = START + i * 100_000_000
            writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", stamp, cloud(points, stamp))
    result = salt_label(bag, tmp_path / "run", "--graph", "baseline")
    assert result.returncode == 0, result.stderr[-3000:]
    labels = [m for t, _, _, m in read_messages(tmp_path / "run" / "labels.mcap") if t == "/salt/labels/velodyne"]
    assert sorted(len(m.labels) for m in labels)[-1] == n


def test_a_bad_parameter_in_a_process_group_names_the_nodes_and_the_parameter(tmp_path):
    """ground_cluster shares its process with ground_split and superframe (the salt graph's default)."""
    bag = tmp_path / "one.mcap"
    with BagWriter(bag) as writer:
        writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", START, cloud(good_points(2000), START))
    params = tmp_path / "bad.yaml"
    params.write_text(json.dumps({"ground_cluster": {"ros__parameters": {"clusters": 0}}}))
    result = salt_label(bag, tmp_path / "run", "--params", str(params))
    assert result.returncode == 3, result.stderr[-3000:]
    assert "nodes 'ground_split', 'ground_cluster', 'superframe' (one process) stopped: exit code 2" in result.stderr
    assert "ground_cluster.clusters" in result.stderr
    assert "ground_cluster.clusters" in (tmp_path / "run" / "logs" / "ground_cluster.log").read_text()
