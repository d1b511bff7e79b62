"""The stage node of a stage with several inputs joined by frame index (the segmentation, the baseline labeler
on the ground stages): ``StageNode`` with a ``FrameJoin`` in front of ``process``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from salt_common.frame_join import FrameJoin, JoinedFrame, JoinInput
from salt_common.ros_stage import DATA_DEPTH, StageEnd, StageNode, StageReport, burst_qos, data_qos

__all__ = ["JoinInput", "JoinStageNode", "JoinedFrame"]


class JoinStageNode(StageNode):
    """Subscribes every ``JoinInput`` (keep-all for a ``burst`` one), counts what arrives, and calls
    ``process(frame)`` with a ``JoinedFrame`` once all of a frame's messages are in (in frame order with
    ``ordered``, else as each completes), timing it. At the end of stream of every input it processes what
    can still be processed and hands each frame that can never complete to ``incomplete(frame)`` (its
    fallback outputs and what was done, logged as an error with what the frame had), then ``flush()``es
    the core and announces its end, as ``StageNode`` does.

    ``process`` returns the messages to publish (None: handled otherwise, e.g. a fallback already sent
    with ``send``; not timed)."""

    ordered = True  # frames leave the join in frame order (a streaming core that needs them so)
    queue_depth = DATA_DEPTH

    def connect_inputs(self, inputs: Sequence[JoinInput]) -> None:
        """Subscribe ``inputs`` and publish ``output_topic`` (call at the end of ``__init__``)."""
        self.join = FrameJoin(inputs, ordered=self.ordered)
        self.pub = self.create_publisher(self.output_type, self.output_topic,
                                         burst_qos() if self.burst_output else data_qos(self.queue_depth))
        for spec in inputs:
            self.create_subscription(spec.msg_type, spec.topic, lambda msg, t=spec.topic: self.receive(t, msg),
                                     burst_qos() if spec.burst else data_qos(self.queue_depth))
        self.end = StageEnd(self, [spec.topic for spec in inputs], self.output_topic, self.params["end_timeout_s"],
                            self.finish, missing_noun=self.noun)

    def receive(self, topic: str, msg: Any) -> None:
        """One message of input ``topic``: counted, joined, and every frame it completes processed."""
        self.end.count(topic)
        for frame in self.join.add(topic, msg):
            self._run(frame)
        while self.join.late:
            index, late_topic = self.join.late.pop(0)
            self.get_logger().warning(f"frame {index}: a message of '{late_topic}' arrived after the frame was "
                                      "processed; ignored")

    def process(self, frame: JoinedFrame) -> list[Any] | None:  # type: ignore[override]
        raise NotImplementedError

    def incomplete(self, frame: JoinedFrame) -> tuple[list[Any], str]:
        """A frame whose inputs never all arrived: the outputs to publish for it and what was done."""
        return [], "not processed"

    def finish(self) -> StageReport:
        for frame in self.join.flush():
            if frame.complete:
                self._run(frame)
                continue
            outputs, done = self.incomplete(frame)
            self.get_logger().error(f"frame {frame.index}: inputs incomplete at the end of stream "
                                    f"({frame.describe()}); {done}")
            self._publish(outputs)
        return super().finish()
