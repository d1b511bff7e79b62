"""rclpy pieces every stage node shares: QoS, end-of-stream messages, error reporting."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from salt_common import topics as graph_topics
from salt_common.params import refuse_unknown_parameters
from salt_common.stream import EndOfStream
from salt_msgs.msg import PointLabels, StreamEnd

DATA_DEPTH = 64


def data_qos(depth: int = DATA_DEPTH) -> QoSProfile:
    """Reliable, keep-last ``depth``: clouds must never be lost (best effort loses most)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def burst_qos() -> QoSProfile:
    """Reliable, keep-all: for topics with many messages per frame (8 pseudo-images, 10-20 IMU samples).
    A keep-last writer overwrites samples not yet acknowledged once its depth is reached, and a
    sample DDS must repair (a fragment of a 3 MB image lost in a full socket buffer) is then gone for
    good: the stage waiting for it stalls the graph. Bounded all the same: lockstep (or the odometry's
    in-flight window when live) limits the frames in flight, hence the messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def sensor_qos(reliability: str, burst: bool = False) -> QoSProfile:
    """Subscription QoS for raw sensor topics (LiDAR clouds, IMU). "reliable": nothing is lost and
    the lockstep player paces the graph, but only reliable publishers match. "best_effort" also
    matches drivers publishing with the sensor-data QoS (best effort, which a reliable subscription
    never receives from); a fragment lost in a full socket buffer loses the whole cloud, so large
    clouds need large receive buffers (net.core.rmem_default)."""
    if reliability == "reliable":
        return burst_qos() if burst else data_qos()
    if reliability != "best_effort":
        raise ValueError(f"sensor reliability {reliability!r}: expected 'reliable' or 'best_effort'")
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000 if burst else DATA_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


def tf_static_qos() -> QoSProfile:
    """tf2's static listener QoS: reliable, transient local (a late joiner gets every broadcaster's
    latched transforms), depth 100."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def control_qos() -> QoSProfile:
    """Reliable and transient-local: a late joiner still gets the last control message."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def end_topic(topic: str) -> str:
    return graph_topics.end_of(topic)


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
        msg.stage_ms_median = median_ms(stage_ms)
    return msg


def declare_config(node: Any, config_type: type, specs: Sequence[Any]) -> tuple[dict[str, Any], Any]:
    """Declare ``specs`` (the knobs of ``config_type``, and any of the node's own) on ``node``: the values by
    name and the config built from them, validated (a bad knob is named, as "<node> parameters: ...")."""
    from salt_common.config import config_from_params, validated
    from salt_common.params import declare_parameters

    values = declare_parameters(node, list(specs))
    return values, validated(config_from_params(config_type, values), f"{node.get_name()} parameters")


def point_labels(header: Any, frame_index: int, source_topic: str, labels: Any,
                 encoding: str = "segment_id") -> PointLabels:
    """salt_msgs/PointLabels of a frame's points (``labels``: uint32 array) aligned with ``source_topic``'s cloud."""
    from salt_common.ros_msgs import u32_array

    out = PointLabels()
    out.header = header
    out.frame_index = int(frame_index)
    out.source_topic = source_topic
    out.source_stamp = header.stamp
    out.encoding = encoding
    out.labels = u32_array(labels)
    return out


def median_ms(stage_ms: Sequence[float]) -> float:
    """Median of a stage's per-frame times; 0 before its first frame."""
    import numpy as np

    return float(np.median(stage_ms)) if len(stage_ms) else 0.0


def stream_end_counts(msg: StreamEnd) -> dict[str, int]:
    return dict(zip(msg.topics, (int(c) for c in msg.counts), strict=True))


@dataclass
class StageReport:
    """What a stage reports once it has flushed at the end of its stream."""

    outputs: int  # messages sent on its output topic
    summary: str  # the info line logged
    stage_ms: list[float]  # per-frame processing times; the StreamEnd carries their median
    frames: int | None = None  # frames sent, where a frame is not one output message
    extra_counts: dict[str, int] | None = None  # more named counts for the StreamEnd (e.g. StreamEnd.FAILED_FRAMES)


class StageEnd:
    """End of stream of one stage.

    Listens to ``<input>/end`` of every input and counts what arrives (``count``); once
    every input's announced messages are in, or ``timeout_s`` after the last input
    announced its end, it calls ``finish`` (flush the core, return a StageReport),
    publishes ``<output_topic>/end`` and logs the report's summary. With ``missing_noun``
    it first logs, as an error, each input that fell short ("5 scans of '/t' never arrived").
    """

    def __init__(self, node: Any, inputs: Sequence[str], output_topic: str, timeout_s: float,
                 finish: Callable[[], StageReport], missing_noun: str | None = None,
                 period_s: float = 0.2) -> None:
        self.node = node
        self.output_topic = output_topic
        self.timeout_s = float(timeout_s)
        self.finish = finish
        self.missing_noun = missing_noun
        # Every input must announce its end: a join flushes only once all of them have.
        self.stream = EndOfStream(required=tuple(inputs))
        self.pub = node.create_publisher(StreamEnd, end_topic(output_topic), control_qos())
        for topic in inputs:
            node.create_subscription(StreamEnd, end_topic(topic), lambda msg, t=topic: self.on_end(t, msg),
                                     control_qos())
        self.timer = node.create_timer(period_s, self.check)

    def count(self, topic: str, n: int = 1) -> None:
        self.stream.count(topic, n)

    def on_end(self, topic: str, msg: StreamEnd) -> None:
        # The sender's count for this topic, else its frame count (a sender naming other topics).
        self.stream.announce({topic: stream_end_counts(msg).get(topic, int(msg.frames_sent))})

    def check(self) -> bool:
        """Flush and announce the end once the stream is complete; True on that one call."""
        if not self.stream.ready(self.timeout_s):
            return False
        logger = self.node.get_logger()
        if self.missing_noun:
            for topic, n in self.stream.missing().items():
                logger.error(f"end of stream: {n} {self.missing_noun} of '{topic}' never arrived")
        report = self.finish()
        frames = report.outputs if report.frames is None else report.frames
        counts = {self.output_topic: report.outputs, **(report.extra_counts or {})}
        self.pub.publish(make_stream_end(self.node, counts, frames, "end_of_stream", report.stage_ms))
        logger.info(report.summary)
        return True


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
        self.pub = node.create_publisher(String, graph_topics.READY, control_qos())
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
    return run_nodes([node_factory], argv,
                     until=(lambda nodes: until(nodes[0])) if until else None,
                     exit_code=(lambda nodes: exit_code(nodes[0])) if exit_code else None)


def run_nodes(node_factories: list[Any], argv: list[str] | None = None, until: Any = None,
              exit_code: Any = None) -> int:
    """``run_node`` for several nodes in one process (``salt_bringup.container``): one executor, each
    node with its readiness report; ``until`` / ``exit_code`` get the list of nodes."""
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=argv if argv is not None else sys.argv)
    nodes: list[Any] = []
    status = 0
    profiler = _profiler_from_env()
    try:
        executor = SingleThreadedExecutor()
        readiness = []  # the reporters live as long as their nodes
        for factory in node_factories:
            nodes.append(factory())
            readiness.append(ReadinessReporter(nodes[-1]))
            refuse_unknown_parameters(nodes[-1])
            executor.add_node(nodes[-1])
        while rclpy.ok() and not (until and until(nodes)):
            executor.spin_once(timeout_sec=0.1)
        status = exit_code(nodes) if exit_code else 0
    except (TimeoutError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr, flush=True)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        status = 0  # a requested stop (Ctrl-C, SIGTERM from `salt`) is a clean exit
    finally:
        if profiler is not None:
            profiler.disable()
            if nodes:  # a node that failed to start has nothing worth a profile
                name = "+".join(node.get_name() for node in nodes)
                profiler.dump_stats(os.path.join(os.environ["SALT_PROFILE_DIR"], f"{name}.prof"))
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status


def _profiler_from_env() -> Any:
    """``SALT_PROFILE_DIR=DIR`` (development): each node writes ``DIR/<node>.prof`` (cProfile) when it ends."""
    if not os.environ.get("SALT_PROFILE_DIR"):
        return None
    import cProfile

    os.makedirs(os.environ["SALT_PROFILE_DIR"], exist_ok=True)
    profiler = cProfile.Profile()
    profiler.enable()
    return profiler


class StageNode(Node):
    """The shape every one-input, one-output stage node shares (ground_split, ground_cluster, superframe):
    declares its parameters, subscribes ``input_topic``, publishes ``output_topic``, counts what arrives,
    times each message, and at the end of stream flushes the core and announces its own end.

    A subclass converts messages and calls its core: ``process(msg)`` returns the messages to publish
    (None: the message could not be processed, already logged, not timed), ``flush()`` what the core
    still holds at the end, ``summary()`` the end-of-stream line. ``published_hook`` sees each output."""

    input_type: Any = None
    output_type: Any = None
    noun = "messages"  # what the input carries, for the end-of-stream report of missing ones
    queue_depth = 50
    burst_output = False  # several outputs per input (the pseudo-cameras' images): a keep-all publisher

    def __init__(self, name: str, specs: Sequence[Any], **node_kwargs: Any) -> None:
        from salt_common.params import declare_parameters

        super().__init__(name, **node_kwargs)
        self.params = declare_parameters(self, list(specs))
        self.input_topic = self.params.get("input_topic")  # a JoinStageNode names its inputs itself
        self.output_topic = self.params["output_topic"]
        self.published = 0
        self.stage_ms: list[float] = []

    def connect(self) -> None:
        """Subscribe and publish (call at the end of the subclass's ``__init__``, once the core is built)."""
        self.pub = self.create_publisher(self.output_type, self.output_topic,
                                         burst_qos() if self.burst_output else data_qos(self.queue_depth))
        self.create_subscription(self.input_type, self.input_topic, self._on_message, data_qos(self.queue_depth))
        self.end = StageEnd(self, [self.input_topic], self.output_topic, self.params["end_timeout_s"],
                            self.finish, missing_noun=self.noun)

    def process(self, msg: Any) -> list[Any] | None:
        raise NotImplementedError

    def flush(self) -> list[Any]:
        return []

    def summary(self) -> str:
        return f"end of stream after {self.published} {self.noun}"

    def published_hook(self, msg: Any) -> None:
        """Called for each message sent (a subclass counts what it reports)."""

    def frames_done(self) -> int | None:
        """Frames the stage finished, where a frame is not one output message (None: the outputs)."""
        return None

    def _on_message(self, msg: Any) -> None:
        self.end.count(self.input_topic)
        self._run(msg)

    def _run(self, item: Any) -> None:
        """``process(item)``, its outputs published and the whole timed (None: nothing to time)."""
        import time

        started = time.perf_counter()
        outputs = self.process(item)
        if outputs is None:
            return
        self._publish(outputs)
        self.stage_ms.append((time.perf_counter() - started) * 1e3)

    def send(self, out: Any) -> None:
        """Publish one output (counted, seen by ``published_hook``)."""
        self.pub.publish(out)
        self.published += 1
        self.published_hook(out)

    def _publish(self, outputs: list[Any]) -> None:
        for out in outputs:
            self.send(out)

    def extra_counts(self) -> dict[str, int] | None:
        """More named counts for the StreamEnd (e.g. StreamEnd.FAILED_FRAMES)."""
        return None

    def finish(self) -> StageReport:
        self._publish(self.flush())
        return StageReport(self.published, self.summary(), self.stage_ms, frames=self.frames_done(),
                           extra_counts=self.extra_counts())
