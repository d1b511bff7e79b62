"""Group the clouds of several LiDARs into frames (pure core).

A cloud joins the oldest pending frame within the stamp tolerance that has no cloud of
its LiDAR yet; otherwise it starts a new frame. So a frame exists for every cloud that
arrives, whichever LiDAR sends it and in whatever order DDS delivers the topics: a
LiDAR that stops (even the first one) never stops the others, and no cloud is dropped.
The frame's stamp is the stamp of the primary (first-listed) LiDAR's cloud when it has
one, else of the earliest cloud in it.

A frame is released once every LiDAR has delivered a cloud for it, or has delivered a
later one (so no match will come), or is *stalled*: it kept a frame waiting for more than
``max_wait_s`` of wall time (it stays stalled, and is not waited for, until it delivers
again). DDS may deliver a burst of one topic well ahead of another, so stamps alone
cannot tell a lagging sensor from a dead one; wall time can. ``max_pending_frames``
bounds memory; ``flush`` releases the rest. Missing LiDARs are listed in ``missing``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any


@dataclass
class PendingFrame:
    stamp_ns: int
    clouds: dict[str, tuple[int, Any]]  # topic -> (stamp_ns, message)
    created_s: float = 0.0  # wall time the frame's first cloud arrived
    missing: list[str] = field(default_factory=list)


@dataclass
class FrameSynchroniser:
    topics: list[str]
    tolerance_ns: int
    max_wait_s: float = 1.0
    max_pending_frames: int = 64
    _pending: list[PendingFrame] = field(default_factory=list)
    _latest_stamp: dict[str, int] = field(default_factory=dict)
    stalled: set[str] = field(default_factory=set)
    unmatched: list[str] = field(default_factory=list)  # notes worth logging (stall reports)

    @property
    def primary(self) -> str:
        return self.topics[0]

    def add(self, topic: str, stamp_ns: int, msg: Any, now_s: float | None = None) -> list[PendingFrame]:
        """Take one cloud; return the frames that became complete, oldest first."""
        if topic not in self.topics:
            raise KeyError(f"topic '{topic}' is not one of the configured LiDAR topics {self.topics}")
        now_s = time.monotonic() if now_s is None else now_s
        if topic in self.stalled:
            self.stalled.discard(topic)
            self.unmatched.append(f"topic '{topic}' delivers again (cloud stamped {stamp_ns} ns)")
        self._latest_stamp[topic] = max(stamp_ns, self._latest_stamp.get(topic, stamp_ns))
        home = next((f for f in self._pending
                     if topic not in f.clouds and abs(f.stamp_ns - stamp_ns) <= self.tolerance_ns), None)
        if home is None:
            self._pending.append(PendingFrame(stamp_ns, {topic: (stamp_ns, msg)}, created_s=now_s))
        else:
            home.clouds[topic] = (stamp_ns, msg)
            if topic == self.primary:
                home.stamp_ns = stamp_ns
        return self._release(final=False, now_s=now_s)

    def poll(self, now_s: float | None = None) -> list[PendingFrame]:
        """Release frames whose wait for a silent LiDAR has run out (call from a timer)."""
        return self._release(final=False, now_s=time.monotonic() if now_s is None else now_s)

    def flush(self) -> list[PendingFrame]:
        """End of stream: every pending frame goes out, missing sensors reported."""
        return self._release(final=True, now_s=time.monotonic())

    def _waiting_for(self, frame: PendingFrame) -> list[str]:
        return [topic for topic in self.topics
                if topic not in frame.clouds and topic not in self.stalled
                and self._latest_stamp.get(topic, -1) <= frame.stamp_ns + self.tolerance_ns]

    def _complete(self, frame: PendingFrame, now_s: float) -> bool:
        waiting = self._waiting_for(frame)
        if waiting and (now_s - frame.created_s > self.max_wait_s or len(self._pending) > self.max_pending_frames):
            for topic in waiting:
                self.stalled.add(topic)
                self.unmatched.append(f"topic '{topic}' sent nothing for the frame stamped {frame.stamp_ns} ns "
                                      f"within {self.max_wait_s:.2f} s; frames go on without it until it sends again")
            return True
        return not waiting

    def _release(self, final: bool, now_s: float) -> list[PendingFrame]:
        released = []
        while self._pending:
            frame = self._pending[0]
            if not final and not self._complete(frame, now_s):
                break
            self._pending.pop(0)
            frame.missing = [t for t in self.topics if t not in frame.clouds]
            released.append(frame)
        return released
