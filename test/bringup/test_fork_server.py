"""The fork server that starts the node processes (salt_bringup.fork_server): what a child gets, what
ProcessGraph sees of it, and the fall-back to one interpreter per process."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from salt_bringup import runner
from salt_bringup.fork_server import ForkServer, ForkServerError
from salt_bringup.graph import NodeSpec
from salt_bringup.runner import ProcessGraph, describe_exit

PROBE = '''
import os, sys, time
print("argv", sys.argv[1:], "name", __name__, "session", os.getsid(0) == os.getpid(), flush=True)
print("preloaded numpy", "numpy" in sys.modules, flush=True)
mode = sys.argv[1]
if mode == "exit":
    sys.exit(int(sys.argv[2]))
if mode == "raise":
    raise RuntimeError("probe failed on purpose")
if mode == "sleep":
    time.sleep(float(sys.argv[2]))
if mode == "thread":  # a non-daemon thread still running when the module ends: the exit waits for it
    import atexit, threading
    atexit.register(lambda: print("atexit ran", flush=True))
    threading.Thread(target=lambda: (time.sleep(0.3), print("thread finished", flush=True))).start()
'''


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    (tmp_path / "fork_probe.py").write_text(PROBE)
    # one BLAS thread, as the graph's environment has it (salt_bringup.domain): the server forks only
    # while single-threaded, and OpenBLAS would start its pool at the numpy import
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
                OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


def wait_exit(process, timeout_s: float = 120.0) -> int:  # generous: a busy 2-core machine
    deadline = time.monotonic() + timeout_s
    while process.poll() is None:
        assert time.monotonic() < deadline, "child did not exit"
        time.sleep(0.02)
    return process.returncode


def test_a_forked_child_runs_its_module_as_main_with_its_arguments_and_log(env, tmp_path):
    server = ForkServer(env, tmp_path / "server.log")
    try:
        child = server.spawn(["fork_probe", "exit", "0"], tmp_path / "ok.log")
        assert wait_exit(child) == 0
        log = (tmp_path / "ok.log").read_text()
        assert "argv ['exit', '0'] name __main__ session True" in log  # own session, like start_new_session
        assert "preloaded numpy True" in log  # imported once by the server, shared with the child
        assert wait_exit(server.spawn(["fork_probe", "exit", "3"], tmp_path / "three.log")) == 3
        failing = server.spawn(["fork_probe", "raise"], tmp_path / "raise.log")
        assert wait_exit(failing) == 1
        assert "RuntimeError: probe failed on purpose" in (tmp_path / "raise.log").read_text()
        threaded = server.spawn(["fork_probe", "thread"], tmp_path / "thread.log")
        assert wait_exit(threaded) == 0
        assert (tmp_path / "thread.log").read_text().endswith("thread finished\natexit ran\n")  # as at exit
        missing = server.spawn(["no_such_module_here"], tmp_path / "missing.log")
        assert wait_exit(missing) == 1
        assert "No module named no_such_module_here" in (tmp_path / "missing.log").read_text()
    finally:
        server.close()


def test_a_killed_child_reads_like_popen_and_its_title_names_its_module(env, tmp_path):
    server = ForkServer(env, tmp_path / "server.log")
    try:
        child = server.spawn(["fork_probe", "sleep", "60"], tmp_path / "sleep.log")
        deadline = time.monotonic() + 120
        while "preloaded" not in (tmp_path / "sleep.log").read_text():
            assert time.monotonic() < deadline
            time.sleep(0.02)
        command = Path(f"/proc/{child.pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        assert f"{sys.executable} -m fork_probe sleep 60" in command  # ps shows the node, not the server
        assert child.poll() is None
        os.killpg(child.pid, signal.SIGKILL)  # what ProcessGraph.stop_all does, last
        assert wait_exit(child) == -signal.SIGKILL
    finally:
        server.close()


def _running(pid: int) -> bool:
    """The process exists and is not a zombie; /proc/PID can vanish between two reads (reaped by init)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


def test_children_die_with_the_server_and_bad_requests_get_an_answer(env, tmp_path):
    server = ForkServer(env, tmp_path / "server.log")
    child = server.spawn(["fork_probe", "sleep", "60"], tmp_path / "orphan.log")
    with pytest.raises(ForkServerError, match="bad request"):
        server.spawn([], tmp_path / "empty.log")
    server.process.kill()  # the server dies however it dies: its children get SIGTERM
    server.process.wait()
    deadline = time.monotonic() + 120  # generous: a busy 2-core machine may take long to schedule it
    while _running(child.pid):
        assert time.monotonic() < deadline, "child outlived the fork server"
        time.sleep(0.05)
    assert child.poll() == -signal.SIGTERM
    with pytest.raises(ForkServerError):
        server.spawn(["fork_probe", "exit", "0"], tmp_path / "late.log")
    server.close()


def test_process_graph_forks_and_falls_back_to_one_interpreter_per_process(env, tmp_path, monkeypatch):
    spec = NodeSpec("probe", "fork_probe", "")
    graph = ProcessGraph(tmp_path / "params.yaml", env, tmp_path / "logs")
    node = graph.start(spec)
    assert wait_exit(node.process) == 0  # 'fork_probe --ros-args ...': mode '--ros-args' just returns
    assert "argv ['--ros-args', '--params-file'" in node.tail()
    assert type(node.process).__name__ == "ForkedProcess"
    graph.stop_all()

    def broken(*args, **kwargs):
        raise ForkServerError("no fork server here")

    monkeypatch.setattr(runner, "ForkServer", broken)
    fallback = ProcessGraph(tmp_path / "params.yaml", env, tmp_path / "logs2")
    node = fallback.start(NodeSpec("probe", "fork_probe", ""))
    assert wait_exit(node.process) == 0
    assert type(node.process).__name__ == "Popen"
    assert "preloaded numpy False" in node.tail()
    failing = ProcessGraph(tmp_path / "params.yaml", env, tmp_path / "logs3", fork=False)
    node = failing.start(NodeSpec("probe", "no_such_module_here", ""))
    wait_exit(node.process)
    assert "exit code 1" in describe_exit(node)
