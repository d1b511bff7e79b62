"""A dying writer (or fork server) leaves an openable run: the SemanticKITTI folder holds every frame
written so far with as many poses.txt / times.txt lines, labels.mcap reads, run.json says what died and
by which signal, and `salt label`'s exit code names it (6 writer, 7 fork server)."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from salt_bringup.exit_status import ExitStatus

BAG = Path(__file__).resolve().parents[2] / "bags" / "urban64.mcap"  # 20 frames


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def pids(marker: str, parent: int | None = None) -> list[int]:
    command = ["ps", "-ww", "-o", "pid=,args="] + (["--ppid", str(parent)] if parent else ["-e"])
    out = subprocess.run(command, capture_output=True, text=True).stdout
    return [int(line.split()[0]) for line in out.splitlines() if marker in line]


@pytest.mark.parametrize("victim", ["writer", "fork_server"])
def test_killed_writer_or_fork_server_leaves_an_openable_run(tmp_path: Path, victim: str) -> None:
    run = tmp_path / "run"
    seq = run / "semantic_kitti" / "sequences" / "00"
    salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "label", str(BAG), "--out", str(run),
                             "--graph", "baseline", "--rate", "0.1"], stderr=subprocess.PIPE, text=True,
                            umask=0o022)
    try:
        wait_for(lambda: len(list((seq / "labels").glob("*.label"))) >= 3 or salt.poll() is not None, 240,
                 "three labelled frames")
        assert salt.poll() is None, salt.communicate()[1]
        if victim == "writer":
            (target,) = pids(f"salt_bringup.writer_node --ros-args --params-file {run}")
        else:
            (target,) = pids("salt_bringup.fork_server", parent=salt.pid)
        os.kill(target, signal.SIGKILL)
        _, stderr = salt.communicate(timeout=120)
    finally:
        if salt.poll() is None:
            salt.kill()
    expected = ExitStatus.WRITER_DIED if victim == "writer" else ExitStatus.FORK_SERVER_DIED
    assert salt.returncode == expected, stderr
    assert ("fork server" if victim == "fork_server" else "node 'writer'") in stderr
    assert "killed by signal SIGKILL" in stderr

    summary = json.loads((run / "run.json").read_text())
    assert summary["complete"] is False
    assert summary["died"]["process"] == victim and summary["died"]["signal"] == "SIGKILL"
    assert summary["died"]["salt_exit_code"] == expected
    assert victim.replace("_", " ") in summary["problems"][0]

    # SemanticKITTI: every frame on disk has its pose and time (LABELER and salt ui open it)
    from salt_ui.sequence import inspect_sequence

    labels = sorted(p.name for p in (seq / "labels").glob("*.label"))
    assert len(labels) >= 3
    assert sorted(p.stem for p in (seq / "velodyne").glob("*.bin")) == [name[:-6] for name in labels]
    assert len((seq / "poses.txt").read_text().splitlines()) == len(labels)
    assert len((seq / "times.txt").read_text().splitlines()) == len(labels)
    assert (seq / "calib.txt").is_file() and not list(seq.rglob("*.tmp"))
    layout = inspect_sequence(run)
    assert len(layout.names) == len(labels) and layout.has_labels
    assert summary["frames_out"] == len(labels)

    # labels.mcap reads (salvaged when it was cut), and the files are readable by others (umask 022)
    from salt_common.bag import read_messages

    topics = [topic for topic, _, _, _ in read_messages(run / "labels.mcap", raw=True)]
    assert "/salt/labeled_cloud" in topics
    assert not (run / "labels.mcap.partial").exists()
    for path in (run / "labels.mcap", run / "run.json", seq / "poses.txt", seq / "labels" / labels[0]):
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path


def test_repair_drops_the_frame_cut_by_a_kill_and_a_half_written_line(tmp_path: Path) -> None:
    import numpy as np

    from salt_bringup.writer_core import SemanticKittiWriter, repair_run
    from salt_common import semantic_kitti as kitti

    writer = SemanticKittiWriter(tmp_path)
    for index in range(3):
        writer.write_frame(index, np.zeros((2, 4), np.float32), np.array([0, 7], np.uint32), np.eye(4), float(index))
    seq = writer.sequence_dir
    # killed while writing frame 3: its scan and presegments are there, its labels and pose line are not
    kitti.write_scan(seq, 3, np.zeros((2, 4), np.float32))
    kitti.write_labels(seq, 3, np.array([0, 7], np.uint32), folder="presegments")
    with open(seq / "times.txt", "a") as handle:
        handle.write("3.0000")
    assert repair_run(tmp_path) == [{"sequence": "00", "frames": 3}]
    for folder in ("velodyne", "presegments", "labels"):
        assert kitti.frame_indices(seq, folder) == [0, 1, 2]
    assert len((seq / "poses.txt").read_text().splitlines()) == 3
    assert (seq / "times.txt").read_text().endswith("\n") and len((seq / "times.txt").read_text().splitlines()) == 3
