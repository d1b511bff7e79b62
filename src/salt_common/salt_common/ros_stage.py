"""rclpy pieces every stage node shares: QoS, end-of-stream messages, error reporting."""

from __future__ import annotations

from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from salt_msgs.msg import StreamEnd

DATA_DEPTH = 64


def data_qos(depth: int = DATA_DEPTH) -> QoSProfile:
    """Reliable, keep-last ``depth``: clouds must never be lost (best effort loses most)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def control_qos() -> QoSProfile:
    """Reliable and transient-local: a late joiner still gets the last control message."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def end_topic(topic: str) -> str:
    return topic.rstrip("/") + "/end"


def make_stream_end(node: Any, counts: dict[str, int], frames_sent: int, reason: str,
                    stage_ms: list[float] | None = None) -> StreamEnd:
    msg = StreamEnd()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.sender = node.get_name()
    msg.frames_sent = int(frames_sent)
    msg.topics = list(counts)
    msg.counts = [int(v) for v in counts.values()]
    msg.reason = reason
    if stage_ms:
        import numpy as np

        msg.stage_ms_median = float(np.median(stage_ms))
    return msg


def stream_end_counts(msg: StreamEnd) -> dict[str, int]:
    return dict(zip(msg.topics, (int(c) for c in msg.counts), strict=True))


READY_TOPIC = "/salt/ready"


class ReadinessReporter:
    """Says on /salt/ready when every publisher of this node has matched all the
    subscribers the graph has for its topic (parameter ``ready_links``: 'topic=N').

    The player starts only when every node has said so, so no stage publishes into a
    link DDS has not matched yet (a subscriber discovered late misses those messages),
    and a link that never matches is named instead of hanging the run.
    """

    def __init__(self, node: Any, warn_after_s: float = 10.0):
        import time

        from rcl_interfaces.msg import ParameterDescriptor
        from std_msgs.msg import String

        from salt_common.params import ParamSpec

        if not node.has_parameter("ready_links"):
            node.declare_parameter("ready_links", [""], ParameterDescriptor(
                description="'topic=N': subscribers each of this node's publishers must match before it "
                            "reports ready (filled by `salt` from the graph)"))
        entries = ParamSpec("ready_links", [""], "").validate(node.get_parameter("ready_links").value)
        self.wanted = {}
        for entry in entries:
            if entry:
                topic, _, count = entry.partition("=")
                self.wanted[topic] = int(count or 1)
        self.node = node
        self.ready = False
        self.started = time.monotonic()
        self.warned_at = self.started
        self.warn_after_s = warn_after_s
        self._clock = time.monotonic
        self._msg = String(data=node.get_name())
        self.pub = node.create_publisher(String, READY_TOPIC, control_qos())
        self.timer = node.create_timer(0.05, self.check)

    def shortfall(self) -> dict[str, tuple[int, int]]:
        """topic -> (matched, wanted) for the links not matched yet."""
        matched: dict[str, int] = {}
        for publisher in self.node.publishers:
            if publisher.topic_name in self.wanted:
                matched[publisher.topic_name] = max(matched.get(publisher.topic_name, 0),
                                                    publisher.get_subscription_count())
        return {t: (matched.get(t, 0), n) for t, n in self.wanted.items()
                if t in matched and matched[t] < n}

    def check(self) -> None:
        if self.ready:
            return
        short = self.shortfall()
        if not short:
            self.ready = True
            self.pub.publish(self._msg)
            self.timer.cancel()
            return
        if self._clock() - self.warned_at > self.warn_after_s:
            self.warned_at = self._clock()
            self.node.get_logger().warning(
                "DDS has not matched every link yet: " + ", ".join(
                    f"'{t}' {m} of {n} subscribers" for t, (m, n) in short.items()))


def run_node(node_factory: Any, argv: list[str] | None = None, until: Any = None,
             exit_code: Any = None) -> int:
    """Standard ``main``: init, build the node, spin until shutdown or ``until(node)``.

    A bad parameter (or any ValueError at construction) exits 2 with a message that
    names it; ``exit_code(node)`` gives the status of a node that finished by itself.
    """
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=argv if argv is not None else sys.argv)
    node = None
    status = 0
    try:
        node = node_factory()
        readiness = ReadinessReporter(node)  # noqa: F841 - lives as long as the node
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not (until and until(node)):
            executor.spin_once(timeout_sec=0.1)
        status = exit_code(node) if exit_code else 0
    except (TimeoutError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr, flush=True)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        status = 0  # a requested stop (Ctrl-C, SIGTERM from `salt`) is a clean exit
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status
