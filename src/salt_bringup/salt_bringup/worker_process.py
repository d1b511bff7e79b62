"""A worker process of the live graph (the heavy pass, the ground stages): spawned, never forked."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

__all__ = ["spawn_worker"]


def spawn_worker(target: Callable[[Connection, Any], None], setup: Any,
                 name: str) -> tuple[Connection, multiprocessing.Process]:
    """``target(connection, setup)`` in a spawned daemon process (no fork of a process with threads); this end
    of the pipe and the process."""
    context = multiprocessing.get_context("spawn")
    connection, child = context.Pipe()
    process = context.Process(target=target, args=(child, setup), name=name, daemon=True)
    process.start()
    child.close()
    return connection, process
