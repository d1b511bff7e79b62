"""Where frames wait in the odometry node, and what happens when they come faster than the graph
takes them (pure core).

Two overload policies:

- ``drop_oldest`` (live input): at most ``max_frames`` frames wait; a frame beyond that pushes the
  oldest out, and every frame pushed out is returned as a ``DroppedFrame`` (counted, logged, and
  carried to the writer's run.json). Together with ``InFlightWindow`` (frames published but not yet
  acknowledged by the writer) this bounds the memory of every stage however slow one is.
- ``block`` (lockstep replay): nothing is dropped here; the player waits for the writer, so the
  queue never grows past its window. Live input cannot be blocked: the node then stops taking clouds
  while the queue is full, and the overflow is DDS's KEEP_LAST history (lost there, uncounted).

The odometry node numbers only the frames it publishes (frame indices stay contiguous, so the
SemanticKITTI files and poses.txt have no holes); a dropped frame is named by its stamp and topics
in a notice attached to the next published Scan's warnings, which the writer turns back into a
``skipped_frames`` entry of run.json (``parse_skip_notice``).
"""

from __future__ import annotations

import re
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

from salt_aggregation.sync import PendingFrame

OVERLOAD_POLICIES = ("drop_oldest", "block")
# Key of the odometry's StreamEnd counts that says how many frames it dropped (the stages read
# only their input topic's count, so the extra key is ignored by them).
DROPPED_FRAMES_KEY = "dropped_frames"
# Prefix of the odometry's StreamEnd counts of clouds its sender announced and it never received
# ("lost:/lidar/top/points": n): lost between the processes (a replay without lockstep outran it).
LOST_CLOUDS_PREFIX = "lost:"
_NOTICE_PREFIX = "skipped frame stamped "
_NOTICE = re.compile(r"^skipped frame stamped (?P<stamp>-?\d+) ns \(topics (?P<topics>[^)]*)\) by (?P<stage>\w+): "
                     r"(?P<reason>.*)$")


@dataclass(frozen=True)
class DroppedFrame:
    stamp_ns: int
    topics: tuple[str, ...]
    reason: str

    def notice(self, stage: str = "odometry") -> str:
        """One line naming the frame's stamp, its topics, the stage and the reason."""
        topics = ", ".join(f"'{t}'" for t in self.topics) or "none"
        return f"{_NOTICE_PREFIX}{self.stamp_ns} ns (topics {topics}) by {stage}: {self.reason}"


def is_skip_notice(text: str) -> bool:
    return text.startswith(_NOTICE_PREFIX)


def parse_skip_notice(text: str) -> dict | None:
    """The run.json entry of a notice made by ``DroppedFrame.notice``; None for any other warning."""
    match = _NOTICE.match(text)
    if match is None:
        return None
    topics = [t.strip().strip("'") for t in match["topics"].split(",")] if match["topics"] != "none" else []
    return {"stamp_ns": int(match["stamp"]), "topics": topics, "stage": match["stage"], "reason": match["reason"]}


@dataclass
class FrameQueue:
    """Frames released by the synchroniser, oldest first, waiting for the merge and KISS-ICP."""

    policy: str = "block"
    max_frames: int = 8
    dropped: int = 0
    _frames: deque[PendingFrame] = field(default_factory=deque)

    def __post_init__(self) -> None:
        if self.policy not in OVERLOAD_POLICIES:
            raise ValueError(f"overload policy '{self.policy}' is not one of {list(OVERLOAD_POLICIES)}")
        if self.max_frames < 1:
            raise ValueError(f"max_frames must be at least 1, got {self.max_frames}")

    def __len__(self) -> int:
        return len(self._frames)

    def __bool__(self) -> bool:
        return bool(self._frames)

    @property
    def head(self) -> PendingFrame:
        return self._frames[0]

    @property
    def over_limit(self) -> bool:
        """``block``: the node should process before it takes more input."""
        return len(self._frames) > self.max_frames

    def push(self, frames: Iterable[PendingFrame]) -> list[DroppedFrame]:
        """Queue ``frames`` (oldest first); return the frames the policy dropped, oldest first."""
        dropped = []
        for frame in frames:
            self._frames.append(frame)
            if self.policy == "drop_oldest" and len(self._frames) > self.max_frames:
                oldest = self._frames.popleft()
                self.dropped += 1
                dropped.append(DroppedFrame(
                    int(oldest.stamp_ns), tuple(sorted(oldest.clouds)),
                    f"overload_policy drop_oldest: {self.max_frames + 1} frames waiting, more than "
                    f"max_queued_frames {self.max_frames} (the graph is slower than the input; "
                    f"{self.dropped} dropped so far)"))
        return dropped

    def pop(self) -> PendingFrame:
        return self._frames.popleft()


@dataclass
class InFlightWindow:
    """Frames published but not yet acknowledged by the writer, at most ``max_frames`` (0 = no limit).

    Counted from the highest acknowledged frame index, not from the number of acknowledgements: a
    frame lost further down the graph is never acknowledged, and must not shrink the window for
    good. ``timeout_s`` without any acknowledgement while the window is full lets one frame through
    (acknowledgements sent before the subscription matched are lost, and none may follow).
    """

    max_frames: int = 0
    timeout_s: float = 30.0
    published: int = 0
    acked_through: int = -1  # highest frame index acknowledged
    last_progress_s: float | None = None
    timeouts: int = 0

    def in_flight(self) -> int:
        return max(self.published - (self.acked_through + 1), 0)

    def allows(self, now_s: float) -> bool:
        """Whether one more frame may be published now."""
        if self.max_frames <= 0 or self.in_flight() < self.max_frames:
            self.last_progress_s = None
            return True
        if self.last_progress_s is None:
            self.last_progress_s = now_s
            return False
        if now_s - self.last_progress_s > self.timeout_s:
            self.timeouts += 1
            self.last_progress_s = None
            return True
        return False

    def sent(self) -> None:
        self.published += 1

    def acknowledged(self, frame_index: int, now_s: float) -> None:
        if frame_index > self.acked_through:
            self.acked_through = int(frame_index)
            if self.last_progress_s is not None:
                self.last_progress_s = now_s
