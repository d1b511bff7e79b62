"""An ordered map over a few independent jobs on threads (pure core).

For per-camera work whose time is spent in code that releases the GIL (numba ``nogil`` kernels, OpenCV,
large numpy operations): the pseudo-cameras' renders and the watershed's images. With a core to spare the
stage finishes sooner; on cores the other stages keep busy it gains nothing and costs a little CPU (the
Python between the kernels fights for the GIL: ~10 % more in pseudo_camera on 2 cores, BENCHMARKS.md)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

Item = TypeVar("Item")
Result = TypeVar("Result")


class ThreadMap:
    """``map(fn, items)`` in the items' order; one thread (or one item) runs inline."""

    def __init__(self, threads: int = 1):
        if threads < 1:
            raise ValueError(f"threads={threads!r}: must be >= 1")
        self.threads = int(threads)
        self._pool: ThreadPoolExecutor | None = None

    def map(self, fn: Callable[[Item], Result], items: Iterable[Item]) -> list[Result]:
        items = list(items)
        if self.threads == 1 or len(items) < 2:
            return [fn(item) for item in items]
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="salt-map")
        return list(self._pool.map(fn, items))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
