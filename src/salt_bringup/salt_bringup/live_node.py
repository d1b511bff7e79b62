"""`salt live --profile live`: the live profile on a robot's topics, one rclpy node in the `salt` process.

The subscriptions take the clouds (and IMU samples) as CDR bytes and only queue them with the time they
arrived; a worker thread hands them, in arrival order, to ``LiveGraph`` exactly as a bag replay does (the
same deserialisation, the same stages). The queue is unbounded on purpose: a machine that cannot keep up
shows a growing latency in run.json, and no frame is dropped. Each frame's labels go out on
``/salt/labels`` (PointLabels on the merged cloud) and ``/salt/labeled_cloud`` (for RViz / Foxglove) as
soon as they are made, and into the run folder as in `salt label`.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu, PointCloud2

from salt_aggregation.tf_extrinsics import TfExtrinsics
from salt_bringup.composed_writer import labeled_cloud
from salt_bringup.live_profile import LiveGraph
from salt_bringup.monitor import TopicWatch, publisher_reliabilities
from salt_common import topics as graph_topics
from salt_common.ros_stage import data_qos, sensor_qos, tf_static_qos
from salt_common.typestore import get_typestore, make_point_labels
from salt_msgs.msg import PointLabels

__all__ = ["LiveProfileNode", "run_live_profile_node", "run_on_robot"]

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
IMU_TYPE = "sensor_msgs/msg/Imu"


class LiveProfileNode(Node):
    """Robot topics in, ``LiveGraph`` on a worker thread, labels out."""

    def __init__(self, graph: LiveGraph, reliability: str, tf: TfExtrinsics | None = None,
                 **node_kwargs: Any) -> None:
        super().__init__("salt_live", **node_kwargs)
        self.graph = graph
        self.tf = tf
        if tf is not None:
            from tf2_msgs.msg import TFMessage  # built by scripts/setup.sh (the ROS wheels lack it)

            self.create_subscription(TFMessage, tf.source, self._on_tf_static, tf_static_qos())
        self.store = get_typestore()
        self.inbox: queue.Queue = queue.Queue()  # (type, topic, CDR bytes, arrival s); None ends the worker
        self.failure: BaseException | None = None
        self.inputs = [self.create_subscription(PointCloud2, topic, partial(self._arrived, CLOUD_TYPE, topic),
                                                sensor_qos(reliability), raw=True) for topic in graph.sync.topics]
        if graph.imu_topic:
            self.inputs.append(self.create_subscription(Imu, graph.imu_topic,
                                                        partial(self._arrived, IMU_TYPE, graph.imu_topic),
                                                        sensor_qos(reliability, burst=True), raw=True))
        self.labels_pub = self.create_publisher(PointLabels, graph_topics.LABELS, data_qos(8))
        self.cloud_pub = self.create_publisher(PointCloud2, graph_topics.LABELED_CLOUD, data_qos(8))
        graph.on_labels = self._publish
        self.worker = threading.Thread(target=self._work, name="salt-live-profile", daemon=True)

    def stop_input(self) -> None:
        """No more clouds: what was received is still labelled (and published)."""
        for subscription in self.inputs:
            self.destroy_subscription(subscription)
        self.inputs = []
        self.inbox.put(None)

    def _on_tf_static(self, msg: Any) -> None:
        refused, found = self.tf.add_message(msg)
        for warning in refused:
            self.get_logger().warning(warning)
        for line in found:
            self.get_logger().info(line)

    def _await_transform(self, topic: str, frame_id: str) -> None:
        """The first clouds wait (at most odometry.tf_wait_s) for their LiDAR's static transform; the
        subscriptions go on queueing meanwhile."""
        for line in self.tf.saw_cloud(topic, frame_id):
            self.get_logger().info(line)
        while True:
            hold, warnings = self.tf.waiting([topic])
            for warning in warnings:
                self.get_logger().warning(warning)
            if not hold:
                return
            time.sleep(0.05)

    def _arrived(self, msgtype: str, topic: str, raw: bytes) -> None:
        self.inbox.put((msgtype, topic, bytes(raw), time.monotonic()))

    def _work(self) -> None:
        try:
            while (item := self.inbox.get()) is not None:
                msgtype, topic, raw, arrival = item
                msg = self.store.deserialize_cdr(raw, msgtype)
                if msgtype == CLOUD_TYPE:
                    if self.tf is not None:
                        self._await_transform(topic, msg.header.frame_id)
                    self.graph.writer.keep_raw(topic, msg, raw)
                    stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                    self.graph.push_cloud(topic, stamp_ns, msg, arrival_s=arrival)
                else:
                    self.graph.push_imu(msg)
        except BaseException as error:  # said by run_live_profile_node; the node stops taking input
            self.failure = error

    def _publish(self, frame: Any, labels: np.ndarray) -> None:
        base = self.graph.writer.base_frame
        self.labels_pub.publish(bytes(self.store.serialize_cdr(make_point_labels(
            labels, frame.stamp_ns, base, frame.frame_index, graph_topics.SCAN, "segment_id"),
            "salt_msgs/msg/PointLabels")))
        if self.cloud_pub.get_subscription_count() == 0:
            return  # nobody shows the labelled cloud now (no RViz / Foxglove): labels.mcap's writer makes it
        cdr = bytes(self.store.serialize_cdr(labeled_cloud(frame, labels, base), CLOUD_TYPE))
        self.cloud_pub.publish(cdr)
        self.graph.writer.keep_labeled_cloud(frame, cdr)  # labels.mcap stores the same bytes


def run_live_profile_node(params: dict, out: Path, reliability: str, domain_id: int
                          ) -> tuple[LiveGraph, BaseException | None]:
    """Until Ctrl-C: subscribe, label, publish (and say when a sensor topic has no publisher, or one with a QoS
    the subscription cannot receive); then the clouds received are labelled to the last and the run folder
    written. Returns the graph (its counts) and the worker's failure, if any."""
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)  # Ctrl-C is ours: flush first
    graph = LiveGraph(params, out)
    graph.start()
    odometry = graph.odometry_values
    tf = None
    if not graph.odometry.extrinsics and odometry["tf_static_topic"]:
        # no extrinsics given: by each cloud's frame id from the robot's /tf_static, as the odometry node does
        tf = TfExtrinsics(graph.sync.topics, odometry["base_frame"], graph.odometry.extrinsics, odometry["tf_wait_s"],
                          odometry["tf_static_topic"])
        graph.writer.extrinsics = graph.odometry.extrinsics  # labels.mcap's /tf_static: the transforms found
    node = LiveProfileNode(graph, reliability, tf, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.worker.start()
    sensors = [*graph.sync.topics, *([graph.imu_topic] if graph.imu_topic else [])]
    watch = TopicWatch(sensors, reliability, partial(publisher_reliabilities, node), domain_id)
    try:
        while node.failure is None:
            executor.spin_once(timeout_sec=0.2)
            watch.say()
    except KeyboardInterrupt:
        pass
    finally:
        node.stop_input()
        node.worker.join()
        if node.failure is None:
            graph.finish()
        else:
            graph.stop()
        node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)
    return graph, node.failure


def run_on_robot(params: dict, out: Path, domain_id: int) -> int:
    """`salt live --profile live` once its parameters are resolved (the sensor QoS chosen): until Ctrl-C; the
    exit status, and what was received and labelled said on stderr."""
    from salt_bringup.exit_status import ExitStatus
    from salt_bringup.options import print_summary
    from salt_bringup.params_file import dump_params

    odometry = params["odometry"]
    sensors = [*odometry["lidar_topics"], *([odometry["imu_topic"]] if odometry.get("imu_topic") else [])]
    dump_params(params, out / "params.yaml")
    print(f"salt live --profile live: ROS_DOMAIN_ID {domain_id}, topics {sensors}; Ctrl-C to stop", file=sys.stderr)
    graph, failure = run_live_profile_node(params, out, odometry.get("sensor_reliability", "reliable"), domain_id)
    print_summary(out)
    received = ", ".join(f"{topic} {count}" for topic, count in sorted(graph.writer.inputs.items()))
    print(f"salt live --profile live: messages received {received or 'none'}; {graph.writer.frames_done} frames "
          f"labelled{graph.summary_note()}", file=sys.stderr)
    if failure is not None:
        print(f"salt live: the live profile failed: {type(failure).__name__}: {failure}", file=sys.stderr)
        return ExitStatus.STAGE_DIED
    return ExitStatus.OK
