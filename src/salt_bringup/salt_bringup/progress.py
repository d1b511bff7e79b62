"""A progress bar on stderr: frames done / total, rate, ETA (pure core)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    def __init__(self, total: int, stream: TextIO = sys.stderr, width: int = 30):
        self.total, self.stream, self.width = max(total, 0), stream, width
        self.started = time.monotonic()
        self.done = 0
        self.interactive = stream.isatty()
        self._last_print = 0.0

    def update(self, done: int, force: bool = False) -> None:
        self.done = done
        now = time.monotonic()
        if not force and now - self._last_print < (0.2 if self.interactive else 5.0):
            return
        self._last_print = now
        self.stream.write(("\r" if self.interactive else "") + self.line(now) + ("" if self.interactive else "\n"))
        self.stream.flush()

    def line(self, now: float | None = None) -> str:
        elapsed = max((now or time.monotonic()) - self.started, 1e-6)
        rate = self.done / elapsed
        if not self.total:  # live: no end known, frames done and rate only
            return f"{self.done} frames {rate:5.1f} fr/s"
        # The total is an estimate (a frame per cloud of the busiest LiDAR): never below what is done.
        total = max(self.total, self.done)
        filled = int(round(self.width * self.done / total))
        eta = (total - self.done) / rate if rate > 0 else float("inf")
        eta_text = f"{eta:5.0f}s" if eta != float("inf") else "    ?s"
        return (f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{total} frames "
                f"{rate:5.1f} fr/s ETA {eta_text}")

    def close(self) -> None:
        self.update(self.done, force=True)
        if self.interactive:
            self.stream.write("\n")
            self.stream.flush()
