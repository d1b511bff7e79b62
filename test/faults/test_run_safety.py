"""Never lose a run (issue 19, item 2): an earlier run in --out is refused without --force (by
`salt live` too), every argument is checked before the output is touched, one run at a time
writes into a folder, and --force removes the old run's report, eval and pictures but no
other file of the user."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_clear_errors import TOPIC, salt, write_bag

pytestmark = pytest.mark.faults
LIVE_PARAMS = "odometry:\n  ros__parameters:\n    lidar_topics: [/lidar/velodyne/points]\n"


def old_run(out: Path) -> dict[str, bytes]:
    """An earlier run's folder: outputs, hand-saved labels, report, eval, pictures and a user's file."""
    files = {
        "run.json": b'{"frames_in": 3, "frames_out": 3, "problems": []}',
        "params.yaml": b"writer: {}\n",
        "semantic_kitti/sequences/00/labels/000000.label": b"\x01\x00\x00\x00" * 4,  # saved from salt ui
        "report.html": b"<html></html>",
        "pictures/cam0/000000.png": b"png",
        "eval.json": b"{}",
        "notes.txt": b"my notes on this drive",
        "gt/README": b"the user's own folder",
    }
    for name, data in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    return files


def contents(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != ".salt.lock"}


def live_params(tmp_path: Path) -> Path:
    params = tmp_path / "live.yaml"
    params.write_text(LIVE_PARAMS)
    return params


def test_live_refuses_an_earlier_run_without_force(tmp_path):
    out = tmp_path / "run"
    files = old_run(out)
    result = salt("live", "--graph", "baseline", "--out", str(out), "--params", str(live_params(tmp_path)),
                  timeout=120)
    assert result.returncode == 2, result.stderr[-3000:]
    assert "already holds a run" in result.stderr and "--force" in result.stderr
    assert "salt ui" in result.stderr  # the saved labels are named
    assert contents(out) == files


@pytest.mark.parametrize("bad", [["--params", "missing.yaml"], ["--group", "nosuchnode,writer"],
                                 ["--remote", "writer"], ["--graph", "nosuchgraph"]])
@pytest.mark.parametrize("force", [[], ["--force"]])
def test_live_with_bad_arguments_leaves_the_earlier_run_alone(tmp_path, bad, force):
    out = tmp_path / "run"
    files = old_run(out)
    argv = ["live", "--graph", "baseline", "--out", str(out), *force, "--params", str(live_params(tmp_path)), *bad]
    result = salt(*[str(tmp_path / a) if a == "missing.yaml" else a for a in argv], timeout=120)
    assert result.returncode == 2, result.stderr[-3000:]
    assert "Traceback" not in result.stderr
    assert contents(out) == files


@pytest.mark.parametrize("bad", [["--lidar-topics", "/no/such/points"], ["--lidar-topics", "/notes"],
                                 ["--group", "nosuchnode"], ["--params", "bad.yaml"], ["--remote", "writer"]])
def test_label_force_with_bad_arguments_leaves_the_earlier_run_alone(tmp_path, bad):
    from test_clear_errors import START, points

    from salt_common.bag import BagWriter
    from salt_common.typestore import make_pointcloud2, msg_class

    bag = tmp_path / "bag.mcap"
    with BagWriter(bag) as writer:
        writer.write(TOPIC, "sensor_msgs/msg/PointCloud2", START, make_pointcloud2(points(0), START, "velodyne"))
        writer.write("/notes", "std_msgs/msg/String", START, msg_class("std_msgs/msg/String")(data="n"))
    (tmp_path / "bad.yaml").write_text("odometry: {ros__parameters: [\n")
    out = tmp_path / "run"
    files = old_run(out)
    argv = [str(tmp_path / a) if a == "bad.yaml" else a for a in bad]
    result = salt("label", str(bag), "--out", str(out), "--force", "--graph", "baseline", *argv)
    assert result.returncode == 2, result.stderr[-3000:]
    assert "salt label: error: " in result.stderr and "Traceback" not in result.stderr
    assert contents(out) == files


def test_force_replaces_the_run_with_its_report_eval_and_pictures_but_keeps_the_users_files(tmp_path):
    bag = write_bag(tmp_path / "bag.mcap", frames=2)
    out = tmp_path / "run"
    old_run(out)
    result = salt("label", str(bag), "--out", str(out), "--force", "--graph", "baseline")
    assert result.returncode == 0, result.stderr[-3000:]
    after = contents(out)
    assert after["notes.txt"] == b"my notes on this drive" and after["gt/README"] == b"the user's own folder"
    for gone in ("report.html", "pictures/cam0/000000.png", "eval.json"):
        assert gone not in after
    assert json.loads(after["run.json"])["frames_out"] == 2
    labels = sorted(p for p in after if p.startswith("semantic_kitti/sequences/00/labels/"))
    assert len(labels) == 2 and after[labels[0]] != b"\x01\x00\x00\x00" * 4


def test_a_second_run_into_a_folder_in_use_fails_at_once_naming_the_first(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_DOMAIN_ID", None)
    first = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "live", "--graph", "baseline", "--out",
                              str(out), "--params", str(live_params(tmp_path))], stderr=subprocess.DEVNULL, env=env)
    try:
        deadline = time.monotonic() + 120
        while not (out / "params.yaml").exists() and time.monotonic() < deadline:
            assert first.poll() is None
            time.sleep(0.2)
        bag = write_bag(tmp_path / "bag.mcap", frames=1)
        began = time.monotonic()
        second = salt("label", str(bag), "--out", str(out), "--force", "--graph", "baseline", timeout=120)
        assert second.returncode == 2, second.stderr[-3000:]
        assert f"in use by another salt run (pid {first.pid})" in second.stderr
        assert time.monotonic() - began < 60  # refused at once, not after a run
        assert (out / "params.yaml").exists()  # the first run's files are untouched
    finally:
        first.send_signal(signal.SIGINT)
        try:
            first.wait(timeout=90)
        except subprocess.TimeoutExpired:
            first.kill()
            first.wait()


def test_force_with_a_parameter_a_node_refuses_keeps_the_earlier_run(tmp_path):
    """Node parameters are checked by the nodes as they start, after the output is claimed: a --force
    run that labels nothing puts the earlier run back."""
    bag = write_bag(tmp_path / "bag.mcap", frames=1)
    params = tmp_path / "bad.yaml"
    params.write_text(json.dumps({"odometry": {"ros__parameters": {"sync_tolerance_ms": -5.0}}}))
    out = tmp_path / "run"
    files = old_run(out)
    result = salt("label", str(bag), "--out", str(out), "--force", "--graph", "baseline", "--params", str(params))
    assert result.returncode != 0
    assert "odometry.sync_tolerance_ms" in result.stderr, result.stderr[-3000:]
    assert "the earlier run in" in result.stderr and "is kept" in result.stderr
    after = contents(out)
    assert {k: v for k, v in after.items() if not k.startswith("logs.failed/")} == files
    assert any(k.startswith("logs.failed/") for k in after)  # why this run failed stays readable
