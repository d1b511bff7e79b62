"""A fork server for the node processes: one interpreter imports the heavy libraries once, and each
node process is forked from it instead of starting a fresh ``python -m module``.

Why: every node process spent ~0.5-1.5 s of CPU importing numpy, scipy, numba, OpenCV and rosbags
before its first frame, seven times a run on a 2-core machine (BENCHMARKS.md, session 6). A forked
child shares those already-imported modules copy-on-write and imports only what is its own.

    python -m salt_bringup.fork_server      # started by ProcessGraph; lines of JSON on stdin / stdout

The server never imports rclpy: importing it starts two threads (its C libraries' own), and a
process that forks with threads running may hand its child a lock held by a thread the child does not
have. The server checks that it is single-threaded before every fork and refuses otherwise; the
caller then falls back to ``python -m``. Each child: its own session (as ``start_new_session``), its
log file as stdout / stderr, SIGTERM when the server dies (the server itself gets SIGTERM when `salt`
dies, so a node never outlives its run), then ``runpy`` runs the node module as ``__main__``.

Protocol (one JSON object per line): request ``{"argv": [module, arg, ...], "log": path}``; replies
``{"pid": N}`` or ``{"error": text}``, in request order; ``{"exit": pid, "code": c}`` whenever a child
ends (``c`` as ``Popen.returncode``: negative = killed by that signal). Closing stdin stops the server
once its children are gone.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

# Libraries most node processes import; none of them starts a thread at import (checked before each
# fork). Missing ones are skipped: the child imports what it needs either way.
PRELOAD = ("numpy", "scipy.spatial", "scipy.ndimage", "scipy.sparse.csgraph", "numba", "cv2",
           "rosbags.highlevel", "std_msgs.msg", "sensor_msgs.msg", "geometry_msgs.msg", "salt_msgs.msg")


def thread_count() -> int:
    return len(os.listdir("/proc/self/task"))


def die_with_parent() -> None:
    """In a child (a ``preexec_fn``, or after a fork): SIGTERM when its parent dies, however it dies
    (even SIGKILL), so a node never outlives its run and never talks into the next run that takes its
    domain."""
    import ctypes

    pr_set_pdeathsig = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


def _set_title(command: list[str]) -> None:
    """The child's command line (ps, psutil) as the ``python -m`` it replaces, not the server's, and
    its short name (top, comm) the node module's, e.g. ``odometry_node``."""
    import ctypes

    name = command[2].rsplit(".", 1)[-1] if len(command) > 2 else "salt-node"
    try:
        import setproctitle

        setproctitle.setproctitle(" ".join(command))
    except ImportError:  # without the package only the short name changes
        pass
    pr_set_name = 15
    ctypes.CDLL("libc.so.6").prctl(pr_set_name, name.encode()[:15], 0, 0, 0)


def _run_child(argv: list[str], log: str) -> None:
    """In the forked child: become the node process; never returns."""
    code = 1
    try:
        os.setsid()
        die_with_parent()
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        out = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)  # spawn() made it empty
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out, 1)
        os.dup2(out, 2)
        os.close(out)
        os.close(null)
        import runpy

        module, args = argv[0], argv[1:]
        _set_title([sys.executable, "-m", module, *args])
        sys.argv = [module, *args]
        try:
            runpy.run_module(module, run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as stop:
            if stop.code is None or isinstance(stop.code, int):
                code = stop.code or 0
            else:
                print(stop.code, file=sys.stderr)
                code = 1
    except BaseException:  # the child reports any failure in its log and exits 1
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        # what a normal interpreter exit runs: wait for non-daemon threads, then the atexit handlers
        # (logging, rclpy, ...)
        with contextlib.suppress(BaseException):
            import threading

            threading._shutdown()
        with contextlib.suppress(BaseException):
            import atexit

            atexit._run_exitfuncs()
        with contextlib.suppress(BaseException):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


def _fork(request: dict) -> dict:
    argv, log = request.get("argv"), request.get("log")
    if not isinstance(argv, list) or not argv or not all(isinstance(a, str) for a in argv) or not isinstance(log, str):
        return {"error": f"bad request {request!r}: expected {{'argv': [module, ...], 'log': path}}"}
    threads = thread_count()
    if threads != 1:
        return {"error": f"the fork server has {threads} threads; it forks only single-threaded"}
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        _run_child(argv, log)
    return {"pid": pid}


def serve() -> int:
    die_with_parent()
    failed = []
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except Exception as error:  # a library missing here is the child's business
            failed.append(f"{name}: {error}")
    reply = sys.stdout
    print(json.dumps({"ready": thread_count() == 1, "threads": thread_count(), "skipped": failed}),
          file=reply, flush=True)
    requests = sys.stdin.fileno()
    pending = b""
    children: set[int] = set()
    stdin_open = True
    while stdin_open or children:
        if stdin_open:
            readable, _, _ = select.select([requests], [], [], 0.05)
            if readable:
                chunk = os.read(requests, 65536)
                if not chunk:
                    stdin_open = False
                pending += chunk
                while b"\n" in pending:
                    line, pending = pending.split(b"\n", 1)
                    if not line.strip():
                        continue
                    try:
                        answer = _fork(json.loads(line))
                    except (ValueError, OSError) as error:
                        answer = {"error": f"{type(error).__name__}: {error}"}
                    if "pid" in answer:
                        children.add(answer["pid"])
                    print(json.dumps(answer), file=reply, flush=True)
        else:
            time.sleep(0.05)
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                children.clear()
                break
            if pid == 0:
                break
            children.discard(pid)
            with contextlib.suppress(OSError):  # `salt` may be gone already
                print(json.dumps({"exit": pid, "code": os.waitstatus_to_exitcode(status)}), file=reply, flush=True)
    return 0


class ForkServerError(RuntimeError):
    pass


class ForkedProcess:
    """What ProcessGraph needs of a ``subprocess.Popen``: ``pid``, ``poll()``, ``returncode``."""

    def __init__(self, server: ForkServer, pid: int) -> None:
        self.server = server
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.server.pump()
        return self.returncode


class ForkServer:
    """The client side: starts ``python -m salt_bringup.fork_server`` with the graph's environment and
    asks it for node processes."""

    def __init__(self, env: dict[str, str], log_path: Path, ready_timeout_s: float = 60.0) -> None:
        self._log = open(log_path, "w")  # noqa: SIM115 - the server writes its stderr there for its lifetime
        self.process = subprocess.Popen([sys.executable, "-m", "salt_bringup.fork_server"], env=env,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log,
                                        start_new_session=True, preexec_fn=die_with_parent)
        self._buffer = b""
        self._children: dict[int, ForkedProcess] = {}
        self._exits: dict[int, int] = {}
        self._replies: list[dict] = []
        try:
            ready = self._next_reply(ready_timeout_s)
        except ForkServerError:
            self.close(timeout_s=0.0)
            raise
        if not ready.get("ready"):
            self.close()
            raise ForkServerError(f"fork server not usable: {ready}")
        self.skipped: list[str] = ready.get("skipped", [])

    def spawn(self, argv: list[str], log_path: Path, timeout_s: float = 30.0) -> ForkedProcess:
        if self.process.poll() is not None:
            raise ForkServerError(f"fork server exited with {self.process.returncode}")
        open(log_path, "w").close()  # there, and empty, once spawn returns (as with Popen's log)
        self.process.stdin.write((json.dumps({"argv": argv, "log": str(log_path)}) + "\n").encode())
        self.process.stdin.flush()
        reply = self._next_reply(timeout_s)
        if "pid" not in reply:
            raise ForkServerError(reply.get("error", f"unexpected reply {reply}"))
        child = ForkedProcess(self, reply["pid"])
        self._children[child.pid] = child
        if child.pid in self._exits:  # ended before its reply was read
            child.returncode = self._exits.pop(child.pid)
        return child

    def pump(self) -> None:
        """Read whatever the server has said (child exits), without blocking."""
        fd = self.process.stdout.fileno()
        while select.select([fd], [], [], 0)[0]:
            chunk = os.read(fd, 65536)
            if not chunk:
                self._server_gone()
                return
            self._buffer += chunk
            self._parse()

    def _parse(self) -> None:
        while b"\n" in self._buffer:
            line, self._buffer = self._buffer.split(b"\n", 1)
            message = json.loads(line)
            if "exit" in message:
                child = self._children.get(message["exit"])
                if child is None:
                    self._exits[message["exit"]] = message["code"]
                else:
                    child.returncode = message["code"]
            else:
                self._replies.append(message)

    def _next_reply(self, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        fd = self.process.stdout.fileno()
        while not self._replies:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ForkServerError(f"no answer from the fork server within {timeout_s} s")
            if select.select([fd], [], [], min(left, 0.1))[0]:
                chunk = os.read(fd, 65536)
                if not chunk:
                    self._server_gone()
                    raise ForkServerError(f"fork server exited with {self.process.wait()}")
                self._buffer += chunk
                self._parse()
        return self._replies.pop(0)

    def _server_gone(self) -> None:
        """The server is gone, and with it (parent-death signal) its children: whatever has not
        reported an exit was terminated."""
        for child in self._children.values():
            if child.returncode is None:
                child.returncode = -signal.SIGTERM

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the server (once ProcessGraph has stopped the children)."""
        with contextlib.suppress(OSError, ValueError):
            self.process.stdin.close()
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        with contextlib.suppress(OSError, ValueError):
            self.pump()
        self._log.close()


if __name__ == "__main__":
    sys.exit(serve())
