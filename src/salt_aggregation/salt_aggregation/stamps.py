"""Checks of the frames' stamps (pure core): what SemanticKITTI's times.txt and the poses assume.

A frame's stamp must be non-zero (a driver that sets no time writes 0) and later than the previous
frame's: a duplicate or a step back (a bag recorded from two sources, a clock reset, a replay with
``--no-lockstep`` delivering out of order) makes times.txt go backwards and the odometry's motion
prior wrong. The frame is still labelled; the problem is named with both stamps, so the annotator
knows which times are off.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["StampCheck"]


@dataclass
class StampCheck:
    previous_ns: int | None = None
    previous_index: int | None = None
    problems: int = 0

    def check(self, index: int, stamp_ns: int, topic: str) -> str | None:
        """A warning for frame ``index`` stamped ``stamp_ns`` (by its cloud of ``topic``), or None when the
        stamp is fine."""
        problem = None
        where = f"frame {index}: topic '{topic}':"
        if stamp_ns == 0:
            problem = f"{where} stamp 0 (the driver sets no time); times.txt and the IMU prior are off here"
        elif self.previous_ns is not None and stamp_ns == self.previous_ns:
            problem = (f"{where} duplicate stamp {stamp_ns} ns (the same as frame {self.previous_index}); "
                       "times.txt repeats a time here")
        elif self.previous_ns is not None and stamp_ns < self.previous_ns:
            back_ms = (self.previous_ns - stamp_ns) / 1e6
            problem = (f"{where} stamp {stamp_ns} ns is {back_ms:.1f} ms before frame {self.previous_index}'s "
                       f"({self.previous_ns} ns): out of order; times.txt goes back here")
        if problem is not None:
            self.problems += 1
        if self.previous_ns is None or stamp_ns > self.previous_ns:
            self.previous_ns, self.previous_index = stamp_ns, index
        return problem
