"""Run a node graph: one OS process per node (default) or all in one process."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from salt_bringup.fork_server import ForkedProcess, ForkServer, ForkServerError, die_with_parent
from salt_bringup.graph import PLAYER, GraphSpec, NodeSpec


@dataclass
class NodeProcess:
    spec: NodeSpec
    process: subprocess.Popen | ForkedProcess
    log_path: Path

    def tail(self, lines: int = 15) -> str:
        try:
            with open(self.log_path, errors="replace") as handle:
                return "".join(deque(handle, maxlen=lines))
        except OSError:
            return ""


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


def describe_exit(node: NodeProcess) -> str:
    code = node.process.returncode
    how = f"killed by signal {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"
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
