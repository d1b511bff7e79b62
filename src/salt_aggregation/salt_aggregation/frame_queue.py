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
SemanticKITTI files and poses.txt have no holes); a dropped frame rides to the writer as a
``salt_msgs/SkippedFrame`` (stamp, topics, stage, reason) in the next published Scan's
``skipped_before``, and becomes a ``skipped_frames`` entry of run.json.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

from salt_aggregation.sync import PendingFrame

OVERLOAD_POLICIES = ("drop_oldest", "block")
_NOTICE_PREFIX = "skipped frame stamped "


@dataclass(frozen=True)
class DroppedFrame:
    stamp_ns: int
    topics: tuple[str, ...]
    reason: str

    def notice(self, stage: str = "odometry") -> str:
        """The log line naming the frame's stamp, its topics, the stage and the reason (the writer gets
        the frame as a salt_msgs/SkippedFrame with the next Scan)."""
        topics = ", ".join(f"'{t}'" for t in self.topics) or "none"
        return f"{_NOTICE_PREFIX}{self.stamp_ns} ns (topics {topics}) by {stage}: {self.reason}"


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
