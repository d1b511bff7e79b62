"""The `salt` command's own node: progress from the writer's acknowledgements, and the
end-of-stream signal for live runs."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable

import rclpy
import rclpy.executors
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from salt_common import topics as graph_topics
from salt_common.ros_stage import control_qos, data_qos, make_stream_end
from salt_msgs.msg import FrameAck, StreamEnd


class MonitorNode(Node):
    def __init__(self, context: rclpy.Context | None = None) -> None:
        super().__init__("salt_monitor", context=context)
        self.frames_done = 0
        self.create_subscription(FrameAck, graph_topics.ACK, self.on_ack, data_qos())
        self.end_pub = self.create_publisher(StreamEnd, graph_topics.end_of(graph_topics.PLAYER), control_qos())

    def on_ack(self, msg: FrameAck) -> None:
        self.frames_done = max(self.frames_done, int(msg.frames_done))

    def end_stream(self) -> None:
        """Live mode: nothing more comes; every stage flushes what it has."""
        self.end_pub.publish(make_stream_end(self, {}, 0, "shutdown"))

    def publisher_reliabilities(self, topic: str) -> list[str]:
        return publisher_reliabilities(self, topic)


def publisher_reliabilities(node: Node, topic: str) -> list[str]:
    """'reliable' / 'best_effort' for each publisher of ``topic`` the DDS discovery of ``node`` knows of."""
    return [_RELIABILITY.get(info.qos_profile.reliability, "reliable")
            for info in node.get_publishers_info_by_topic(topic)]


_RELIABILITY = {ReliabilityPolicy.BEST_EFFORT: "best_effort", ReliabilityPolicy.RELIABLE: "reliable"}


def choose_sensor_reliability(publishers: dict[str, list[str]]) -> str:
    """The subscription reliability for live sensor topics, from their publishers' (topic -> one
    entry per publisher): reliable only when every topic has publishers and all are reliable;
    else best effort, which also receives from reliable publishers (one that appears later too),
    while a reliable subscription never receives from a best-effort driver."""
    found = [kind for kinds in publishers.values() for kind in kinds]
    if all(publishers.values()) and found and all(kind == "reliable" for kind in found):
        return "reliable"
    return "best_effort"


class TopicWatch:
    """Warnings about live sensor topics that nobody publishes, or only with a QoS the subscription
    cannot receive from: the first ``first_after_s`` after start (discovery takes a moment), then
    every ``repeat_s`` while it lasts (pure core: ``publishers`` gives the reliabilities of a topic's
    publishers)."""

    def __init__(self, topics: list[str], subscribed: str, publishers: Callable[[str], list[str]],
                 domain_id: int, started: float | None = None, first_after_s: float = 3.0,
                 repeat_s: float = 30.0) -> None:
        self.topics, self.subscribed, self.publishers = list(topics), subscribed, publishers
        self.domain_id, self.first_after_s, self.repeat_s = domain_id, first_after_s, repeat_s
        self.started = time.monotonic() if started is None else started
        self._last_warned: dict[str, float] = {}
        self.last_check = -float("inf")  # the caller's rate limit on graph queries

    def problem(self, topic: str) -> str | None:
        kinds = self.publishers(topic)
        if not kinds:
            return (f"no publisher on '{topic}' (ROS_DOMAIN_ID {self.domain_id}, discovery "
                    f"{os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')}): is the driver running, on this "
                    "domain? On another host: export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET or give --static-peers")
        if self.subscribed == "reliable" and "reliable" not in kinds:
            return (f"incompatible QoS on '{topic}': its publisher is best_effort and the subscription reliable, "
                    "so no cloud arrives; set odometry.sensor_reliability: best_effort (or leave it unset)")
        return None

    def say(self) -> None:
        """The warnings due now on stderr, the graph queried at most once a second: a live run that receives
        nothing otherwise waits in silence."""
        if time.monotonic() - self.last_check >= 1.0:
            self.last_check = time.monotonic()
            for warning in self.check():
                print(f"\nsalt live: warning: {warning}", file=sys.stderr, flush=True)

    def check(self, now: float | None = None) -> list[str]:
        now = time.monotonic() if now is None else now
        if now - self.started < self.first_after_s:
            return []
        warnings = []
        for topic in self.topics:
            problem = self.problem(topic)
            if problem is None:
                self._last_warned.pop(topic, None)
            elif now - self._last_warned.get(topic, -float("inf")) >= self.repeat_s:
                self._last_warned[topic] = now
                warnings.append(problem)
        return warnings


class Monitor:
    """MonitorNode in its own rclpy context, spun from the `salt` main loop."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        # No rclpy signal handler here: it would shut the context down on Ctrl-C, and live
        # mode still needs to publish the end of stream after the first Ctrl-C.
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = MonitorNode(context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    @property
    def frames_done(self) -> int:
        return self.node.frames_done

    def spin(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def end_stream(self) -> None:
        self.node.end_stream()

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)
