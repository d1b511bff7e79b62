"""The run folder (--out) of `salt label` / `salt live`: never lose a run (pure, no ROS).

One run at a time writes into a folder (an flock); an earlier run is refused without --force, and with
it the earlier run's outputs (only those: a user's own files stay) wait aside until the new run has
labelled a frame, and are put back when it labelled nothing.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import sys
from pathlib import Path

__all__ = ["RUN_OUTPUTS", "RunLock", "claim_out", "out_dir", "settle_replaced"]

# What a run writes into --out (the writer's outputs, the pseudo-camera's pictures, `salt eval`'s and
# `salt report`'s files with their temporaries): --force removes these and nothing else.
RUN_OUTPUTS = ("labels.mcap", "labels.mcap.partial", "semantic_kitti", "run.json", "params.yaml", "logs",
               "pictures", "report.html", ".report.html.tmp", "eval.json", ".eval.json.tmp", "logs.failed",
               ".salt-replaced")
LOCK_NAME = ".salt.lock"
REPLACED = ".salt-replaced"  # --force: the earlier run waits here until the new one has labelled a frame
FAILED_LOGS = "logs.failed"  # the logs of a --force run that labelled nothing (the earlier run is put back)


class RunLock:
    """An flock on RUN/.salt.lock holding the run's pid: one run at a time writes into a folder.
    The OS drops it when the run ends, however it ends."""

    def __init__(self, out: Path) -> None:
        try:
            out.mkdir(parents=True, exist_ok=True)
            self._handle = open(out / LOCK_NAME, "a+")  # noqa: SIM115 - held for the run; "a+": keep the holder's pid
        except OSError as error:
            raise ValueError(f"--out {out}: cannot write there ({error.strerror or error})") from error
        try:
            fcntl.flock(self._handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._handle.seek(0)
            holder = self._handle.read().strip() or "?"
            self._handle.close()
            raise RuntimeError(f"--out {out} is in use by another salt run (pid {holder}); wait for it to "
                               "end or choose another --out") from None
        self._handle.seek(0)
        self._handle.truncate()
        self._handle.write(f"{os.getpid()}\n")
        self._handle.flush()

    def release(self) -> None:
        self._handle.close()


def _remove(path: Path) -> None:
    shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()


def claim_out(out: Path, force: bool) -> tuple[RunLock, list[str]]:
    """Lock ``out``, then refuse an earlier run in it, or with ``force`` move that run's outputs (only
    those: a user's own files in the folder stay) aside into RUN/.salt-replaced; returns the lock and
    the names moved, for ``settle_replaced``."""
    lock = RunLock(out)
    try:
        existing = [name for name in RUN_OUTPUTS if (out / name).exists() or (out / name).is_symlink()]
        if existing and not force:
            edits = (" (labels saved from `salt ui` are in semantic_kitti/ and would be lost)"
                     if "semantic_kitti" in existing else "")
            raise RuntimeError(f"{out} already holds a run ({', '.join(existing)}){edits}; "
                               "pass --force to replace it or choose another --out")
        if REPLACED in existing:  # left by a --force run that was killed: what it replaced goes now
            _remove(out / REPLACED)
            existing.remove(REPLACED)
        if existing:
            (out / REPLACED).mkdir()
            for name in existing:
                os.rename(out / name, out / REPLACED / name)
    except OSError as error:
        lock.release()
        raise ValueError(f"--out {out}: cannot replace the earlier run ({error})") from error
    except BaseException:
        lock.release()
        raise
    return lock, existing


def settle_replaced(out: Path, moved: list[str], command: str) -> None:
    """After a --force run: the earlier run goes once the new one has labelled a frame; a run that
    labelled nothing (a parameter a node refused, Ctrl-C at start-up, no cloud) puts it back, and
    keeps its own logs in RUN/logs.failed."""
    if not moved:
        return
    try:
        _put_back_or_drop(out, moved, command)
    except OSError as error:  # never a traceback over the run's own messages; nothing is deleted blindly
        print(f"{command}: could not settle the earlier run ({error}); what is left of it is in {out / REPLACED}",
              file=sys.stderr)


def _put_back_or_drop(out: Path, moved: list[str], command: str) -> None:
    aside = out / REPLACED
    try:
        run = json.loads((out / "run.json").read_text())
        labelled = int(run.get("frames_out") or 0) > 0
    except (OSError, ValueError):
        labelled = False
    if labelled:
        _remove(aside)
        return
    if (out / "logs").exists():
        if "logs.failed" in moved:
            _remove(aside / FAILED_LOGS)
            moved.remove(FAILED_LOGS)
        if (out / FAILED_LOGS).exists():
            _remove(out / FAILED_LOGS)
        os.rename(out / "logs", out / FAILED_LOGS)
    for name in RUN_OUTPUTS:
        if name not in (FAILED_LOGS, REPLACED) and ((out / name).exists() or (out / name).is_symlink()):
            _remove(out / name)
    for name in moved:
        os.rename(aside / name, out / name)
    aside.rmdir()
    print(f"{command}: this run labelled nothing: the earlier run in {out} is kept (this run's logs: "
          f"{out / FAILED_LOGS})", file=sys.stderr)


def out_dir(out: Path) -> Path:
    """The absolute --out, refused at once if no file can ever be created under it."""
    out = out.expanduser().absolute()
    for part in out.parts:  # checked first: stat() of such a path fails too
        if len(os.fsencode(part)) > 255:
            raise ValueError(f"--out {out}: a folder name is longer than 255 bytes")
    if len(os.fsencode(out)) > 3800:  # PATH_MAX 4096, less room for the run's own files
        raise ValueError(f"--out {out}: the path is too long")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, not a folder")
    return out.resolve()
