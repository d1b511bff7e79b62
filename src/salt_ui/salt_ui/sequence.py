"""Reading a SemanticKITTI sequence folder for the UI and saving its labels atomically.

A run folder of ``salt label`` holds ``semantic_kitti/sequences/00``; any folder that has
``velodyne/`` and ``poses.txt`` itself is a sequence too.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PROTECTED_FOLDERS = ("velodyne", "presegments")
POINT_BYTES = 16  # float32 x y z intensity
LABEL_BYTES = 4


class SequenceError(ValueError):
    pass


def find_sequence_dir(run_dir: str | Path) -> Path:
    run = Path(run_dir).expanduser().resolve()
    if not run.is_dir():
        raise SequenceError(f"{run} is not a folder")
    candidates = [run, run / "semantic_kitti" / "sequences" / "00"]
    sequences = run / "semantic_kitti" / "sequences"
    if sequences.is_dir():
        candidates += sorted(p for p in sequences.iterdir() if p.is_dir())
    for candidate in candidates:
        if (candidate / "velodyne").is_dir() and (candidate / "poses.txt").is_file():
            return candidate
    raise SequenceError(f"{run} holds no SemanticKITTI sequence: expected velodyne/ and poses.txt in it "
                        "or in semantic_kitti/sequences/00/")


def read_pose_file(path: Path) -> np.ndarray:
    try:
        rows = np.loadtxt(path, ndmin=2, dtype=np.float64)
    except ValueError as err:
        raise SequenceError(f"{path}: not a list of 3x4 matrices ({err})") from err
    if rows.size == 0 or rows.shape[1] != 12:
        raise SequenceError(f"{path}: every line must hold 12 numbers (a row-major 3x4 pose)")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3] = rows.reshape(-1, 3, 4)
    return poses


def read_calib_tr(path: Path) -> np.ndarray:
    """``Tr`` (LiDAR -> camera) of calib.txt; identity when the file or the line is missing."""
    tr = np.eye(4)
    if path.is_file():
        for line in path.read_text().splitlines():
            key, _, values = line.partition(":")
            if key.strip() == "Tr":
                numbers = np.array(values.split(), dtype=np.float64)
                if numbers.size != 12:
                    raise SequenceError(f"{path}: Tr needs 12 numbers")
                tr[:3] = numbers.reshape(3, 4)
    return tr


@dataclass
class SequenceLayout:
    """What is on disk, checked from file sizes only (cheap, done before the server binds)."""

    directory: Path
    names: list[str]
    point_counts: np.ndarray
    poses: np.ndarray  # (F, 4, 4) LiDAR poses in the first LiDAR frame
    presegment_source: str  # "presegments" or "labels"
    has_labels: bool
    warnings: list[str] = field(default_factory=list)

    @property
    def num_points(self) -> int:
        return int(self.point_counts.sum())


def inspect_sequence(run_dir: str | Path) -> SequenceLayout:
    directory = find_sequence_dir(run_dir)
    names = sorted(p.stem for p in (directory / "velodyne").glob("*.bin"))
    if not names:
        raise SequenceError(f"{directory / 'velodyne'} holds no .bin scans")
    sizes = np.array([(directory / "velodyne" / f"{n}.bin").stat().st_size for n in names], dtype=np.int64)
    bad = [n for n, s in zip(names, sizes, strict=True) if s % POINT_BYTES]
    if bad:
        raise SequenceError(f"velodyne/{bad[0]}.bin is not float32 x y z intensity records")
    counts = sizes // POINT_BYTES

    poses = read_pose_file(directory / "poses.txt")
    if len(poses) < len(names):
        raise SequenceError(f"poses.txt has {len(poses)} poses for {len(names)} scans")
    poses = poses[: len(names)]
    tr = read_calib_tr(directory / "calib.txt")
    # poses.txt is in the camera frame (KITTI); move LiDAR frames into the first LiDAR frame.
    lidar = np.linalg.inv(tr) @ poses @ tr
    lidar = np.linalg.inv(lidar[0]) @ lidar

    def check(folder: str) -> bool:
        if not (directory / folder).is_dir():
            return False
        for name, count in zip(names, counts, strict=True):
            path = directory / folder / f"{name}.label"
            if not path.is_file():
                raise SequenceError(f"{folder}/{name}.label is missing (velodyne/{name}.bin exists)")
            if path.stat().st_size != count * LABEL_BYTES:
                raise SequenceError(f"{folder}/{name}.label has {path.stat().st_size // LABEL_BYTES} labels "
                                    f"for {count} points")
        return True

    has_presegments = check("presegments")
    has_labels = check("labels")
    if not (has_presegments or has_labels):
        raise SequenceError(f"{directory} has neither presegments/ nor labels/: nothing to refine")
    return SequenceLayout(directory, names, counts, lidar,
                          "presegments" if has_presegments else "labels", has_labels)


@dataclass
class SequenceData:
    layout: SequenceLayout
    offsets: np.ndarray  # (F + 1,) first point of each frame in the concatenated arrays
    xyz: np.ndarray  # (N, 3) float32 in the first frame
    presegment: np.ndarray  # (N,) uint32
    labels: np.ndarray  # (N,) uint32 SemanticKITTI encoding


def load_sequence(layout: SequenceLayout, progress: Callable[[float], None] | None = None) -> SequenceData:
    directory = layout.directory
    offsets = np.zeros(len(layout.names) + 1, dtype=np.int64)
    np.cumsum(layout.point_counts, out=offsets[1:])
    total = int(offsets[-1])
    xyz = np.empty((total, 3), dtype=np.float32)
    presegment = np.empty(total, dtype=np.uint32)
    labels = np.zeros(total, dtype=np.uint32)
    for index, name in enumerate(layout.names):
        start, stop = offsets[index], offsets[index + 1]
        scan = np.fromfile(directory / "velodyne" / f"{name}.bin", dtype=np.float32).reshape(-1, 4)
        rotation = layout.poses[index, :3, :3].astype(np.float32)
        translation = layout.poses[index, :3, 3].astype(np.float32)
        # Column by column: about 10x less CPU than matmul on these strided (N, 3) slices, whose
        # BLAS threads also spin against the browser on a 2-core machine.
        for row in range(3):
            column = xyz[start:stop, row]
            np.multiply(scan[:, 0], rotation[row, 0], out=column)
            column += scan[:, 1] * rotation[row, 1]
            column += scan[:, 2] * rotation[row, 2]
            column += translation[row]
        if layout.has_labels:
            labels[start:stop] = np.fromfile(directory / "labels" / f"{name}.label", dtype=np.uint32)
        if layout.presegment_source == "presegments":
            presegment[start:stop] = np.fromfile(directory / "presegments" / f"{name}.label", dtype=np.uint32)
        else:
            presegment[start:stop] = labels[start:stop] >> 16
        if progress is not None:
            progress((index + 1) / len(layout.names))
    return SequenceData(layout, offsets, xyz, presegment, labels)


def resolve_output_folder(directory: Path, folder: str) -> Path:
    """The folder of the sequence that a save writes; refuses anything outside it or over the input."""
    if not isinstance(folder, str) or not folder or "\x00" in folder:
        raise SequenceError("folder must be a non-empty name")
    target = (directory / folder).resolve()
    root = directory.resolve()
    if target == root or root not in target.parents:
        raise SequenceError(f"folder {folder!r} is outside the sequence folder")
    relative = target.relative_to(root)
    if relative.parts[0] in PROTECTED_FOLDERS:
        raise SequenceError(f"refusing to write into {relative.parts[0]}/: it is input of the run")
    return target


def _write_temp(folder: Path, name: str, data: np.ndarray) -> Path:
    from salt_common.semantic_kitti import file_mode

    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=folder)
    try:
        os.fchmod(fd, file_mode())  # mkstemp's 0600 would hide the labels from other users (umask instead)
        with os.fdopen(fd, "wb") as handle:
            handle.write(memoryview(np.ascontiguousarray(data)).cast("B"))
            handle.flush()
            os.fsync(handle.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def remove_stale_temps(folder: Path) -> int:
    removed = 0
    if folder.is_dir():
        for stale in folder.glob(".*.tmp"):
            stale.unlink(missing_ok=True)
            removed += 1
    return removed


def save_label_files(folder: Path, names: list[str], offsets: np.ndarray, arrays: np.ndarray,
                     write: Callable[[Path, str, np.ndarray], Path] = _write_temp) -> int:
    """Write one ``NNNNNN.label`` per frame: every temp file first, then the renames.

    A failure (or kill) while writing leaves the previous files untouched; the temps are removed.
    """
    folder.mkdir(parents=True, exist_ok=True)
    temps: list[tuple[Path, Path]] = []
    try:
        for index, name in enumerate(names):
            chunk = arrays[offsets[index]: offsets[index + 1]].astype(np.uint32, copy=False)
            temps.append((write(folder, f"{name}.label", chunk), folder / f"{name}.label"))
    except BaseException:
        for tmp, _ in temps:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, target in temps:
        os.replace(tmp, target)
    directory_fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(directory_fd)
    finally:
        os.close(directory_fd)
    return len(temps)
