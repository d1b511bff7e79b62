"""Odometry node: merges 1..N LiDAR topics into one salt_msgs/Scan with a KISS-ICP pose."""

from __future__ import annotations

import sys
import time
from collections import deque
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry as OdometryMsg
from nav_msgs.msg import Path
from rclpy.node import Node
from sensor_msgs.msg import Imu, PointCloud2

from salt_aggregation.frame_queue import FrameQueue, InFlightWindow
from salt_aggregation.imu_prior import GyroIntegrator
from salt_aggregation.odometry_stage import OdometryStage, OdometryStageConfig, parse_extrinsics
from salt_aggregation.sync import FrameSynchroniser, PendingFrame
from salt_aggregation.tf_extrinsics import TfExtrinsics
from salt_common import topics as graph_topics
from salt_common.config import param_specs
from salt_common.params import ParamSpec
from salt_common.ros_msgs import matrix_to_pose, ns_to_time, stamp_to_ns, to_ros_pointcloud2
from salt_common.ros_stage import (
    DATA_DEPTH,
    control_qos,
    data_qos,
    declare_config,
    make_stream_end,
    run_node,
    sensor_qos,
    stream_end_counts,
    tf_static_qos,
)
from salt_common.stream import EndOfStream
from salt_common.transforms import xyzquat_to_matrix
from salt_msgs.msg import FrameAck, Scan, SkippedFrame, StreamEnd

# The stage's parameters come from OdometryStageConfig's knobs; these two are the node's own.
NODE_PARAMS = [
    ParamSpec("input_end_topic", graph_topics.end_of(graph_topics.PLAYER), "StreamEnd topic of the input"),
    ParamSpec("end_timeout_s", 30.0, "after the end of stream, how long to wait for clouds still in "
              "flight before flushing", min_value=0.0, max_value=3600.0),
]
PARAMS = param_specs(OdometryStageConfig) + NODE_PARAMS


class OdometryNode(Node):
    def __init__(self, **kwargs: Any) -> None:  # kwargs: rclpy Node's (context, parameter_overrides)
        super().__init__("odometry", **kwargs)
        self.params, self.config = declare_config(self, OdometryStageConfig, PARAMS)
        config = self.config
        topics = list(self.config.lidar_topics)
        self.topics = topics
        self.extrinsics = parse_extrinsics(topics, list(self.config.lidar_extrinsics))
        # Live: extrinsics by each cloud's frame_id through the static TF tree, unless given.
        self.tf = TfExtrinsics(topics, self.config.base_frame, self.extrinsics, self.config.tf_wait_s,
                               self.config.tf_static_topic)
        self.tf_live = not self.extrinsics and bool(self.config.tf_static_topic)
        self.sync = FrameSynchroniser(topics, int(self.config.sync_tolerance_ms * 1e6),
                                      self.config.max_wait_s, self.config.max_pending_frames)
        self.gyro: GyroIntegrator | None = None
        self.imu_wait_started: float | None = None
        self.imu_stalled = False
        if self.config.imu_topic:
            self._subscribe_imu()
        # the merge, IMU prior, KISS-ICP and deskewing: the pure core (the composed runner calls it too)
        self.stage = OdometryStage(topics, self.extrinsics, config.odometry(), list(config.intensity_scales),
                                   config.deskew_cloud, self.gyro)
        self.end = EndOfStream()
        self.stage_ms: list[float] = []
        # the recent track (RViz needs no more); turned into a Path message only while someone listens
        self.track: deque[PoseStamped] = deque(maxlen=2000)
        self._connect()
        self._set_up_overload_policy()
        self.get_logger().info(f"merging {topics} into /salt/scan ({self.params['odometry_backend']})")
        self._log_policy()

    def _connect(self) -> None:
        """Publishers, the clouds' and the end of stream's subscriptions, live /tf_static, timers."""
        self.scan_pub = self.create_publisher(Scan, graph_topics.SCAN, data_qos())
        self.end_pub = self.create_publisher(StreamEnd, graph_topics.end_of(graph_topics.SCAN), control_qos())
        self.odom_pub = self.create_publisher(OdometryMsg, graph_topics.ODOMETRY, data_qos())
        self.path_pub = self.create_publisher(Path, graph_topics.PATH, data_qos(4))
        for topic in self.topics:
            self.create_subscription(PointCloud2, topic, lambda msg, t=topic: self.on_cloud(t, msg),
                                     sensor_qos(self.config.sensor_reliability))
        self.create_subscription(StreamEnd, self.params["input_end_topic"], self.on_end, control_qos())
        if self.tf_live:
            self._subscribe_tf_static()
        self.create_timer(0.2, self.check_end)
        self.create_timer(0.1, self.poll_sync)

    def _subscribe_imu(self) -> None:
        quaternion = list(self.config.imu_orientation_in_base)
        if len(quaternion) != 4:
            raise ValueError("parameter 'odometry.imu_orientation_in_base': expected 4 numbers "
                             f"[qx, qy, qz, qw], got {len(quaternion)}")
        self.gyro = GyroIntegrator(self.config.imu_max_gap_s,
                                   imu_to_base=xyzquat_to_matrix([0.0, 0.0, 0.0, *quaternion])[:3, :3])
        self.create_subscription(Imu, self.config.imu_topic, self.on_imu,
                                 sensor_qos(self.config.sensor_reliability, burst=True))

    def _subscribe_tf_static(self) -> None:
        try:  # built by scripts/setup.sh (the ROS wheels lack it)
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.tf_live = False
            self.get_logger().warning(f"tf2_msgs is not installed (scripts/setup.sh builds it): "
                                      f"{self.params['tf_static_topic']} is not read; give "
                                      "odometry.lidar_extrinsics")
            return
        self.create_subscription(TFMessage, self.config.tf_static_topic, self.on_tf_static, tf_static_qos())

    def _set_up_overload_policy(self) -> None:
        self.ready_frames = FrameQueue(self.config.overload_policy, self.config.max_queued_frames)
        self.skipped: list[SkippedFrame] = []  # dropped frames, told to the writer with the next Scan
        drop_oldest = self.config.overload_policy == "drop_oldest"
        self.window = InFlightWindow(self.config.in_flight_frames if drop_oldest else 0,
                                     self.config.in_flight_timeout_s)
        self.ack_sub = None
        if self.window.max_frames:
            self.ack_sub = self.create_subscription(FrameAck, graph_topics.ACK, self.on_ack, data_qos())
        # Runs only while frames wait (cancelled when the queue is empty): an idle 2 ms timer alone
        # costs a third of a core in rclpy's executor.
        self.process_timer = self.create_timer(0.002, self.process_next)
        self.process_timer.cancel()

    def _log_policy(self) -> None:
        limit = self.config.max_queued_frames
        if self.config.overload_policy == "drop_oldest":
            window = f"{self.window.max_frames} frames" if self.window.max_frames else "no limit"
            self.get_logger().info(f"overload_policy drop_oldest: at most {limit} frames wait here (the oldest "
                                   f"beyond are dropped, logged and listed in run.json); in flight to the writer: "
                                   f"{window}")
        else:
            self.get_logger().info(
                f"overload_policy block: no frame is dropped here; the input must wait for the graph (the lockstep "
                f"player does). Live input cannot be blocked: while more than {limit} frames wait, clouds stay in "
                f"DDS's keep-last queue (depth {DATA_DEPTH} per topic), which loses the oldest uncounted; use "
                "drop_oldest for live input")

    def on_cloud(self, topic: str, msg: PointCloud2) -> None:
        # Only bookkeeping here: the merge and KISS-ICP run from a timer, so every topic's
        # queue is drained promptly and the sync's wall-time waits measure real arrival.
        self.end.count(topic)
        if self.tf_live:
            self._log_info(self.tf.saw_cloud(topic, msg.header.frame_id))
        self._queue(self.sync.add(topic, stamp_to_ns(msg.header.stamp), msg))
        self._report_unmatched()

    def _queue(self, frames: list[PendingFrame]) -> None:
        for dropped in self.ready_frames.push(frames):
            self.get_logger().warning(dropped.notice())
            self.skipped.append(SkippedFrame(stamp_ns=dropped.stamp_ns, topics=list(dropped.topics),
                                             stage="odometry", reason=dropped.reason))
        # block: process here, before this callback returns, so the executor takes no more clouds
        # than the node processes and the overflow stays in DDS's bounded queue.
        while self.ready_frames.over_limit and not self._held(self.ready_frames.head):
            self._publish_next()
        if self.ready_frames and self.process_timer.is_canceled():
            self.process_timer.reset()

    def on_ack(self, msg: FrameAck) -> None:
        self.window.acknowledged(int(msg.frame_index), time.monotonic())

    def on_imu(self, msg: Imu) -> None:
        rate = msg.angular_velocity
        self.imu_stalled = False
        accepted = self.gyro.add(stamp_to_ns(msg.header.stamp), [rate.x, rate.y, rate.z])
        if not accepted and self.gyro.rejected in (1, 100):  # first and 100th: a hint, not a flood
            self.get_logger().warning(f"topic '{self.params['imu_topic']}', field 'angular_velocity': sample "
                                      f"{self.gyro.samples + self.gyro.rejected} not finite or out of order; "
                                      f"left out ({self.gyro.rejected} so far)")

    def process_next(self) -> None:
        if self.ready_frames and self._window_allows() and not self._held(self.ready_frames.head):
            self._publish_next()
        if not self.ready_frames:
            self.process_timer.cancel()

    def _publish_next(self) -> None:
        self.publish_frame(self.ready_frames.pop())
        self.imu_wait_started = None

    def _window_allows(self) -> bool:
        """drop_oldest: hold frames while the graph has in_flight_frames unacknowledged (only once the
        writer's acknowledgements are matched: a graph without a writer is not held)."""
        if self.ack_sub is None or self.ack_sub.get_publisher_count() < 1:
            return True
        timeouts = self.window.timeouts
        allowed = self.window.allows(time.monotonic())
        if self.window.timeouts != timeouts:
            self.get_logger().warning(
                f"frame {self.stage.frame_index}: no acknowledgement on /salt/ack for {self.window.timeout_s:.0f} s "
                f"with "
                f"{self.window.in_flight()} frames in flight; publishing one more anyway")
        return allowed

    def _held(self, frame: PendingFrame) -> bool:
        return self._waiting_for_tf(frame) or self._waiting_for_imu(frame)

    @property
    def tf_gave_up(self) -> bool:
        return self.tf.gave_up

    def on_tf_static(self, msg) -> None:  # tf2_msgs/TFMessage
        refused, found = self.tf.add_message(msg)
        for warning in refused:
            self.get_logger().warning(warning)
        self._log_info(found)

    def _log_info(self, lines: list[str]) -> None:
        for line in lines:
            self.get_logger().info(line)

    def _waiting_for_tf(self, frame: PendingFrame) -> bool:
        """Hold the first frames (at most tf_wait_s) until every LiDAR of the frame has its transform."""
        if not self.tf_live:
            return False
        hold, warnings = self.tf.waiting(list(frame.clouds))
        for warning in warnings:
            self.get_logger().warning(warning)
        return hold

    def _waiting_for_imu(self, frame: PendingFrame) -> bool:
        """Hold a frame (at most imu_wait_s) until an IMU sample at or after its stamp has arrived, so
        the rotation prior never depends on when samples happen to arrive (replays give the same
        poses every time). Samples can lag the clouds by seconds on a loaded machine (the executor
        takes one message per subscription per cycle; DDS repairs a lost sample only at its next
        heartbeat). After a wait runs out the IMU counts as stalled and no frame waits again until a
        new sample arrives: an IMU that stops costs one wait, not one per frame."""
        if self.gyro is None or self.stage.previous_stamp_ns is None or self.imu_stalled:
            return False
        if self.gyro.complete_until(frame.stamp_ns):
            return False
        now = time.monotonic()
        self.imu_wait_started = self.imu_wait_started or now
        if now - self.imu_wait_started < self.config.imu_wait_s:
            return True
        self.imu_stalled = True
        self.get_logger().warning(
            f"frame {self.stage.frame_index}: topic '{self.params['imu_topic']}': no sample up to the frame's stamp "
            f"after {self.params['imu_wait_s']:.1f} s; going on without the IMU prior until it sends again")
        return False

    def poll_sync(self) -> None:
        self._queue(self.sync.poll())
        self._report_unmatched()

    def on_end(self, msg: StreamEnd) -> None:
        counts = stream_end_counts(msg)
        self.end.announce({t: counts.get(t, 0) for t in self.topics})

    def check_end(self) -> None:
        if self.ready_frames:
            return  # frames still to process before the end can be announced
        if self.end.ready(self.params["end_timeout_s"]):
            lost = self.end.missing()  # announced by the sender, never received (lost in transport)
            for topic, n in lost.items():
                self.get_logger().error(f"end of stream: {n} clouds of '{topic}' never arrived")
            for frame in self.sync.flush():
                self.publish_frame(frame)
            self._report_unmatched()
            dropped = self.ready_frames.dropped
            counts = {graph_topics.SCAN: self.stage.frame_index, StreamEnd.DROPPED_FRAMES: dropped,
                      **{StreamEnd.LOST_PREFIX + t: n for t, n in lost.items()}}
            self.end_pub.publish(make_stream_end(self, counts, self.stage.frame_index, "end_of_stream", self.stage_ms))
            median = float(np.median(self.stage_ms)) if self.stage_ms else 0.0
            self.get_logger().info(f"end of stream after {self.stage.frame_index} frames; median {median:.1f} ms/frame")
            if dropped:
                self.get_logger().warning(f"{dropped} frames dropped by overload_policy drop_oldest "
                                          f"(max_queued_frames {self.params['max_queued_frames']}); listed in run.json")
            if self.gyro is not None:
                self.get_logger().info(
                    f"IMU '{self.params['imu_topic']}': {self.gyro.samples} samples, rotation prior in "
                    f"{self.stage.odometry.prior_frames} frames, {self.stage.frames_without_imu} frames without IMU "
                    "coverage (constant-velocity prediction)")

    def _report_unmatched(self) -> None:
        while self.sync.unmatched:
            self.get_logger().warning(self.sync.unmatched.pop(0))

    def publish_frame(self, frame: PendingFrame) -> None:
        started = time.perf_counter()
        out = self.stage.push(frame)
        scan = Scan()
        scan.header.stamp = ns_to_time(out.stamp_ns)
        scan.header.frame_id = self.config.base_frame
        scan.frame_index = out.frame_index
        scan.cloud = to_ros_pointcloud2(out.points, scan.header)
        scan.pose = matrix_to_pose(out.pose)
        scan.odom_frame_id = self.config.odom_frame
        scan.pose_valid = out.pose_valid
        scan.source_topics = out.source_topics
        scan.source_stamps = [ns_to_time(stamp) for stamp in out.source_stamps_ns]
        scan.source_point_counts = out.source_point_counts
        scan.raw_clouds = out.raw_clouds
        for warning in out.warnings:
            self.get_logger().warning(warning)
        # Frames dropped before this one ride along (already logged) so the writer can list them.
        scan.warnings = out.warnings
        scan.skipped_before, self.skipped = self.skipped, []
        self.scan_pub.publish(scan)
        self.window.sent()
        self._publish_odometry(scan)
        self.stage_ms.append((time.perf_counter() - started) * 1e3)

    def _publish_odometry(self, scan: Scan) -> None:
        odom = OdometryMsg()
        odom.header.stamp = scan.header.stamp
        odom.header.frame_id = scan.odom_frame_id
        odom.child_frame_id = scan.header.frame_id
        odom.pose.pose = scan.pose
        if self.odom_pub.get_subscription_count():
            self.odom_pub.publish(odom)
        stamped = PoseStamped()
        stamped.header = odom.header
        stamped.pose = scan.pose
        self.track.append(stamped)
        # a Path of up to 2,000 poses costs ~10 ms a frame to convert: only for a listener (RViz)
        if self.path_pub.get_subscription_count():
            path = Path()
            path.header.frame_id = self.config.odom_frame
            path.header.stamp = scan.header.stamp
            path.poses = list(self.track)
            self.path_pub.publish(path)


def main(argv: list[str] | None = None) -> int:
    return run_node(OdometryNode, argv)


if __name__ == "__main__":
    sys.exit(main())
