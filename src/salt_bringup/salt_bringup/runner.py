"""Run a node graph: one OS process per node (default) or all in one process.

Exit codes of `salt label` / `salt live` when a process of the graph dies (``Death.status``):
3 a stage node stopped, 6 the writer was killed (by a signal), 7 the fork server died (and with it
every node process forked from it). (1 incomplete run, 2 bad arguments, 4 stalled, 5 nothing labelled,
130 interrupted: label.py.) The terminal line and run.json's ``died`` name the process and
the signal; the run folder is left openable (``record_death``).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from salt_bringup.exit_status import ExitStatus
from salt_bringup.fork_server import ForkedProcess, ForkServer, ForkServerError, die_with_parent
from salt_bringup.graph import PLAYER, GraphSpec, NodeSpec


def log_tail(path: Path, lines: int = 15) -> str:
    """The last ``lines`` lines of a log ('' when it cannot be read)."""
    try:
        with open(path, errors="replace") as handle:
            return "".join(deque(handle, maxlen=lines))
    except OSError:
        return ""


@dataclass
class NodeProcess:
    spec: NodeSpec
    process: subprocess.Popen | ForkedProcess
    log_path: Path

    def tail(self, lines: int = 15) -> str:
        return log_tail(self.log_path, lines)


@dataclass
class ProcessGraph:
    """Starts each node as `python -m module --ros-args --params-file F` in its own session,
    so Ctrl-C at the terminal reaches only `salt`, which then stops the nodes in order.

    ``fork``: the processes are forked from a fork server that has imported the heavy libraries once
    (salt_bringup.fork_server: ~0.5 s of CPU less per process); if it cannot start, each node starts as
    its own interpreter, as with ``fork=False``."""

    params_file: Path
    env: dict[str, str]
    log_dir: Path
    processes: dict[str, NodeProcess] = field(default_factory=dict)
    fork: bool = True
    _server: ForkServer | None = None
    _server_failed: str = ""

    def start(self, spec: NodeSpec) -> NodeProcess:
        return self._spawn(spec, [spec.module])

    def start_group(self, specs: list[NodeSpec]) -> NodeProcess:
        """Several nodes in one process (``salt_bringup.container``); its log is shared, and each node's
        usual ``logs/<node>.log`` name links to it."""
        if len(specs) == 1:
            return self.start(specs[0])
        group = NodeSpec("+".join(spec.name for spec in specs), "salt_bringup.container", "")
        node = self._spawn(group, [group.module, *[f"{spec.module}:{spec.node_class}" for spec in specs]])
        for spec in specs:
            link = self.log_dir / f"{spec.name}.log"
            with contextlib.suppress(OSError):
                link.unlink(missing_ok=True)
                link.symlink_to(node.log_path.name)
        return node

    def _spawn(self, spec: NodeSpec, module_args: list[str]) -> NodeProcess:
        """`python -m <module_args> --ros-args --params-file F`, logging to ``logs/<spec.name>.log``."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{spec.name}.log"
        ros_args = ["--ros-args", "--params-file", str(self.params_file)]
        process = None
        server = self._fork_server()
        if server is not None:
            try:
                process = server.spawn([*module_args, *ros_args], log_path)
            except ForkServerError as error:  # the nodes it forked already keep running under it
                self._give_up_forking(f"{error}")
        if process is None:
            with open(log_path, "w") as log:  # the child has its own copy of the descriptor
                process = subprocess.Popen([sys.executable, "-m", *module_args, *ros_args], env=self.env,
                                           stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                           start_new_session=True, preexec_fn=die_with_parent)
        node = NodeProcess(spec, process, log_path)
        self.processes[spec.name] = node
        return node

    def _fork_server(self) -> ForkServer | None:
        if not self.fork or self._server_failed:
            return None
        if self._server is None:
            try:
                self._server = ForkServer(self.env, self.log_dir / "fork_server.log")
            except (ForkServerError, OSError) as error:
                self._give_up_forking(f"{error}")
        return None if self._server_failed else self._server

    def _give_up_forking(self, why: str) -> None:
        self._server_failed = why
        print(f"salt: node processes start as their own interpreters ({why})", file=sys.stderr)

    def exited(self) -> list[NodeProcess]:
        return [p for p in self.processes.values() if p.process.poll() is not None]

    def death(self) -> Death | None:
        """The process whose end stops the run abnormally, checked in the order that names the cause:
        the fork server (its nodes die with it: blaming the writer would mislead), the writer killed by a
        signal, any other node but the player (whose ends `salt` handles itself). None: nothing died."""
        server = self._server
        if server is not None and server.process.poll() is not None:
            return Death("fork_server", "salt_bringup.fork_server", server.process.returncode,
                         self.log_dir / "fork_server.log", ExitStatus.FORK_SERVER_DIED,
                         [p.process.pid for p in self.processes.values() if isinstance(p.process, ForkedProcess)])
        for node in self.exited():
            code = node.process.returncode
            if node.spec.name == "writer" and code < 0:
                return Death("writer", node.spec.module, code, node.log_path, ExitStatus.WRITER_DIED)
            if node.spec.name not in ("writer", PLAYER.name):
                return Death(node.spec.name, node.spec.module, code, node.log_path, ExitStatus.STAGE_DIED,
                             text=describe_exit(node))
        return None

    def stop_all(self, grace_s: float = 10.0) -> None:
        """SIGINT, then SIGTERM, then SIGKILL to whatever is left: never an orphan."""
        for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            alive = [p for p in self.processes.values() if p.process.poll() is None]
            if not alive:
                break
            for p in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.process.pid, sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(p.process.poll() is None for p in alive):
                time.sleep(0.05)
        if self._server is not None:
            self._server.close()
            self._server = None


def how_it_ended(code: int) -> str:
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"killed by signal {signal.Signals(-code).name}"
        return f"killed by signal {-code}"
    return f"exit code {code}"


@dataclass
class Death:
    """A process of the graph that ended the run: who, how (``returncode`` as Popen's), salt's exit code."""

    process: str  # node name, "+"-joined group, or "fork_server"
    module: str
    returncode: int
    log_path: Path
    status: int
    orphans: list[int] = field(default_factory=list)  # forked nodes that get SIGTERM from its death
    text: str = ""  # the terminal line, when describe_exit's (groups of nodes) says it better

    def describe(self) -> str:
        if self.text:
            return self.text
        what = ("the fork server (every node process forked from it was stopped with it)"
                if self.process == "fork_server" else f"node '{self.process}' ({self.module})")
        return f"{what} died: {how_it_ended(self.returncode)}; log {self.log_path}"

    def tail(self, lines: int = 15) -> str:
        return log_tail(self.log_path, lines)

    def as_json(self) -> dict:
        code = self.returncode
        return {"process": self.process, "module": self.module, "exit_code": code if code >= 0 else None,
                "signal": signal.Signals(-code).name if code < 0 and -code in signal.valid_signals() else None,
                "salt_exit_code": self.status, "log": str(self.log_path)}


def _wait_gone(pids: list[int], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    for pid in pids:
        while time.monotonic() < deadline:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            except PermissionError:  # the pid is someone else's now
                break
            time.sleep(0.05)


def record_death(out: Path, death: Death, wait_s: float = 30.0) -> dict:
    """After the graph stopped: leave ``out`` openable and say in run.json what died.

    A writer that still ran its shutdown (SIGTERM/SIGINT) wrote run.json itself: it gets ``died`` and
    ``complete: false``. A killed writer left its SemanticKITTI sequences valid up to the frame it was
    writing (poses.txt / times.txt grow a line per frame): that frame's files are removed, run.json is
    written here, and its cut MCAP (no index) becomes labels.mcap, which salt's reader and Foxglove read
    up to its last complete chunk."""
    from salt_bringup.writer_core import repair_run, write_run_summary

    _wait_gone(death.orphans, wait_s)  # the forked writer may still be writing run.json
    run_json = out / "run.json"
    problem = f"{death.describe()}; the run stopped there"
    if run_json.is_file():
        summary = json.loads(run_json.read_text())
    else:
        sequences = repair_run(out)
        summary = {"bag": _source_bag(out), "frames_in": None, "frames_out": sum(s["frames"] for s in sequences),
                   "semantic_kitti_sequences": sequences, "problems": [],
                   "note": "written by salt after the writer died: frames_in and the per-frame report are unknown"}
        partial = out / "labels.mcap.partial"
        cut = sorted(partial.glob("*.mcap")) if partial.is_dir() else []
        if cut and not (out / "labels.mcap").exists():
            os.replace(cut[0], out / "labels.mcap")
            with contextlib.suppress(OSError):
                for leftover in partial.iterdir():
                    leftover.unlink()
                partial.rmdir()
            summary["labels_mcap"] = ("cut off where the writer died (no index): salt's bag reader and Foxglove "
                                      "read it up to its last complete chunk")
    summary["complete"] = False
    summary["died"] = death.as_json()
    summary["problems"] = [problem, *summary.get("problems", [])]
    write_run_summary(run_json, summary)
    return summary


def _source_bag(out: Path) -> str | None:
    try:
        import yaml

        params = yaml.safe_load((out / "params.yaml").read_text()) or {}
        return (params.get("writer", {}).get("ros__parameters", {}).get("source_bag")) or None
    except (OSError, ValueError, AttributeError, ImportError):
        return None


def describe_exit(node: NodeProcess) -> str:
    how = how_it_ended(node.process.returncode)
    members = node.spec.name.split("+")
    what = (f"node '{members[0]}' ({node.spec.module})" if len(members) == 1
            else "nodes " + ", ".join(f"'{m}'" for m in members) + " (one process)")
    return f"{what} stopped: {how}; log {node.log_path}"


def process_groups(graph: GraphSpec, specs: list[NodeSpec], requested: list[str] | None = None
                   ) -> list[list[NodeSpec]]:
    """The processes to start: the groups first, then every other node alone, each list in ``specs``
    order. ``requested``: the `--group` values ('a,b,c' each; 'none' = one process per node); None = the
    graph's own groups.
    The player and the writer always run alone (``salt`` watches them by name); a node not started on
    this host (``--remote``) leaves its group."""
    if requested is None:
        groups = [list(g) for g in graph.groups]
    else:
        groups = [[n.strip() for n in g.split(",") if n.strip()] for g in requested if g.strip().lower() != "none"]
    names = [n.name for n in graph.nodes]
    seen: set[str] = set()
    for group in groups:
        for name in group:
            if name not in names:
                raise ValueError(f"--group {','.join(group)}: '{name}' is not a node of graph '{graph.name}' ({names})")
            if name in ("writer", PLAYER.name):
                raise ValueError(f"--group {','.join(group)}: the {name} runs in a process of its own")
            if name in seen:
                raise ValueError(f"--group: '{name}' is in two groups")
            seen.add(name)
    out = [members for group in groups if (members := [spec for spec in specs if spec.name in group])]
    return out + [[spec] for spec in specs if spec.name not in seen]


def nodes_to_start(graph: GraphSpec, with_player: bool, remote: tuple[str, ...] = ()) -> list[NodeSpec]:
    """The graph's nodes this host runs: all but those started on another host (``remote``);
    the player waits for the remote ones' readiness all the same."""
    unknown = set(remote) - {n.name for n in graph.nodes}
    if unknown:
        raise ValueError(f"--remote {sorted(unknown)}: not nodes of graph '{graph.name}' "
                         f"({[n.name for n in graph.nodes]})")
    if "writer" in remote:
        raise ValueError("--remote writer: the writer runs where `salt` writes the outputs")
    return [n for n in graph.nodes if n.name not in remote] + ([PLAYER] if with_player else [])
