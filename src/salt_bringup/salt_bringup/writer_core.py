"""Output writing of a labeling run (pure core, no ROS): SemanticKITTI folder and the
per-LiDAR split of merged labels."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from salt_common import semantic_kitti as kitti

SEQUENCE = "00"


def split_labels(labels: np.ndarray, lidar_id: np.ndarray, point_index: np.ndarray,
                 source_point_counts: list[int]) -> list[np.ndarray]:
    """Merged-cloud labels -> one array per raw cloud, 1:1 with its points (0 where a
    point was left out of the merge, e.g. non-finite coordinates)."""
    out = []
    for lidar, count in enumerate(source_point_counts):
        per_cloud = np.zeros(int(count), dtype=np.uint32)
        mine = lidar_id == lidar
        per_cloud[point_index[mine]] = labels[mine]
        out.append(per_cloud)
    return out


@dataclass
class CompactIds:
    """Maps segment ids to small ids (< 65536) in first-seen order, stable for the run,
    so they fit the 16-bit instance field of SemanticKITTI labels."""

    known: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint32))
    compact: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint32))

    def __call__(self, ids: np.ndarray) -> np.ndarray:
        ids = np.asarray(ids, dtype=np.uint32)
        unique = np.unique(ids[ids > 0])
        new = np.setdiff1d(unique, self.known, assume_unique=True)
        if len(new):
            start = len(self.known) + 1
            self.known = np.concatenate([self.known, new])
            self.compact = np.concatenate([self.compact, np.arange(start, start + len(new), dtype=np.uint32)])
            order = np.argsort(self.known)
            self.known, self.compact = self.known[order], self.compact[order]
        if len(self.known) >= 1 << 16:
            raise OverflowError("more than 65535 segments in one run do not fit SemanticKITTI instance ids")
        out = np.zeros(len(ids), dtype=np.uint32)
        labelled = ids > 0
        out[labelled] = self.compact[np.searchsorted(self.known, ids[labelled])]
        return out


class SemanticKittiWriter:
    """RUN/semantic_kitti/sequences/00: velodyne, presegments, labels, poses, calib, times."""

    def __init__(self, run_dir: Path):
        self.sequence_dir = Path(run_dir) / "semantic_kitti" / "sequences" / SEQUENCE
        self.sequence_dir.mkdir(parents=True, exist_ok=True)
        self.compact_ids = CompactIds()
        self.poses: dict[int, np.ndarray] = {}
        self.stamps_s: dict[int, float] = {}

    def write_frame(self, index: int, xyzi: np.ndarray, segment_ids: np.ndarray, pose: np.ndarray,
                    stamp_s: float) -> None:
        kitti.write_scan(self.sequence_dir, index, xyzi)
        kitti.write_labels(self.sequence_dir, index, segment_ids, folder="presegments")
        instance = self.compact_ids(segment_ids)
        kitti.write_labels(self.sequence_dir, index, kitti.encode_label(np.zeros_like(instance), instance))
        self.poses[index] = pose
        self.stamps_s[index] = stamp_s

    def finish(self) -> None:
        order = sorted(self.poses)
        if order:
            kitti.write_poses(self.sequence_dir, np.stack([self.poses[i] for i in order]))
            kitti.write_times(self.sequence_dir, np.array([self.stamps_s[i] - self.stamps_s[order[0]]
                                                           for i in order]))
        kitti.write_calib(self.sequence_dir)


def write_run_summary(path: Path, summary: dict) -> None:
    kitti.atomic_write_text(path, json.dumps(summary, indent=2, sort_keys=True) + "\n")
