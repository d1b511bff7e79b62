"""The writer of `salt label --composed`: the run folder the graph's writer node writes (SemanticKITTI
sequences through writer_core, labels.mcap with the raw clouds, per-LiDAR labels, the labelled cloud and
TF, run.json), from frames handed over in memory (no rclpy)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib.recfunctions import structured_to_unstructured

from salt_aggregation.odometry_stage import OdometryFrame
from salt_bringup.writer_core import SemanticKittiWriter, split_labels, write_run_summary
from salt_common import topics as graph_topics
from salt_common.bag import BagWriter
from salt_common.typestore import TF_MESSAGE, make_point_labels, make_pointcloud2, tf_message

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"

__all__ = ["ComposedWriter", "StageClock", "labeled_cloud"]

IDENTITY = np.eye(4)
LABELED_DTYPE = np.dtype([("x", np.float32), ("y", np.float32), ("z", np.float32), ("intensity", np.float32),
                          ("label", np.uint32)])  # the labelled cloud of labels.mcap (packed, as the writer node's)


class StageClock:
    """Per-stage wall time of each call, ms (run.json's stage_ms_median, as the graph's StreamEnds give)."""

    def __init__(self) -> None:
        self.ms: dict[str, list[float]] = {}

    def timed(self, stage: str, call: Callable[..., Any], *args: Any) -> Any:
        started = time.perf_counter()
        try:
            return call(*args)
        finally:
            self.ms.setdefault(stage, []).append((time.perf_counter() - started) * 1e3)

    def record(self, stage: str, ms: float) -> None:
        self.ms.setdefault(stage, []).append(ms)

    def medians(self) -> dict[str, float]:
        return {stage: float(np.median(values)) for stage, values in sorted(self.ms.items()) if stage != "writer"}


def lidar_name(topic: str) -> str:
    parts = [p for p in topic.split("/") if p]
    return parts[1] if len(parts) >= 3 and parts[0] == "lidar" else "_".join(parts) or "lidar"


def labeled_cloud(frame: OdometryFrame, labels: np.ndarray, base_frame: str,
                  xyzi: np.ndarray | None = None) -> Any:
    """The frame's labelled PointCloud2 (x, y, z, intensity, label; ``xyzi``: the first four contiguous, when
    the caller has them), as labels.mcap and the live node's labelled-cloud topic carry it."""
    if xyzi is None:
        xyzi = structured_to_unstructured(frame.points[["x", "y", "z", "intensity"]])
    labeled = np.empty(len(labels), LABELED_DTYPE)
    labeled.view(np.float32).reshape(-1, 5)[:, :4] = xyzi
    labeled["label"] = labels
    return make_pointcloud2(labeled, frame.stamp_ns, base_frame)


class ComposedWriter:
    """``write_frame(frame, labels)`` per labelled frame in order; ``finish`` writes run.json."""

    def __init__(self, out: Path, values: dict[str, Any], odometry: dict[str, Any]) -> None:
        from salt_aggregation.odometry_stage import parse_extrinsics

        self.run_dir = Path(out)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.values = values
        self.kitti = SemanticKittiWriter(self.run_dir) if values["write_kitti"] else None
        self.bag: BagWriter | None = None  # opened at the first frame, as the writer node does
        self.base_frame, self.odom_frame = odometry["base_frame"], odometry["odom_frame"]
        self.extrinsics = parse_extrinsics(list(odometry["lidar_topics"]), list(odometry["lidar_extrinsics"]))
        self.tf_static: dict[str, tuple[str, np.ndarray]] = {}
        self.first_stamp_ns: int | None = None
        self.raw: dict[int, bytes] = {}  # id of a deserialised cloud -> its CDR bytes from the bag
        self.labeled_cdr: dict[int, bytes] = {}  # frame index -> its labelled cloud, serialised for a publisher
        self.inputs: dict[str, int] = {}
        self.frames_done = 0
        self.frame_report: list[dict] = []
        self.problems: list[str] = []
        self.complete = False
        self.started = time.monotonic()

    def count_input(self, topic: str) -> None:
        self.inputs[topic] = self.inputs.get(topic, 0) + 1

    def keep_raw(self, topic: str, msg: Any, raw: bytes) -> None:
        """The bag's bytes of a cloud, written unchanged into labels.mcap with the frame."""
        if self.values["write_mcap"]:
            self.raw[id(msg)] = bytes(raw)

    def _bag(self) -> BagWriter | None:
        if self.bag is None and self.values["write_mcap"]:
            self.bag = BagWriter(self.run_dir / "labels.mcap", compression=self.values["mcap_compression"]).__enter__()
        return self.bag

    def keep_labeled_cloud(self, frame: OdometryFrame, cdr: bytes) -> None:
        """The frame's labelled cloud as a publisher serialised it: labels.mcap takes these bytes (the same
        message) instead of making it again."""
        if self.values["write_mcap"]:
            self.labeled_cdr[frame.frame_index] = cdr

    def write_frame(self, frame: OdometryFrame, labels: np.ndarray) -> None:
        index, points, problems = frame.frame_index, frame.points, list(frame.warnings)
        labels = np.asarray(labels, dtype=np.uint32)
        if len(labels) != len(points):
            problems.append(f"frame {index}: topic '{self.values['labels_topic']}', field 'labels': {len(labels)} "
                            f"labels for {len(points)} points; frame written unlabelled")
            labels = np.zeros(len(points), np.uint32)
        per_cloud = split_labels(labels, points["lidar_id"], points["point_index"], frame.source_point_counts)
        xyzi = np.ascontiguousarray(structured_to_unstructured(points[["x", "y", "z", "intensity"]]),
                                    dtype=np.float32)  # one strided copy (np.stack of the fields: four)
        unique = np.unique(labels)  # once: the segment count and the SemanticKITTI writer's compact ids
        if self._bag():
            self._write_mcap(frame, labels, per_cloud, xyzi)
        if self.kitti:
            self.kitti.write_frame(index, xyzi, labels, frame.pose, frame.stamp_ns / 1e9, unique=unique)
        self.frames_done += 1
        self.problems.extend(problems)
        self.frame_report.append({"frame": index, "points": int(len(points)),
                                  "segments": int(np.count_nonzero(unique)),
                                  "clouds": {t: int(n) for t, n in zip(frame.source_topics, frame.source_point_counts,
                                                                        strict=True)},
                                  "warnings": problems})

    def _write_mcap(self, frame: OdometryFrame, labels: np.ndarray, per_cloud: list[np.ndarray],
                    xyzi: np.ndarray) -> None:
        for topic, stamp_ns, raw, cloud_labels in zip(frame.source_topics, frame.source_stamps_ns, frame.raw_clouds,
                                                      per_cloud, strict=True):
            label_topic = f"{graph_topics.LIDAR_LABELS_PREFIX}{lidar_name(topic)}"
            header_ns = int(raw.header.stamp.sec) * 1_000_000_000 + int(raw.header.stamp.nanosec)
            self.bag.write_raw(topic, "sensor_msgs/msg/PointCloud2", stamp_ns, self.raw.pop(id(raw)))
            self.bag.write(label_topic, "salt_msgs/msg/PointLabels", stamp_ns, make_point_labels(
                cloud_labels, header_ns, raw.header.frame_id, frame.frame_index, topic, "segment_id"))
        cdr = self.labeled_cdr.pop(frame.frame_index, None)
        if cdr is None:
            cdr = self.bag.serialize(labeled_cloud(frame, labels, self.base_frame, xyzi), CLOUD_TYPE)
        self.bag.write_raw(graph_topics.LABELED_CLOUD, CLOUD_TYPE, frame.stamp_ns, cdr)
        self._write_tf(frame)

    def _write_tf(self, frame: OdometryFrame) -> None:
        """/tf: the base frame's pose; /tf_static: base frame -> each raw cloud's frame (as the writer node)."""
        base = self.base_frame
        self.first_stamp_ns = frame.stamp_ns if self.first_stamp_ns is None else min(self.first_stamp_ns,
                                                                                     frame.stamp_ns)
        if self.odom_frame and self.odom_frame != base:
            self.bag.write("/tf", TF_MESSAGE, frame.stamp_ns,
                           tf_message([(self.odom_frame, base, frame.stamp_ns, frame.pose)]))
        changed = False
        for topic, raw in zip(frame.source_topics, frame.raw_clouds, strict=True):
            child = raw.header.frame_id
            if not child or child == base:
                continue
            transform = self.extrinsics.get(topic, IDENTITY)
            known = self.tf_static.get(child)
            if known is None or known[0] != base or not np.allclose(known[1], transform):
                self.tf_static[child] = (base, transform)
                changed = True
        if changed:
            self.bag.write("/tf_static", TF_MESSAGE, self.first_stamp_ns,
                           tf_message([(parent, child, self.first_stamp_ns, matrix)
                                       for child, (parent, matrix) in sorted(self.tf_static.items())]))

    def interrupt(self, frames_in: int, clock: StageClock) -> None:
        self.problems.append(f"run stopped before the end of the bag after {self.frames_done} frames")
        self.finish(frames_in, clock, interrupted=True)

    def finish(self, frames_in: int, clock: StageClock, interrupted: bool = False) -> None:
        if frames_in != self.frames_done:
            self.problems.append(f"{self.frames_done} frames written, {frames_in} frames in the stream")
        if self.kitti:
            self.problems.extend(self.kitti.problems)
        if self._bag():  # opened now when no frame came: an empty, valid labels.mcap
            self.bag.close()
        self.complete = not interrupted and self.frames_done == frames_in
        write_run_summary(self.run_dir / "run.json", {
            "complete": self.complete, "mode": "composed", "bag": self.values["source_bag"] or None,
            "frames_in": frames_in, "frames_out": self.frames_done, "frames_dropped": 0, "clouds_lost": {},
            "skipped_frames": [], "player_messages": self.inputs, "stage_ms_median": clock.medians(),
            "wall_s": round(time.monotonic() - self.started, 3), "problems": self.problems,
            "frames": self.frame_report,
            "semantic_kitti_sequences": self.kitti.sequences() if self.kitti else [],
            "tf_static": {child: parent for child, (parent, _) in sorted(self.tf_static.items())},
        })
