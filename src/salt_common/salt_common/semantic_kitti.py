"""SemanticKITTI sequence folders: velodyne/*.bin, labels/*.label, poses.txt, calib.txt.

Every write goes to a temporary name in the same folder and is renamed into place,
so a run killed at any moment leaves either the old file or the new one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

SEMANTIC_MASK = 0xFFFF


def current_umask() -> int:
    """The process umask, read without changing it where Linux tells it (``os.umask`` can only be
    read by setting it, which races with other threads creating files)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a plain ``open(path, "w")`` gives a new file: 0o666 less the umask."""
    return 0o666 & ~current_umask()


def atomic_write_bytes(path: str | Path, data: bytes | memoryview | np.ndarray) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp makes the file 0600 whatever the umask: point_labeler run as another user (a
        # container) would read empty scans. Give it the mode open() would have given it.
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, "wb") as handle:
            if isinstance(data, np.ndarray):
                np.ascontiguousarray(data).tofile(handle)  # no copy; fine for empty arrays too
            else:
                handle.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def frame_name(index: int) -> str:
    return f"{index:06d}"


def encode_label(semantic: np.ndarray, instance: np.ndarray) -> np.ndarray:
    """SemanticKITTI uint32: semantic class in the lower 16 bits, instance in the upper 16."""
    return (np.asarray(semantic, np.uint32) & SEMANTIC_MASK) | (np.asarray(instance, np.uint32) << 16)


def decode_label(label: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    label = np.asarray(label, dtype=np.uint32)
    return label & SEMANTIC_MASK, label >> 16


def write_scan(sequence_dir: str | Path, index: int, xyzi: np.ndarray) -> None:
    """float32 x, y, z, intensity per point."""
    xyzi = np.ascontiguousarray(xyzi, dtype=np.float32).reshape(-1, 4)
    atomic_write_bytes(Path(sequence_dir) / "velodyne" / f"{frame_name(index)}.bin", xyzi)


def read_scan(sequence_dir: str | Path, index: int) -> np.ndarray:
    return np.fromfile(Path(sequence_dir) / "velodyne" / f"{frame_name(index)}.bin", dtype=np.float32).reshape(-1, 4)


def write_labels(sequence_dir: str | Path, index: int, labels: np.ndarray, folder: str = "labels") -> None:
    atomic_write_bytes(Path(sequence_dir) / folder / f"{frame_name(index)}.label",
                       np.ascontiguousarray(labels, dtype=np.uint32))


def read_labels(sequence_dir: str | Path, index: int, folder: str = "labels") -> np.ndarray:
    return np.fromfile(Path(sequence_dir) / folder / f"{frame_name(index)}.label", dtype=np.uint32)


def frame_indices(sequence_dir: str | Path, folder: str = "velodyne") -> list[int]:
    suffix = ".bin" if folder == "velodyne" else ".label"
    return sorted(int(p.stem) for p in (Path(sequence_dir) / folder).glob(f"*{suffix}") if p.stem.isdigit())


def format_poses(poses: np.ndarray) -> str:
    """poses.txt text: one row-major 3x4 matrix per line."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    return "".join(" ".join(f"{v:.9e}" for v in pose[:3].reshape(-1)) + "\n" for pose in poses)


def write_poses(sequence_dir: str | Path, poses: np.ndarray) -> None:
    atomic_write_text(Path(sequence_dir) / "poses.txt", format_poses(poses))


def append_text(path: str | Path, text: str) -> None:
    """Append and flush (one write): what is there after each call survives the process being killed."""
    with open(path, "a") as handle:  # a new file gets 0o666 & ~umask
        handle.write(text)


def append_poses(sequence_dir: str | Path, poses: np.ndarray) -> None:
    append_text(Path(sequence_dir) / "poses.txt", format_poses(poses))


def append_times(sequence_dir: str | Path, stamps_s: np.ndarray) -> None:
    append_text(Path(sequence_dir) / "times.txt", format_times(stamps_s))


def read_poses(sequence_dir: str | Path) -> np.ndarray:
    rows = np.loadtxt(Path(sequence_dir) / "poses.txt", ndmin=2).reshape(-1, 3, 4)
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3] = rows
    return poses


def write_calib(sequence_dir: str | Path, velo_to_cam: np.ndarray | None = None) -> None:
    """calib.txt with the P0..P3 projections of a KITTI camera (unused without a camera) and Tr.

    With no camera, Tr is the identity so poses.txt applies to the scans directly,
    which is how point_labeler reads a LiDAR-only sequence.
    """
    tr = np.eye(4) if velo_to_cam is None else np.asarray(velo_to_cam)
    projection = "7.215377e+02 0 6.095593e+02 0 0 7.215377e+02 1.728540e+02 0 0 0 1 0"
    lines = [f"P{i}: {projection}" for i in range(4)]
    lines.append("Tr: " + " ".join(f"{v:.9e}" for v in tr[:3].reshape(-1)))
    atomic_write_text(Path(sequence_dir) / "calib.txt", "\n".join(lines) + "\n")


def format_times(stamps_s: np.ndarray) -> str:
    return "".join(f"{t:.9e}\n" for t in np.asarray(stamps_s, dtype=np.float64).reshape(-1))


def write_times(sequence_dir: str | Path, stamps_s: np.ndarray) -> None:
    atomic_write_text(Path(sequence_dir) / "times.txt", format_times(stamps_s))
