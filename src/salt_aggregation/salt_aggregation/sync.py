"""Group the clouds of several LiDARs into frames (pure core).

A cloud joins the oldest pending frame within the stamp tolerance that has no cloud of
its LiDAR yet; otherwise it starts a new frame. So a frame exists for every cloud that
arrives, whichever LiDAR sends it and in whatever order DDS delivers the topics: a
LiDAR that stops (even the first one) never stops the others, and no cloud is dropped.
The frame's stamp is the stamp of the primary (first-listed) LiDAR's cloud when it has
one, else of the earliest cloud in it.

A frame is released once every LiDAR has delivered a cloud for it, or has delivered a
later one (so no match will come), or ``max_pending_frames`` newer frames exist (a
sensor that lags or stopped is reported through ``missing``); ``flush`` releases the rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class PendingFrame:
    stamp_ns: int
    clouds: dict[str, tuple[int, Any]]  # topic -> (stamp_ns, message)
    missing: list[str] = field(default_factory=list)


@dataclass
class FrameSynchroniser:
    topics: list[str]
    tolerance_ns: int
    max_pending_frames: int = 2
    _pending: list[PendingFrame] = field(default_factory=list)
    _latest_stamp: dict[str, int] = field(default_factory=dict)
    unmatched: list[str] = field(default_factory=list)  # notes worth logging (kept for the node's log)

    @property
    def primary(self) -> str:
        return self.topics[0]

    def add(self, topic: str, stamp_ns: int, msg: Any) -> list[PendingFrame]:
        """Take one cloud; return the frames that became complete, oldest first."""
        if topic not in self.topics:
            raise KeyError(f"topic '{topic}' is not one of the configured LiDAR topics {self.topics}")
        self._latest_stamp[topic] = max(stamp_ns, self._latest_stamp.get(topic, stamp_ns))
        home = next((f for f in self._pending
                     if topic not in f.clouds and abs(f.stamp_ns - stamp_ns) <= self.tolerance_ns), None)
        if home is None:
            self._pending.append(PendingFrame(stamp_ns, {topic: (stamp_ns, msg)}))
        else:
            home.clouds[topic] = (stamp_ns, msg)
            if topic == self.primary:
                home.stamp_ns = stamp_ns
        return self._release(final=False)

    def flush(self) -> list[PendingFrame]:
        """End of stream: every pending frame goes out, missing sensors reported."""
        return self._release(final=True)

    def _complete(self, frame: PendingFrame, newer_frames: int) -> bool:
        if newer_frames >= self.max_pending_frames:
            return True
        return all(topic in frame.clouds or self._latest_stamp.get(topic, -1) > frame.stamp_ns + self.tolerance_ns
                   for topic in self.topics)

    def _release(self, final: bool) -> list[PendingFrame]:
        released = []
        while self._pending:
            frame = self._pending[0]
            if not final and not self._complete(frame, len(self._pending) - 1):
                break
            self._pending.pop(0)
            frame.missing = [t for t in self.topics if t not in frame.clouds]
            released.append(frame)
        return released
