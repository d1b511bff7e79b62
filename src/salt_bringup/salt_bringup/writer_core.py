"""Output writing of a labeling run (pure core, no ROS): the writer's parameters (WriterConfig), SemanticKITTI
sequences (several past 65,535 segment ids, see SemanticKittiWriter), their repair after a killed writer, the
per-LiDAR split of merged labels, and the run's ledger (RunLedger: run.json's account of the frames written,
skipped and lost)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from salt_common import semantic_kitti as kitti
from salt_common import topics as graph_topics
from salt_common.config import check_knobs, knob


@dataclass
class WriterConfig:
    """The writer's parameters (the ``writer`` node declares every knob under these names)."""

    out_dir: str = knob("", "run folder to write into")
    source_bag: str = knob("", "the replayed bag (recorded in run.json; empty for live runs)")
    labels_topic: str = knob(graph_topics.LABELS, "segment ids aligned with the merged /salt/scan cloud")
    write_mcap: bool = knob(True, "write RUN/labels.mcap")
    mcap_compression: str = knob("none", "RUN/labels.mcap chunk compression: 'none' (fastest) or 'zstd' (about "
                                 "half the size on the demo bag; a 1,000-frame full-resolution run writes ~4.7 GB "
                                 "uncompressed)", choices=("none", "zstd"))
    write_kitti: bool = knob(True, "write RUN/semantic_kitti/sequences/00 (and 01, 02, ... past 65,535 segment ids)")
    lidar_topics: list[str] = knob([""], "LiDAR topics whose live /salt/labels/<lidar> publishers start with the "
                                   "node, so a listener that subscribes before the first frame gets it (`salt label` "
                                   "/ `salt live` fill it); another LiDAR's publisher starts at its first frame")
    stage_end_topics: list[str] = knob([""], "StreamEnd topics of the stages, for the timing table")
    end_timeout_s: float = knob(120.0, "after the end of stream, how long to wait for frames in flight, s",
                                min_value=0.0, max_value=86400.0)
    odometry_node: str = knob("odometry", "node whose lidar_topics / lidar_extrinsics (the transforms it merged "
                              "with) give labels.mcap's /tf_static, base frame -> each LiDAR's frame; empty: no "
                              "/tf_static")

    def validate(self) -> None:
        check_knobs(self)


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


MAX_INSTANCE_IDS = (1 << 16) - 1  # the upper 16 bits of a SemanticKITTI label; 0 = no instance


@dataclass
class CompactIds:
    """Maps segment ids to small ids (1..65535) in first-seen order, stable for one sequence,
    so they fit the 16-bit instance field of SemanticKITTI labels."""

    known: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint32))
    compact: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint32))
    overflow: int = 0  # ids of the last call that found no room (instance 0)

    def __len__(self) -> int:
        return len(self.known)

    def unseen(self, ids: np.ndarray) -> np.ndarray:
        """The distinct non-zero ids of ``ids`` that have no compact id yet (sorted)."""
        unique = np.unique(np.asarray(ids, dtype=np.uint32))
        return np.setdiff1d(unique[unique > 0], self.known, assume_unique=True)

    def __call__(self, ids: np.ndarray, unique: np.ndarray | None = None) -> np.ndarray:
        """Compact ids of ``ids`` (0 stays 0; ``unique``: np.unique(ids) when the caller has it). Ids past
        the 65,535th get 0 and raise nothing: ``overflow`` counts them (the caller opens a new sequence
        before that happens)."""
        ids = np.asarray(ids, dtype=np.uint32)
        new = self.unseen(ids if unique is None else unique)
        room = MAX_INSTANCE_IDS - len(self.known)
        self.overflow = max(0, len(new) - room)
        if len(new):
            new = new[:room]
            start = len(self.known) + 1
            self.known = np.concatenate([self.known, new])
            self.compact = np.concatenate([self.compact, np.arange(start, start + len(new), dtype=np.uint32)])
            order = np.argsort(self.known, kind="stable")
            self.known, self.compact = self.known[order], self.compact[order]
        out = np.zeros(len(ids), dtype=np.uint32)
        if len(self.known):
            slot = np.minimum(np.searchsorted(self.known, ids), len(self.known) - 1)
            hit = (ids > 0) & (self.known[slot] == ids)
            out[hit] = self.compact[slot[hit]]
        return out


class _Sequence:
    """One SemanticKITTI sequence folder of a run: frames ``first_frame`` onwards, named from 000000.

    poses.txt and times.txt grow by a line per frame (appended and flushed after the frame's files), and
    calib.txt is written when the folder is made, so a writer killed at any moment leaves a folder that
    LABELER and ``salt ui`` open up to its last frame (``repair_sequence`` drops a frame cut half-way).
    """

    def __init__(self, directory: Path, first_frame: int) -> None:
        self.directory = directory
        self.first_frame = first_frame
        self.compact_ids = CompactIds()
        self.poses: dict[int, np.ndarray] = {}  # by frame index in the run
        self.stamps_s: dict[int, float] = {}
        self.first_index, self.last_index = -1, -1  # of the frames written so far
        directory.mkdir(parents=True, exist_ok=True)
        kitti.write_calib(directory)
        for name in ("poses.txt", "times.txt"):
            kitti.atomic_write_text(directory / name, "")

    def local(self, index: int) -> int:
        return index - self.first_frame

    def add_pose(self, index: int, pose: np.ndarray, stamp_s: float) -> None:
        self.poses[index] = pose
        self.stamps_s[index] = stamp_s
        if index > self.last_index:
            self.last_index = index
            self.first_index = index if self.first_index < 0 else self.first_index
            first_stamp = self.stamps_s[self.first_index]
            kitti.append_poses(self.directory, pose[None])
            kitti.append_times(self.directory, np.array([stamp_s - first_stamp]))
        else:  # a frame that arrived late (no lockstep): the lines must stay in file-name order
            order = sorted(self.poses)
            self.first_index = order[0]
            first_stamp = self.stamps_s[order[0]]
            kitti.write_poses(self.directory, np.stack([self.poses[i] for i in order]))
            kitti.write_times(self.directory, np.array([self.stamps_s[i] - first_stamp for i in order]))

    def summary(self) -> dict:
        return {"sequence": self.directory.name, "first_frame": self.first_frame, "frames": len(self.poses),
                "instance_ids": len(self.compact_ids)}


class SemanticKittiWriter:
    """RUN/semantic_kitti/sequences/00 (01, 02, ...): velodyne, presegments, labels, poses, calib, times.

    Why several sequences: a SemanticKITTI label holds the instance in 16 bits, and a long drive makes
    more segments than that (real KITTI scans: ~170 new segment ids a frame, so 65,535 ids last ~385
    frames; a KITTI sequence has up to 4,541). When the next frame's new ids would not fit, the writer
    starts the next sequence at that frame, with its own compact instance ids, poses, times and calib.
    Every instance id then names exactly one segment in its sequence, which is what LABELER (it loads
    every scan of a tile at once, early and late ones together on a revisit) and ``salt eval`` on
    labels/ need. Recycling ids of segments no longer seen would keep one folder, but two segments
    with one id would meet in a tile on a revisit and LABELER would show them as one instance; bits of
    the semantic field would show as classes. A run with fewer ids writes only ``00``, as before.

    presegments/ keep the full 32-bit segment id (as /salt/labels and labels.mcap do), so a segment
    that crosses into the next sequence keeps its id there. Poses stay in the run's odometry frame
    in every sequence (they join up); frames are named from 000000 in each (run index - first frame).
    """

    def __init__(self, run_dir: Path, max_ids: int = MAX_INSTANCE_IDS):
        self.root = Path(run_dir) / "semantic_kitti" / "sequences"
        self.max_ids = max_ids
        self.parts: list[_Sequence] = []
        self.problems: list[str] = []
        self._start_sequence(0)

    @property
    def sequence_dir(self) -> Path:
        """The first sequence (the only one of a run with fewer than 65,536 segment ids)."""
        return self.parts[0].directory

    def sequences(self) -> list[dict]:
        """run.json's table: sequence name, first frame (index in the run), frames, instance ids used."""
        return [part.summary() for part in self.parts]

    def _start_sequence(self, first_frame: int) -> _Sequence:
        part = _Sequence(self.root / f"{len(self.parts):02d}", first_frame)
        self.parts.append(part)
        return part

    def _sequence_for(self, index: int, unique_ids: np.ndarray) -> _Sequence:
        current = self.parts[-1]
        if index < current.first_frame:  # late frame of an earlier sequence (no lockstep)
            return next(p for p in reversed(self.parts) if p.first_frame <= index)
        if current.poses and len(current.compact_ids) + len(current.compact_ids.unseen(unique_ids)) > self.max_ids:
            current = self._start_sequence(index)
        return current

    def write_frame(self, index: int, xyzi: np.ndarray, segment_ids: np.ndarray, pose: np.ndarray,
                    stamp_s: float, unique: np.ndarray | None = None) -> None:
        """``unique``: np.unique(segment_ids) when the caller has it."""
        segment_ids = np.asarray(segment_ids, dtype=np.uint32)
        if unique is None:  # once a frame: the sequence choice and the compact ids both need it
            unique = np.unique(segment_ids)
        part = self._sequence_for(index, unique)
        local = part.local(index)
        instance = part.compact_ids(segment_ids, unique)
        if part.compact_ids.overflow:
            self.problems.append(f"frame {index}: {part.compact_ids.overflow} segment ids do not fit the 65,535 "
                                 f"instance ids of sequence {part.directory.name}; their points have instance 0 "
                                 "in labels/ (presegments/ has them all)")
        kitti.write_scan(part.directory, local, xyzi)
        kitti.write_labels(part.directory, local, segment_ids, folder="presegments")
        kitti.write_labels(part.directory, local, kitti.encode_label(np.zeros_like(instance), instance))
        part.add_pose(index, pose, stamp_s)  # last: a frame counts once its pose line is there

    def finish(self) -> None:
        """Everything is on disk after each frame; kept for the callers' symmetry."""


def repair_sequence(sequence_dir: Path) -> int:
    """After a writer died: keep the frames that have all three files and their poses.txt / times.txt
    lines (line i belongs to the i-th frame in name order), remove the files of the frame it was
    writing when it died, and cut a half-written line. Returns the frames kept."""
    sequence_dir = Path(sequence_dir)
    lines = {}
    for name in ("poses.txt", "times.txt"):
        path = sequence_dir / name
        lines[name] = path.read_text().splitlines(keepends=True) if path.is_file() else []
        if lines[name] and not lines[name][-1].endswith("\n"):
            lines[name].pop()
    folders = {"velodyne": ".bin", "presegments": ".label", "labels": ".label"}
    present = {folder: kitti.frame_indices(sequence_dir, folder) for folder in folders}
    whole = sorted(set.intersection(*(set(names) for names in present.values())))
    keep = whole[:min(len(lines["poses.txt"]), len(lines["times.txt"]))]
    kept = set(keep)
    for folder, suffix in folders.items():
        for local in present[folder]:
            if local not in kept:
                (sequence_dir / folder / f"{kitti.frame_name(local)}{suffix}").unlink(missing_ok=True)
    for name, text in lines.items():
        kitti.atomic_write_text(sequence_dir / name, "".join(text[:len(keep)]))
    if not (sequence_dir / "calib.txt").is_file():
        kitti.write_calib(sequence_dir)
    return len(keep)


def repair_run(run_dir: Path) -> list[dict]:
    """``repair_sequence`` on every sequence of a run; [{"sequence", "frames"}] (run.json)."""
    root = Path(run_dir) / "semantic_kitti" / "sequences"
    sequences = sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else []
    return [{"sequence": p.name, "frames": repair_sequence(p)} for p in sequences]


def write_run_summary(path: Path, summary: dict) -> None:
    kitti.atomic_write_text(path, json.dumps(summary, indent=2, sort_keys=True) + "\n")


@dataclass
class RunLedger:
    """run.json's account of a run, kept as the writer goes (pure core): the frames written, the frames of
    the stream that were not (dropped by the odometry's overload policy, told with the next Scan, or lost
    further down: no scan or no labels by the end of stream, gaps in the frame indices) and every problem
    named on the way."""

    frames_done: int = 0
    written: set[int] = field(default_factory=set)
    frame_report: list[dict] = field(default_factory=list)
    skipped_frames: list[dict] = field(default_factory=list)
    frames_dropped_upstream: int = 0  # the odometry's count (its StreamEnd)
    problems: list[str] = field(default_factory=list)
    stage_times: dict[str, float] = field(default_factory=dict)  # node -> median ms per frame
    player_counts: dict[str, int] = field(default_factory=dict)
    clouds_lost: dict[str, int] = field(default_factory=dict)  # per LiDAR topic: sent by the player, never received

    def skipped_before(self, before_frame: int, stamp_ns: int, topics: list[str], stage: str, reason: str) -> None:
        """A frame dropped upstream, told with the Scan of ``before_frame``."""
        self.skipped_frames.append({"frame": None, "stamp_ns": int(stamp_ns), "topics": list(topics), "stage": stage,
                                    "reason": reason, "before_frame": int(before_frame)})

    def scan_stream_ended(self, dropped: int, lost: dict[str, int]) -> None:
        """The odometry's end of stream: frames it dropped, clouds the player sent that never reached it."""
        self.frames_dropped_upstream = dropped
        self.clouds_lost = {topic: n for topic, n in lost.items() if n > 0}
        for topic, n in self.clouds_lost.items():
            self.problems.append(f"{n} clouds of '{topic}' that the player sent never reached the odometry (lost "
                                 "between the processes: without lockstep the replay outran the graph; replay "
                                 "with lockstep, the default, or a lower --rate)")

    def labels_stream_ended(self, sender: str, failed: int) -> None:
        if failed:
            self.problems.append(f"node '{sender}': processing failed on {failed} frames; their labels are "
                                 f"fallbacks (ground clusters, objects 0); see logs/{sender}.log")

    def frame_written(self, index: int, points: int, segments: int, clouds: dict[str, int],
                      warnings: list[str]) -> None:
        self.frames_done += 1
        self.written.add(index)
        self.problems.extend(warnings)
        self.frame_report.append({"frame": index, "points": int(points), "segments": int(segments),
                                  "clouds": {t: int(n) for t, n in clouds.items()}, "warnings": warnings})

    def end_of_stream(self, expected: int, incomplete: list[tuple[int, str]]) -> None:
        """The stream ended with ``expected`` frames; ``incomplete``: (frame, what never arrived: 'scan' or
        'labels') of the frames held. Those and the gaps in the frame indices are listed as skipped."""
        for index, what in incomplete:
            self.problems.append(f"frame {index}: no {what} arrived before the end of stream; not written")
            self.skip(index, f"no {what} arrived before the end of stream")
        # A gap in the frame indices: neither the scan nor the labels of a frame ever arrived.
        for index in sorted(set(range(expected)) - self.written - {index for index, _ in incomplete}):
            self.problems.append(f"frame {index}: neither its scan nor its labels arrived (lost between the "
                                 "stages); not written")
            self.skip(index, "neither its scan nor its labels arrived (lost between the stages)")
        if self.frames_done != expected:
            self.problems.append(f"{self.frames_done} frames written, {expected} frames in the stream")

    def skip(self, index: int, reason: str) -> None:
        self.skipped_frames.append({"frame": index, "stamp_ns": None, "topics": [], "stage": "writer",
                                    "reason": reason})

    def account_for_drops(self) -> int:
        """Frames the odometry dropped (its StreamEnd count, or the notices seen when it never came);
        a drop whose notice was lost with its Scan is still listed."""
        told = sum(1 for entry in self.skipped_frames if entry["stage"] == "odometry")
        for _ in range(self.frames_dropped_upstream - told):
            self.skipped_frames.append({"frame": None, "stamp_ns": None, "topics": [], "stage": "odometry",
                                        "reason": "dropped by the odometry's overload policy; its details were "
                                                  "lost with the Scan that carried them"})
        dropped = max(self.frames_dropped_upstream, told)
        if self.skipped_frames:
            stages: dict[str, int] = {}
            for entry in self.skipped_frames:
                stages[entry["stage"]] = stages.get(entry["stage"], 0) + 1
            self.problems.append(f"{len(self.skipped_frames)} frames not labelled, listed in skipped_frames ("
                                 + ", ".join(f"{n} by {stage}" for stage, n in sorted(stages.items())) + ")")
        return dropped

    def summary(self, frames_in: int, dropped: int, interrupted: bool) -> dict:
        """run.json's account (``dropped``: from ``account_for_drops``, called once before); the writer adds
        what it wrote (the bag, the sequences, /tf_static, its wall time)."""
        return {
            "complete": not interrupted and self.frames_done == frames_in and not self.clouds_lost,
            "frames_in": frames_in,  # frames the odometry formed: published + dropped by its overload policy
            "frames_out": self.frames_done,
            "frames_dropped": dropped,
            "clouds_lost": self.clouds_lost,  # sent, never received by the odometry: frames_in does not count them
            "skipped_frames": self.skipped_frames,
            "player_messages": self.player_counts,
            "stage_ms_median": self.stage_times,
            "problems": self.problems,
            "frames": self.frame_report,
        }
