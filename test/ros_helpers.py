"""Helpers for tests that spin rclpy nodes in the test process."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def spin_until(executor: Any, condition: Callable[[], bool], timeout_s: float = 20.0) -> None:
    """Spin ``executor`` until ``condition()`` holds; fails the test when it does not within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert condition(), f"not within {timeout_s} s"
