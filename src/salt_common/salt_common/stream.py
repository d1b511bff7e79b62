"""End-of-stream bookkeeping shared by every stage (pure core).

Topics are not ordered against each other in DDS, so a stage cannot flush when the
StreamEnd message arrives: it flushes once it has received as many messages per
topic as the sender says it sent (or, failing that, after a timeout, reporting what
never arrived).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field


@dataclass
class EndOfStream:
    """``required`` names the streams whose end must be announced before flushing (a
    stage joining two inputs waits for both)."""

    required: tuple[str, ...] = ()
    received: dict[str, int] = field(default_factory=dict)
    expected: dict[str, int] | None = None
    announced_at: float | None = None
    done: bool = False

    def count(self, topic: str, n: int = 1) -> None:
        self.received[topic] = self.received.get(topic, 0) + n

    def announce(self, expected: dict[str, int]) -> None:
        """Merge an end-of-stream announcement; the timeout runs from the last one needed."""
        self.expected = {**(self.expected or {}), **expected}
        if all(name in self.expected for name in self.required):
            self.announced_at = self.announced_at or time.monotonic()

    def missing(self) -> dict[str, int]:
        if self.expected is None:
            return {}
        return {t: n - self.received.get(t, 0) for t, n in self.expected.items() if self.received.get(t, 0) < n}

    def ready(self, timeout_s: float) -> bool:
        """True once (and only once) the stream should be flushed."""
        if self.done or self.expected is None or self.announced_at is None:
            return False
        if not self.missing() or time.monotonic() - (self.announced_at or 0) > timeout_s:
            self.done = True
            return True
        return False
