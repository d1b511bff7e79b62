"""Writer node: joins /salt/scan with /salt/labels by frame index and writes the outputs:
per-LiDAR PointLabels, the labeled PointCloud2, the output MCAP, the SemanticKITTI
folder and run.json; acknowledges every frame for the lockstep player."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import PointCloud2

from salt_bringup.writer_core import SemanticKittiWriter, split_labels, write_run_summary
from salt_common import topics as graph_topics
from salt_common.bag import BagWriter
from salt_common.params import ParamSpec, declare_parameters
from salt_common.pointcloud import PointCloudError, pointcloud2_to_array, structured
from salt_common.ros_msgs import as_u32, stamp_to_ns, to_ros_pointcloud2, u32_array
from salt_common.ros_stage import (
    control_qos,
    data_qos,
    end_topic,
    make_stream_end,
    run_node,
    stream_end_counts,
)
from salt_common.stream import EndOfStream
from salt_common.transforms import pose_msg_to_matrix, xyzquat_to_matrix
from salt_common.typestore import TF_MESSAGE, tf_message
from salt_msgs.msg import FrameAck, PointLabels, Scan, StreamEnd

PARAMS = [
    ParamSpec("out_dir", "", "run folder to write into"),
    ParamSpec("source_bag", "", "the replayed bag (recorded in run.json; empty for live runs)"),
    ParamSpec("labels_topic", graph_topics.LABELS, "segment ids aligned with the merged /salt/scan cloud"),
    ParamSpec("write_mcap", True, "write RUN/labels.mcap"),
    ParamSpec("mcap_compression", "none", "RUN/labels.mcap chunk compression: 'none' (fastest) or 'zstd' (about "
              "half the size on the demo bag; a 1,000-frame full-resolution run writes ~4.7 GB uncompressed)",
              choices=("none", "zstd")),
    ParamSpec("write_kitti", True, "write RUN/semantic_kitti/sequences/00 (and 01, 02, ... past 65,535 segment ids)"),
    ParamSpec("lidar_topics", [""], "LiDAR topics whose live /salt/labels/<lidar> publishers start with the node, "
              "so a listener that subscribes before the first frame gets it (`salt label` / `salt live` fill it); "
              "another LiDAR's publisher starts at its first frame"),
    ParamSpec("stage_end_topics", [""], "StreamEnd topics of the stages, for the timing table"),
    ParamSpec("end_timeout_s", 120.0, "after the end of stream, how long to wait for frames in flight, s",
              min_value=0.0, max_value=86400.0),
    ParamSpec("odometry_node", "odometry", "node whose lidar_topics / lidar_extrinsics (the transforms it merged "
              "with) give labels.mcap's /tf_static, base frame -> each LiDAR's frame; empty: no /tf_static"),
]


IDENTITY = np.eye(4)


def extrinsics_by_topic(topics: list[str], flat: list[float]) -> dict[str, np.ndarray]:
    """The odometry's ``lidar_extrinsics`` (7 numbers per topic, or empty / [0.0]: none) by topic."""
    if len(flat) != 7 * len(topics):
        return {}
    return {topic: xyzquat_to_matrix(flat[7 * i: 7 * i + 7]) for i, topic in enumerate(topics)}


def lidar_name(topic: str) -> str:
    parts = [p for p in topic.split("/") if p]
    return parts[1] if len(parts) >= 3 and parts[0] == "lidar" else "_".join(parts) or "lidar"


class WriterNode(Node):
    def __init__(self) -> None:
        super().__init__("writer")
        self.params = declare_parameters(self, PARAMS)
        if not self.params["out_dir"]:
            raise ValueError("parameter 'writer.out_dir' is empty")
        self.run_dir = Path(self.params["out_dir"])
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.labels_topic = self.params["labels_topic"]
        self.kitti = SemanticKittiWriter(self.run_dir) if self.params["write_kitti"] else None
        # Opened at the first frame: a run stopped during start-up leaves no half-written MCAP.
        self.bag: BagWriter | None = None
        # labels.mcap's TF, so the labelled cloud overlays the raw clouds in Foxglove: the odometry's
        # extrinsics (asked of it: the transforms it merged with) on /tf_static, its pose on /tf.
        self.extrinsics: dict[str, np.ndarray] | None = None  # None until the odometry answered
        self.tf_tree = None  # StaticTfTree of the live /tf_static, when the odometry takes its extrinsics there
        self.tf_static: dict[str, tuple[str, np.ndarray]] = {}  # child frame -> (parent frame, child in parent)
        self.first_stamp_ns: int | None = None
        self._param_client = None
        self._param_future = None
        self.scans: dict[int, Scan] = {}
        self.labels: dict[int, PointLabels] = {}
        self.frames_done = 0
        self.written: set[int] = set()
        self.frame_report: list[dict] = []
        # Frames in the stream that were not written: dropped by the odometry's overload policy (told
        # in the next Scan's skipped_before) or lost further down (gaps in the frame indices); run.json lists them.
        self.skipped_frames: list[dict] = []
        self.frames_dropped_upstream = 0
        self.problems: list[str] = []
        self.stage_times: dict[str, float] = {}
        self.player_counts: dict[str, int] = {}
        self.clouds_lost: dict[str, int] = {}  # per LiDAR topic: sent by the player, never received upstream
        self.end = EndOfStream(required=(graph_topics.SCAN, self.labels_topic))
        self.finished = False  # finish() has begun (it runs once)
        self.summary_written = False  # ... and run.json is on disk: what a launcher in this process waits for
        self.started = time.monotonic()
        self._connect()

    def _connect(self) -> None:
        """Publishers and subscriptions; the question to the odometry about the extrinsics it merged with."""
        self.label_pubs: dict[str, object] = {}
        for topic in [t for t in self.params["lidar_topics"] if t]:
            self._label_publisher(f"{graph_topics.LIDAR_LABELS_PREFIX}{lidar_name(topic)}")
        self.ack_pub = self.create_publisher(FrameAck, graph_topics.ACK, data_qos())
        self.cloud_pub = self.create_publisher(PointCloud2, graph_topics.LABELED_CLOUD, data_qos(8))
        self.end_pub = self.create_publisher(StreamEnd, graph_topics.end_of(graph_topics.WRITER), control_qos())
        self.create_subscription(Scan, graph_topics.SCAN, self.on_scan, data_qos())
        self.create_subscription(PointLabels, self.labels_topic, self.on_labels, data_qos())
        self.create_subscription(StreamEnd, graph_topics.end_of(graph_topics.SCAN), self.on_scan_end, control_qos())
        self.create_subscription(StreamEnd, end_topic(self.labels_topic), self.on_labels_end, control_qos())
        self.create_subscription(StreamEnd, graph_topics.end_of(graph_topics.PLAYER), self.on_player_end, control_qos())
        for topic in [t for t in self.params["stage_end_topics"] if t]:
            self.create_subscription(StreamEnd, topic, self.on_stage_end, control_qos())
        self.create_timer(0.2, self.check_end)
        if self.params["odometry_node"] and self.params["write_mcap"]:
            from rclpy.parameter_client import AsyncParameterClient

            self._param_client = AsyncParameterClient(self, self.params["odometry_node"])
            self._param_names = ["lidar_topics", "lidar_extrinsics", "tf_static_topic"]
            self._extrinsics_timer = self.create_timer(0.5, self._ask_extrinsics)

    # --- inputs -------------------------------------------------------------------------
    def on_scan(self, scan: Scan) -> None:
        self.end.count(graph_topics.SCAN)
        for skipped in scan.skipped_before:
            self.skipped_frames.append({"frame": None, "stamp_ns": int(skipped.stamp_ns),
                                        "topics": list(skipped.topics), "stage": skipped.stage,
                                        "reason": skipped.reason, "before_frame": int(scan.frame_index)})
        self.scans[scan.frame_index] = scan
        self._try_write(scan.frame_index)

    def on_labels(self, labels: PointLabels) -> None:
        self.end.count(self.labels_topic)
        self.labels[labels.frame_index] = labels
        self._try_write(labels.frame_index)

    def on_scan_end(self, msg: StreamEnd) -> None:
        self.end.announce({graph_topics.SCAN: int(msg.frames_sent)})
        counts = stream_end_counts(msg)
        self.frames_dropped_upstream = counts.get(StreamEnd.DROPPED_FRAMES, 0)
        self.clouds_lost = {topic[len(StreamEnd.LOST_PREFIX):]: n for topic, n in counts.items()
                            if topic.startswith(StreamEnd.LOST_PREFIX) and n > 0}
        for topic, n in self.clouds_lost.items():
            self.problems.append(f"{n} clouds of '{topic}' that the player sent never reached the odometry (lost "
                                 "between the processes: without lockstep the replay outran the graph; replay "
                                 "with lockstep, the default, or a lower --rate)")

    def on_labels_end(self, msg: StreamEnd) -> None:
        self.end.announce({self.labels_topic: int(msg.frames_sent)})
        failed = stream_end_counts(msg).get(StreamEnd.FAILED_FRAMES, 0)
        if failed:
            self.problems.append(f"node '{msg.sender}': processing failed on {failed} frames; their labels are "
                                 f"fallbacks (ground clusters, objects 0); see logs/{msg.sender}.log")

    def on_player_end(self, msg: StreamEnd) -> None:
        self.player_counts = stream_end_counts(msg)

    def on_stage_end(self, msg: StreamEnd) -> None:
        self.stage_times[msg.sender] = float(msg.stage_ms_median)

    def _ask_extrinsics(self) -> None:
        """Ask the odometry node for its lidar_topics / lidar_extrinsics (retried until it answers)."""
        if self.extrinsics is not None:
            self._extrinsics_timer.cancel()
            return
        if self._param_future is None:
            if self._param_client.services_are_ready():
                self._param_future = self._param_client.get_parameters(self._param_names)
            return
        if not self._param_future.done():
            return
        future, self._param_future = self._param_future, None
        try:
            values = list(future.result().values)
        except Exception as error:  # not answered (yet): ask again
            self.get_logger().debug(f"odometry parameters: {error}")
            return
        if len(values) != len(self._param_names):  # one is not declared: the whole answer is empty
            if len(self._param_names) == 3:
                self._param_names = self._param_names[:2]  # an odometry without live /tf_static
            return
        topics, flat = values[0].string_array_value, values[1].double_array_value
        self.extrinsics = extrinsics_by_topic(list(topics), list(flat))
        tf_topic = values[2].string_value if len(values) == 3 else ""
        if not self.extrinsics and tf_topic:
            self._follow_tf_static(tf_topic)

    def _follow_tf_static(self, topic: str) -> None:
        """The odometry merges by each cloud's frame_id through this /tf_static (no lidar_extrinsics): read
        it too. Without tf2_msgs the odometry cannot read it either and merges with identity, as we write."""
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            return
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from salt_common.tf_tree import StaticTfTree

        self.tf_tree = StaticTfTree()
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(TFMessage, topic, self.tf_tree.add_message, qos)

    def _extrinsic(self, topic: str, base: str, frame: str) -> np.ndarray:
        """T_base_lidar as the odometry merged ``topic``'s cloud: its parameter, else the live /tf_static
        by frame id, else identity (merged untransformed)."""
        if self.extrinsics and topic in self.extrinsics:
            return self.extrinsics[topic]
        matrix = self.tf_tree.lookup(base, frame) if self.tf_tree is not None else None
        return IDENTITY if matrix is None else matrix

    # --- output -------------------------------------------------------------------------
    def _label_publisher(self, label_topic: str) -> object:
        if label_topic not in self.label_pubs:
            self.label_pubs[label_topic] = self.create_publisher(PointLabels, label_topic, data_qos())
        return self.label_pubs[label_topic]

    def _bag(self) -> BagWriter | None:
        if self.bag is None and self.params["write_mcap"]:
            self.bag = BagWriter(self.run_dir / "labels.mcap", compression=self.params["mcap_compression"]).__enter__()
        return self.bag

    def _write_tf(self, scan: Scan, pose: np.ndarray, stamp_ns: int) -> None:
        """/tf: the odometry pose of the base frame; /tf_static: base frame -> each raw cloud's frame, written
        again (all of them, at the first frame's time) whenever one is new or moved."""
        bag, base = self._bag(), scan.header.frame_id
        if bag is None or not base:
            return
        self.first_stamp_ns = stamp_ns if self.first_stamp_ns is None else min(self.first_stamp_ns, stamp_ns)
        if scan.odom_frame_id and scan.odom_frame_id != base:
            bag.write("/tf", TF_MESSAGE, stamp_ns, tf_message([(scan.odom_frame_id, base, stamp_ns, pose)]))
        if self.extrinsics is None:
            return
        changed = False
        for topic, raw in zip(scan.source_topics, scan.raw_clouds, strict=True):
            child = raw.header.frame_id
            if not child or child == base:
                continue
            transform = self._extrinsic(topic, base, child)
            known = self.tf_static.get(child)
            if known is None or known[0] != base or not np.allclose(known[1], transform):
                self.tf_static[child] = (base, transform)
                changed = True
        if changed:
            bag.write("/tf_static", TF_MESSAGE, self.first_stamp_ns,
                      tf_message([(parent, child, self.first_stamp_ns, matrix)
                                  for child, (parent, matrix) in sorted(self.tf_static.items())]))

    def _try_write(self, index: int) -> None:
        if index in self.scans and index in self.labels:
            self._write_frame(self.scans.pop(index), self.labels.pop(index))

    def _write_frame(self, scan: Scan, labels_msg: PointLabels) -> None:
        index = scan.frame_index
        points, labels, problems = self._frame_points_and_labels(scan, labels_msg)
        for problem in problems:
            self.get_logger().warning(problem)
        stamp_ns = stamp_to_ns(scan.header.stamp)
        self._write_per_lidar_labels(scan, split_labels(labels, points["lidar_id"], points["point_index"],
                                                        list(scan.source_point_counts)))
        labeled = structured(x=points["x"], y=points["y"], z=points["z"], intensity=points["intensity"],
                             label=labels)
        # serialised once: the same bytes go on the topic and into the bag
        cloud = serialize_message(to_ros_pointcloud2(labeled, scan.header))
        if self.cloud_pub.get_subscription_count():  # RViz / Foxglove; the bag gets it regardless
            self.cloud_pub.publish(cloud)
        pose = pose_msg_to_matrix(scan.pose)
        if self._bag():
            self.bag.write_raw(graph_topics.LABELED_CLOUD, "sensor_msgs/msg/PointCloud2", stamp_ns, cloud)
            self._write_tf(scan, pose, stamp_ns)
        if self.kitti:
            xyzi = np.stack([points["x"], points["y"], points["z"], points["intensity"]], axis=1)
            self.kitti.write_frame(index, xyzi, labels, pose, stamp_ns / 1e9)
        self.frames_done += 1
        self.written.add(index)
        self.problems.extend(problems)
        self.frame_report.append({"frame": index, "points": int(len(points)),
                                  "segments": int(len(np.unique(labels[labels > 0]))),
                                  "clouds": {t: int(n) for t, n in zip(scan.source_topics,
                                                                        scan.source_point_counts, strict=True)},
                                  "warnings": problems})
        self._acknowledge(scan)

    def _frame_points_and_labels(self, scan: Scan, labels_msg: PointLabels) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """The merged cloud and its labels; a broken cloud or a label count that does not match is named
        and the frame is written unlabelled (never dropped)."""
        index = scan.frame_index
        problems = list(scan.warnings)
        try:
            points = pointcloud2_to_array(scan.cloud, graph_topics.SCAN)
        except PointCloudError as error:
            problems.append(f"frame {index}: {error}")
            points = np.zeros(0, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("intensity", "f4"),
                                        ("lidar_id", "u1"), ("point_index", "u4")])
        labels = as_u32(labels_msg.labels)
        if len(labels) != len(points):
            problems.append(f"frame {index}: topic '{self.labels_topic}', field 'labels': {len(labels)} labels "
                            f"for {len(points)} points; frame written unlabelled")
            labels = np.zeros(len(points), np.uint32)
        return points, labels, problems

    def _write_per_lidar_labels(self, scan: Scan, per_cloud: list[np.ndarray]) -> None:
        """/salt/labels/<lidar> (aligned with each raw cloud) on the topic and, with the raw cloud, in the bag."""
        for topic, stamp, raw, cloud_labels in zip(scan.source_topics, scan.source_stamps, scan.raw_clouds,
                                                   per_cloud, strict=True):
            out = PointLabels()
            out.header = raw.header
            out.frame_index = scan.frame_index
            out.source_topic = topic
            out.source_stamp = stamp
            out.encoding = "segment_id"
            out.labels = u32_array(cloud_labels)
            label_topic = f"{graph_topics.LIDAR_LABELS_PREFIX}{lidar_name(topic)}"
            publisher = self._label_publisher(label_topic)
            serialized_labels = serialize_message(out)
            if publisher.get_subscription_count():
                publisher.publish(serialized_labels)
            if self._bag():
                source_ns = stamp_to_ns(stamp)
                self.bag.write_raw(topic, "sensor_msgs/msg/PointCloud2", source_ns, serialize_message(raw))
                self.bag.write_raw(label_topic, "salt_msgs/msg/PointLabels", source_ns, serialized_labels)

    def _acknowledge(self, scan: Scan) -> None:
        ack = FrameAck()
        ack.header = scan.header
        ack.frame_index = scan.frame_index
        ack.frames_done = self.frames_done
        ack.source_topics = list(scan.source_topics)
        ack.source_stamps = list(scan.source_stamps)
        self.ack_pub.publish(ack)

    def check_end(self) -> None:
        if self.finished or not self.end.ready(self.params["end_timeout_s"]):
            return
        expected = self.end.expected[graph_topics.SCAN] if self.end.expected else 0
        missing_frames = sorted(set(self.scans) | set(self.labels))
        for index in missing_frames:
            what = "labels" if index in self.scans else "scan"
            self.problems.append(f"frame {index}: no {what} arrived before the end of stream; not written")
            self._skip(index, f"no {what} arrived before the end of stream")
        # A gap in the frame indices: neither the scan nor the labels of a frame ever arrived.
        for index in sorted(set(range(expected)) - self.written - set(missing_frames)):
            self.problems.append(f"frame {index}: neither its scan nor its labels arrived (lost between the "
                                 "stages); not written")
            self._skip(index, "neither its scan nor its labels arrived (lost between the stages)")
        if self.frames_done != expected:
            self.problems.append(f"{self.frames_done} frames written, {expected} frames in the stream")
        self.finish(expected)

    def _skip(self, index: int, reason: str) -> None:
        self.skipped_frames.append({"frame": index, "stamp_ns": None, "topics": [], "stage": "writer",
                                    "reason": reason})

    def _account_for_drops(self) -> int:
        """Frames the odometry dropped (its StreamEnd count, or the notices seen when it never came);
        a drop whose notice was lost with its Scan is still listed."""
        told = sum(1 for entry in self.skipped_frames if entry["stage"] == "odometry")
        for _ in range(self.frames_dropped_upstream - told):
            self.skipped_frames.append({"frame": None, "stamp_ns": None, "topics": [], "stage": "odometry",
                                        "reason": "dropped by the odometry's overload policy; its details were "
                                                  "lost with the Scan that carried them"})
        dropped = max(self.frames_dropped_upstream, told)
        if self.skipped_frames:
            stages = {}
            for entry in self.skipped_frames:
                stages[entry["stage"]] = stages.get(entry["stage"], 0) + 1
            self.problems.append(f"{len(self.skipped_frames)} frames not labelled, listed in skipped_frames ("
                                 + ", ".join(f"{n} by {stage}" for stage, n in sorted(stages.items())) + ")")
        return dropped

    def finish(self, frames_expected: int, interrupted: bool = False) -> None:
        self.finished = True
        dropped = self._account_for_drops()
        frames_in = frames_expected + dropped
        if self.kitti:
            self.kitti.finish()
            self.problems.extend(self.kitti.problems)
        if self._bag():  # opened now when no frame came: an empty, valid labels.mcap
            self.bag.close()
        summary = {
            "complete": not interrupted and self.frames_done == frames_in and not self.clouds_lost,
            "bag": self.params["source_bag"] or None,
            "frames_in": frames_in,  # frames the odometry formed: published + dropped by its overload policy
            "frames_out": self.frames_done,
            "frames_dropped": dropped,
            "clouds_lost": self.clouds_lost,  # sent, never received by the odometry: frames_in does not count them
            "skipped_frames": self.skipped_frames,
            "player_messages": self.player_counts,
            "stage_ms_median": self.stage_times,
            "wall_s": round(time.monotonic() - self.started, 3),
            "problems": self.problems,
            "frames": self.frame_report,
            # sequences/00, 01, ...: a new one whenever 65,535 instance ids are used (writer_core)
            "semantic_kitti_sequences": self.kitti.sequences() if self.kitti else [],
            "tf_static": {child: parent for child, (parent, _) in sorted(self.tf_static.items())},
        }
        write_run_summary(self.run_dir / "run.json", summary)
        self.summary_written = True
        if not interrupted:
            self.end_pub.publish(make_stream_end(self, {"frames": self.frames_done}, self.frames_done,
                                                 "complete" if self.ok else "incomplete"))
        self.get_logger().info(f"wrote {self.frames_done}/{frames_in} frames to {self.run_dir}"
                               + (f" ({len(self.skipped_frames)} skipped, listed in run.json)"
                                  if self.skipped_frames else ""))

    def destroy_node(self) -> None:
        """Stopped before the end of stream (Ctrl-C, a dead stage): close what was written, so
        every label already on disk stays valid, the MCAP is readable and run.json says so."""
        if not self.finished:
            self.problems.append(f"run stopped before the end of stream after {self.frames_done} frames")
            self.finish((self.end.expected or {}).get(graph_topics.SCAN, self.frames_done), interrupted=True)
        super().destroy_node()

    @property
    def ok(self) -> bool:
        return self.finished and self.frames_done == (self.end.expected or {}).get(graph_topics.SCAN, -1)


def main(argv: list[str] | None = None) -> int:
    return run_node(WriterNode, argv, until=lambda node: node.finished,
                    exit_code=lambda node: 0 if node.ok else 1)


if __name__ == "__main__":
    sys.exit(main())
