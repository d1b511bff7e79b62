"""Joining a stage's inputs by frame index (pure core, no rclpy).

A stage with several inputs (the segmentation: a superframe, its pseudo-images, its ground cluster ids)
processes a frame once every input has all of that frame's messages. ``FrameJoin`` holds what arrived per
frame and input, says which frames are complete (in frame order, or as soon as each is, ``ordered``), and at
the end of stream hands over every frame still held, complete or not, in frame order, so the stage can
label an incomplete one as it can and report it: a frame is never dropped without a word.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["FrameJoin", "JoinInput", "JoinedFrame"]


def _one(_msg: Any) -> int:
    return 1


def _frame_index(msg: Any) -> int:
    return int(msg.frame_index)


@dataclass(frozen=True)
class JoinInput:
    """One input of a join: its topic, message type and how many messages a frame has.

    ``per_frame(msg)``: the messages the frame of ``msg`` has (a PseudoImage says how many were rendered,
    so no parameter must agree with the renderer's); the largest any of the frame's messages says counts.
    ``key(msg)``: the message's place in its frame (the camera index); a later message with the same key
    replaces the earlier one. ``burst``: many messages per frame (keep-all QoS)."""

    topic: str
    msg_type: Any = None
    per_frame: Callable[[Any], int] = _one
    key: Callable[[Any], Any] = _one
    burst: bool = False


@dataclass
class JoinedFrame:
    """One frame's messages by topic; each topic's messages in key order (one message: a list of one)."""

    index: int
    parts: dict[str, list[Any]]
    wanted: dict[str, int | None] = field(default_factory=dict)  # per topic (None: no message, count unknown)
    complete: bool = True

    def one(self, topic: str) -> Any:
        """The frame's (first) message of ``topic``; None when none arrived."""
        messages = self.parts.get(topic)
        return messages[0] if messages else None

    def describe(self) -> str:
        """What the frame has, per topic: "'/a' 1 of 1, '/b' 3 of 8, '/c' 0 of ?"."""
        return ", ".join(f"'{topic}' {len(self.parts.get(topic, []))} of {'?' if n is None else n}"
                         for topic, n in self.wanted.items())


class FrameJoin:
    """Messages of several inputs, joined by ``frame_index`` (``index_of``).

    ``add(topic, msg)`` returns the frames it made complete, in the order to process them: with
    ``ordered``, frames leave in frame order from ``first_frame`` on (a complete frame waits for the
    earlier ones); otherwise each leaves as soon as it is complete. ``flush()`` (end of stream) returns
    every frame still held in frame order, the incomplete ones with ``complete`` False (with ``ordered``, a
    complete frame held behind an incomplete one comes after it). With ``ordered``, a message for a frame
    already handed over is not held: ``late`` lists it (frame, topic) for the stage to report."""

    def __init__(self, inputs: Sequence[JoinInput], ordered: bool = True, first_frame: int = 0,
                 index_of: Callable[[Any], int] = _frame_index) -> None:
        self.inputs = {spec.topic: spec for spec in inputs}
        if len(self.inputs) != len(inputs):
            raise ValueError(f"join inputs name a topic twice: {[spec.topic for spec in inputs]}")
        self.ordered = ordered
        self.next_frame = first_frame
        self.index_of = index_of
        self.held: dict[int, dict[str, dict[Any, Any]]] = {}  # frame -> topic -> key -> message
        self.late: list[tuple[int, str]] = []

    def __len__(self) -> int:
        return len(self.held)

    def add(self, topic: str, msg: Any) -> list[JoinedFrame]:
        spec = self.inputs[topic]
        index = self.index_of(msg)
        if self.ordered and index < self.next_frame:
            self.late.append((index, topic))
            return []
        self.held.setdefault(index, {}).setdefault(topic, {})[spec.key(msg)] = msg
        if not self.ordered:
            return [self._take(index)] if self.complete(index) else []
        frames = []
        while self.complete(self.next_frame):
            frames.append(self._take(self.next_frame))
            self.next_frame += 1
        return frames

    def wanted(self, index: int, topic: str) -> int | None:
        """Messages of ``topic`` frame ``index`` needs; None before the first of them arrived."""
        messages = self.held.get(index, {}).get(topic)
        if not messages:
            return None
        return max(1, *(int(self.inputs[topic].per_frame(msg)) for msg in messages.values()))

    def complete(self, index: int) -> bool:
        frame = self.held.get(index)
        if frame is None:
            return False
        for topic in self.inputs:
            wanted = self.wanted(index, topic)
            if wanted is None or len(frame[topic]) < wanted:
                return False
        return True

    def flush(self) -> list[JoinedFrame]:
        """Every frame still held (the end of stream), in frame order; ``complete`` says which can be processed."""
        indices = sorted(self.held)
        if self.ordered and indices:
            self.next_frame = max(self.next_frame, indices[-1] + 1)
        return [self._take(index) for index in indices]

    def _take(self, index: int) -> JoinedFrame:
        complete = self.complete(index)
        wanted = {topic: self.wanted(index, topic) for topic in self.inputs}
        frame = self.held.pop(index)
        parts = {topic: [messages[key] for key in sorted(messages)] for topic, messages in frame.items()}
        return JoinedFrame(index, parts, wanted, complete)
