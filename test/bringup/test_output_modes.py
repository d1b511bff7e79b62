"""Every output file honours the umask (0o666 & ~umask), so point_labeler run as another user (a
container) reads the scans and labels instead of empty files."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from salt_bringup.writer_core import SemanticKittiWriter, write_run_summary
from salt_common import semantic_kitti as kitti
from salt_common.bag import BagWriter


@pytest.fixture(params=[0o022, 0o002])
def umask(request: pytest.FixtureRequest) -> Iterator[int]:
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_run_outputs_honour_the_umask(tmp_path: Path, umask: int) -> None:
    writer = SemanticKittiWriter(tmp_path)
    writer.write_frame(0, np.ones((3, 4), np.float32), np.array([0, 5, 5], np.uint32), np.eye(4), 1.0)
    writer.finish()
    write_run_summary(tmp_path / "run.json", {"complete": True})
    with BagWriter(tmp_path / "labels.mcap") as bag:
        bag.write_raw("/x", "std_msgs/msg/String", 1, b"\x00\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00")
    seq = writer.sequence_dir
    files = [seq / "velodyne" / "000000.bin", seq / "labels" / "000000.label", seq / "presegments" / "000000.label",
             seq / "poses.txt", seq / "times.txt", seq / "calib.txt", tmp_path / "run.json", tmp_path / "labels.mcap"]
    expected = 0o666 & ~umask
    assert {str(f.relative_to(tmp_path)): oct(mode(f)) for f in files} == \
        {str(f.relative_to(tmp_path)): oct(expected) for f in files}


def test_atomic_write_and_ui_save_honour_the_umask(tmp_path: Path, umask: int) -> None:
    from salt_ui.sequence import save_label_files

    kitti.atomic_write_text(tmp_path / "a.txt", "x")
    save_label_files(tmp_path / "labels", ["000000"], np.array([0, 2]), np.array([1, 2], np.uint32))
    assert oct(mode(tmp_path / "a.txt")) == oct(0o666 & ~umask)
    assert oct(mode(tmp_path / "labels" / "000000.label")) == oct(0o666 & ~umask)
