"""Group the clouds of several LiDARs into frames (pure core).

The first topic is the primary LiDAR: each of its clouds starts one frame. A cloud
of another LiDAR joins the frame whose primary stamp is within the tolerance. A
frame is released once every other LiDAR has delivered a matching cloud, has
delivered a later one (so no match will come), or ``max_pending_frames`` newer
primary clouds have arrived (a sensor that stopped or lags is reported, the others
go on). Nothing is dropped silently: unmatched clouds are reported.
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
    # Clouds of other LiDARs that came before their primary cloud (topics are not ordered
    # against each other in DDS): held until the primary arrives or they cannot match.
    _early: list[tuple[str, int, Any]] = field(default_factory=list)
    _latest_stamp: dict[str, int] = field(default_factory=dict)
    unmatched: list[str] = field(default_factory=list)  # reports of clouds that joined no frame

    @property
    def primary(self) -> str:
        return self.topics[0]

    def add(self, topic: str, stamp_ns: int, msg: Any) -> list[PendingFrame]:
        """Take one cloud; return the frames that became complete, oldest first."""
        if topic not in self.topics:
            raise KeyError(f"topic '{topic}' is not one of the configured LiDAR topics {self.topics}")
        self._latest_stamp[topic] = max(stamp_ns, self._latest_stamp.get(topic, stamp_ns))
        if topic == self.primary:
            self._pending.append(PendingFrame(stamp_ns, {topic: (stamp_ns, msg)}))
            early, self._early = self._early, []
            for item in early:
                self._attach(*item)
            self._expire_early(stamp_ns)
        else:
            self._attach(topic, stamp_ns, msg)
        return self._release(final=False)

    def _expire_early(self, primary_stamp_ns: int) -> None:
        """An early cloud older than the newest primary cloud minus the tolerance can no longer match."""
        keep = []
        for topic, stamp_ns, msg in self._early:
            if stamp_ns < primary_stamp_ns - self.tolerance_ns:
                self.unmatched.append(f"topic '{topic}': cloud stamped {stamp_ns} ns matches no frame "
                                      f"within {self.tolerance_ns / 1e6:.1f} ms; not merged")
            else:
                keep.append((topic, stamp_ns, msg))
        self._early = keep

    def flush(self) -> list[PendingFrame]:
        """End of stream: every pending frame goes out, missing sensors reported."""
        for topic, stamp_ns, _ in self._early:
            self.unmatched.append(f"topic '{topic}': cloud stamped {stamp_ns} ns came after the last frame; "
                                  "not merged")
        self._early = []
        return self._release(final=True)

    def _attach(self, topic: str, stamp_ns: int, msg: Any) -> None:
        candidates = [f for f in self._pending if abs(f.stamp_ns - stamp_ns) <= self.tolerance_ns]
        if not candidates:
            newest = self._pending[-1].stamp_ns if self._pending else None
            if newest is None or stamp_ns > newest - self.tolerance_ns:
                self._early.append((topic, stamp_ns, msg))  # its primary cloud may still come
            else:
                self.unmatched.append(f"topic '{topic}': cloud stamped {stamp_ns} ns matches no frame "
                                      f"within {self.tolerance_ns / 1e6:.1f} ms; not merged")
            return
        best = min(candidates, key=lambda f: abs(f.stamp_ns - stamp_ns))
        if topic in best.clouds:
            kept = best.clouds[topic][0]
            if abs(kept - best.stamp_ns) <= abs(stamp_ns - best.stamp_ns):
                self.unmatched.append(f"topic '{topic}': second cloud (stamp {stamp_ns} ns) for the frame "
                                      f"stamped {best.stamp_ns} ns; not merged")
                return
            self.unmatched.append(f"topic '{topic}': cloud stamped {kept} ns replaced by a closer one; not merged")
        best.clouds[topic] = (stamp_ns, msg)

    def _complete(self, frame: PendingFrame, newer_primaries: int) -> bool:
        if newer_primaries >= self.max_pending_frames:
            return True
        for topic in self.topics[1:]:
            if topic in frame.clouds:
                continue
            if self._latest_stamp.get(topic, -1) <= frame.stamp_ns + self.tolerance_ns:
                return False
        return True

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
