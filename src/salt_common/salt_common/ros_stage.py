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
