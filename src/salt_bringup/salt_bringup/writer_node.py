"""Writer node: joins /salt/scan with /salt/labels by frame index and writes the outputs:
per-LiDAR PointLabels, the labeled PointCloud2, the output MCAP, the SemanticKITTI
folder and run.json; acknowledges every frame for the lockstep player."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import PointCloud2

from salt_bringup.writer_core import RunLedger, SemanticKittiWriter, WriterConfig, split_labels, write_run_summary
from salt_common import topics as graph_topics
from salt_common.bag import BagWriter
from salt_common.config import param_specs
from salt_common.frame_join import FrameJoin, JoinedFrame, JoinInput
from salt_common.pointcloud import PointCloudError, pointcloud2_to_array, structured
from salt_common.ros_msgs import as_u32, stamp_to_ns, to_ros_pointcloud2, u32_array
from salt_common.ros_stage import (
    control_qos,
    data_qos,
    declare_config,
    end_topic,
    make_stream_end,
    run_node,
    stream_end_counts,
)
from salt_common.stream import EndOfStream
from salt_common.transforms import pose_msg_to_matrix, xyzquat_to_matrix
from salt_common.typestore import TF_MESSAGE, tf_message
from salt_msgs.msg import FrameAck, PointLabels, Scan, StreamEnd

PARAMS = param_specs(WriterConfig)  # every parameter is a knob of WriterConfig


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
    def __init__(self, **node_kwargs: Any) -> None:  # rclpy Node's (context, parameter_overrides)
        super().__init__("writer", **node_kwargs)
        self.params, self.config = declare_config(self, WriterConfig, PARAMS)
        if not self.config.out_dir:
            raise ValueError("parameter 'writer.out_dir' is empty")
        self.run_dir = Path(self.config.out_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.labels_topic = self.config.labels_topic
        self.kitti = SemanticKittiWriter(self.run_dir) if self.config.write_kitti else None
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
        # scans and labels joined by frame index, each frame written as soon as both are in
        self.join = FrameJoin([JoinInput(graph_topics.SCAN), JoinInput(self.labels_topic)], ordered=False)
        self.ledger = RunLedger()  # what run.json says: frames written, skipped, problems
        self.end = EndOfStream(required=(graph_topics.SCAN, self.labels_topic))
        self.finished = False  # finish() has begun (it runs once)
        self.summary_written = False  # ... and run.json is on disk: what a launcher in this process waits for
        self.started = time.monotonic()
        self._connect()

    def _connect(self) -> None:
        """Publishers and subscriptions; the question to the odometry about the extrinsics it merged with."""
        self.label_pubs: dict[str, object] = {}
        for topic in [t for t in self.config.lidar_topics if t]:
            self._label_publisher(f"{graph_topics.LIDAR_LABELS_PREFIX}{lidar_name(topic)}")
        self.ack_pub = self.create_publisher(FrameAck, graph_topics.ACK, data_qos())
        self.cloud_pub = self.create_publisher(PointCloud2, graph_topics.LABELED_CLOUD, data_qos(8))
        self.end_pub = self.create_publisher(StreamEnd, graph_topics.end_of(graph_topics.WRITER), control_qos())
        self.create_subscription(Scan, graph_topics.SCAN, self.on_scan, data_qos())
        self.create_subscription(PointLabels, self.labels_topic, self.on_labels, data_qos())
        self.create_subscription(StreamEnd, graph_topics.end_of(graph_topics.SCAN), self.on_scan_end, control_qos())
        self.create_subscription(StreamEnd, end_topic(self.labels_topic), self.on_labels_end, control_qos())
        self.create_subscription(StreamEnd, graph_topics.end_of(graph_topics.PLAYER), self.on_player_end, control_qos())
        for topic in [t for t in self.config.stage_end_topics if t]:
            self.create_subscription(StreamEnd, topic, self.on_stage_end, control_qos())
        self.create_timer(0.2, self.check_end)
        if self.config.odometry_node and self.config.write_mcap:
            from rclpy.parameter_client import AsyncParameterClient

            self._param_client = AsyncParameterClient(self, self.config.odometry_node)
            self._param_names = ["lidar_topics", "lidar_extrinsics", "tf_static_topic"]
            self._extrinsics_timer = self.create_timer(0.5, self._ask_extrinsics)

    # --- inputs -------------------------------------------------------------------------
    def on_scan(self, scan: Scan) -> None:
        self.end.count(graph_topics.SCAN)
        for skipped in scan.skipped_before:
            self.ledger.skipped_before(scan.frame_index, skipped.stamp_ns, skipped.topics, skipped.stage,
                                       skipped.reason)
        self._write(self.join.add(graph_topics.SCAN, scan))

    def on_labels(self, labels: PointLabels) -> None:
        self.end.count(self.labels_topic)
        self._write(self.join.add(self.labels_topic, labels))

    def on_scan_end(self, msg: StreamEnd) -> None:
        self.end.announce({graph_topics.SCAN: int(msg.frames_sent)})
        counts = stream_end_counts(msg)
        self.ledger.scan_stream_ended(counts.get(StreamEnd.DROPPED_FRAMES, 0), {
            topic[len(StreamEnd.LOST_PREFIX):]: n for topic, n in counts.items()
            if topic.startswith(StreamEnd.LOST_PREFIX)})

    def on_labels_end(self, msg: StreamEnd) -> None:
        self.end.announce({self.labels_topic: int(msg.frames_sent)})
        self.ledger.labels_stream_ended(msg.sender, stream_end_counts(msg).get(StreamEnd.FAILED_FRAMES, 0))

    def on_player_end(self, msg: StreamEnd) -> None:
        self.ledger.player_counts = stream_end_counts(msg)

    def on_stage_end(self, msg: StreamEnd) -> None:
        self.ledger.stage_times[msg.sender] = float(msg.stage_ms_median)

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
        if self.bag is None and self.config.write_mcap:
            self.bag = BagWriter(self.run_dir / "labels.mcap", compression=self.config.mcap_compression).__enter__()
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

    def _write(self, frames: list[JoinedFrame]) -> None:
        for frame in frames:
            self._write_frame(frame.one(graph_topics.SCAN), frame.one(self.labels_topic))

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
        self.ledger.frame_written(index, len(points), len(np.unique(labels[labels > 0])),
                                  dict(zip(scan.source_topics, scan.source_point_counts, strict=True)), problems)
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
        if self.finished or not self.end.ready(self.config.end_timeout_s):
            return
        expected = self.end.expected[graph_topics.SCAN] if self.end.expected else 0
        held = self.join.flush()  # frames whose scan or labels never came
        self.ledger.end_of_stream(expected, [(frame.index, "scan" if frame.one(graph_topics.SCAN) is None else "labels")
                                             for frame in held])
        self.finish(expected)

    def finish(self, frames_expected: int, interrupted: bool = False) -> None:
        self.finished = True
        dropped = self.ledger.account_for_drops()
        frames_in = frames_expected + dropped
        if self.kitti:
            self.kitti.finish()
            self.ledger.problems.extend(self.kitti.problems)
        if self._bag():  # opened now when no frame came: an empty, valid labels.mcap
            self.bag.close()
        summary = {
            **self.ledger.summary(frames_in, dropped, interrupted),
            "bag": self.config.source_bag or None,
            "wall_s": round(time.monotonic() - self.started, 3),
            # sequences/00, 01, ...: a new one whenever 65,535 instance ids are used (writer_core)
            "semantic_kitti_sequences": self.kitti.sequences() if self.kitti else [],
            "tf_static": {child: parent for child, (parent, _) in sorted(self.tf_static.items())},
        }
        write_run_summary(self.run_dir / "run.json", summary)
        self.summary_written = True
        if not interrupted:
            self.end_pub.publish(make_stream_end(self, {"frames": self.frames_done}, self.frames_done,
                                                 "complete" if self.ok else "incomplete"))
        skipped = len(self.ledger.skipped_frames)
        self.get_logger().info(f"wrote {self.frames_done}/{frames_in} frames to {self.run_dir}"
                               + (f" ({skipped} skipped, listed in run.json)" if skipped else ""))

    @property
    def frames_done(self) -> int:
        return self.ledger.frames_done

    def destroy_node(self) -> None:
        """Stopped before the end of stream (Ctrl-C, a dead stage): close what was written, so
        every label already on disk stays valid, the MCAP is readable and run.json says so."""
        if not self.finished:
            self.ledger.problems.append(f"run stopped before the end of stream after {self.frames_done} frames")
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
