"""The `salt` command's own node: progress from the writer's acknowledgements, and the
end-of-stream signal for live runs."""

from __future__ import annotations

import rclpy
import rclpy.executors
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from salt_common.ros_stage import control_qos, data_qos, make_stream_end
from salt_msgs.msg import FrameAck, StreamEnd


class MonitorNode(Node):
    def __init__(self, context: rclpy.Context | None = None) -> None:
        super().__init__("salt_monitor", context=context)
        self.frames_done = 0
        self.create_subscription(FrameAck, "/salt/ack", self.on_ack, data_qos())
        self.end_pub = self.create_publisher(StreamEnd, "/salt/player/end", control_qos())

    def on_ack(self, msg: FrameAck) -> None:
        self.frames_done = max(self.frames_done, int(msg.frames_done))

    def end_stream(self) -> None:
        """Live mode: nothing more comes; every stage flushes what it has."""
        self.end_pub.publish(make_stream_end(self, {}, 0, "shutdown"))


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
