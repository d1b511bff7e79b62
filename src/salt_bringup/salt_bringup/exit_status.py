"""What `salt label` / `salt live` exit with: one code per way a run can end (scripts and CI read them)."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitStatus"]


class ExitStatus(IntEnum):
    OK = 0  # every frame labelled, outputs written
    INCOMPLETE = 1  # the graph ended but frames were lost inside it (listed in run.json)
    BAD_INPUT = 2  # a bad argument, bag, parameter or --out: nothing was started (one line on stderr)
    STAGE_DIED = 3  # a stage node died or refused its parameters; named, with its log's tail
    STALLED = 4  # no frame finished for --stall-timeout seconds (or live: the graph did not flush)
    NOTHING_LABELLED = 5  # the run labelled no frame with a usable point
    WRITER_DIED = 6  # the writer was killed; every frame written before stays openable
    FORK_SERVER_DIED = 7  # the fork server died, and with it every node it forked
    INTERRUPTED = 130  # Ctrl-C / SIGTERM before the end (what was written stays valid)
