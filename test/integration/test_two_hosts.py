"""The graph split over two hosts (issue 8): two network namespaces joined by a veth pair stand
for host A (the bag, `salt label`, odometry, writer) and host B (the labeler, started by hand as
the README says). DDS discovery is unicast to the static peers on the veth addresses; each
namespace has its own /dev/shm, so Fast DDS cannot take its shared-memory shortcut and every
sample between the hosts crosses the veth as UDP. The labels must be byte-identical to those of
the same bag labelled on one host, and no multicast may appear on the veth."""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from salt_bringup.domain import DomainLease, ros_environment
from salt_common.bag import read_messages

pytestmark = pytest.mark.faults

SUBNET = "10.231.7"
HOST_A, HOST_B = f"{SUBNET}.1", f"{SUBNET}.2"
REMOTE_NODE, REMOTE_MODULE = "baseline_labeler", "salt_segmentation.baseline_node"
FRAMES = 4
CLONE_NEWNET = 0x40000000
ETH_P_ALL = 0x0003
# A private tmpfs on /dev/shm: the namespace is then a host of its own for Fast DDS's
# shared-memory transport too (the netns alone shares /dev/shm with the other "host").
OWN_SHM = 'mount -t tmpfs tmpfs /dev/shm && exec "$@"'


def wait_for(predicate, timeout: float, what: str, poll: float = 0.1) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def run(*argv: str, timeout: float = 15) -> subprocess.CompletedProcess:
    result = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, check=False)
    assert result.returncode == 0, f"{' '.join(argv)}: {result.stderr.strip()}"
    return result


@dataclass
class TwoHosts:
    """Namespaces `a` and `b`, veth ends `veth_a` (HOST_A) and `veth_b` (HOST_B), and the
    processes started in them (stopped at teardown whatever happened)."""

    a: str
    b: str
    veth_a: str
    veth_b: str
    processes: list[subprocess.Popen] = field(default_factory=list)

    def start(self, netns: str, argv: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
        with open(log, "w") as handle:
            process = subprocess.Popen(["ip", "netns", "exec", netns, "unshare", "--mount", "sh", "-c", OWN_SHM,
                                        "sh", *argv], env=env, stdout=handle, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, start_new_session=True)
        self.processes.append(process)
        return process

    def setup(self) -> None:
        for netns in (self.a, self.b):
            run("ip", "netns", "add", netns)
            run("ip", "-n", netns, "link", "set", "lo", "up")
        run("ip", "link", "add", self.veth_a, "type", "veth", "peer", "name", self.veth_b)
        for netns, veth, address in ((self.a, self.veth_a, HOST_A), (self.b, self.veth_b, HOST_B)):
            run("ip", "link", "set", veth, "netns", netns)
            run("ip", "-n", netns, "addr", "add", f"{address}/24", "dev", veth)
            run("ip", "-n", netns, "link", "set", veth, "up")

    def teardown(self) -> None:
        """SIGINT first (salt then stops its nodes in order), SIGKILL for whatever is still in
        the namespaces, then delete them (which deletes the veth pair too)."""
        for process in self.processes:
            if process.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGINT)
        with contextlib.suppress(AssertionError):
            wait_for(lambda: all(p.poll() is not None for p in self.processes), 10, "processes to stop")
        for netns in (self.a, self.b):
            pids = subprocess.run(["ip", "netns", "pids", netns], capture_output=True, text=True, timeout=10).stdout
            for pid in pids.split():
                with contextlib.suppress(ProcessLookupError):
                    os.kill(int(pid), signal.SIGKILL)
        for process in self.processes:
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(timeout=5)
        for netns in (self.a, self.b):
            subprocess.run(["ip", "netns", "delete", netns], capture_output=True, timeout=10, check=False)
        subprocess.run(["ip", "link", "delete", self.veth_a], capture_output=True, timeout=10, check=False)
        left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=10).stdout
        assert not {self.a, self.b} & {line.split()[0] for line in left.splitlines() if line.strip()}, left


@pytest.fixture
def two_hosts():
    if os.geteuid() != 0:
        pytest.skip("needs root: the test creates network namespaces (ip netns) and a veth pair")
    missing = [tool for tool in ("ip", "unshare", "mount") if shutil.which(tool) is None]
    if missing:
        pytest.fail(f"the two-host test needs {missing} (iproute2, util-linux) on PATH")
    tag = os.getpid()  # names unique per test process; the address plan is private to the namespaces
    hosts = TwoHosts(f"salt-a-{tag}", f"salt-b-{tag}", f"sva{tag}", f"svb{tag}")
    try:
        hosts.setup()
        yield hosts
    finally:
        hosts.teardown()


class VethSniffer:
    """Counts the frames on host A's veth end (both directions, an AF_PACKET socket opened inside
    the namespace): UDP to multicast or broadcast addresses, and unicast UDP bytes."""

    def __init__(self, netns: str, iface: str):
        libc = ctypes.CDLL(None, use_errno=True)
        with open("/proc/self/ns/net") as home, open(f"/run/netns/{netns}") as target:
            if libc.setns(target.fileno(), CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), f"setns into {netns}")
            try:
                self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
                self.sock.bind((iface, 0))
            finally:
                if libc.setns(home.fileno(), CLONE_NEWNET) != 0:
                    raise OSError(ctypes.get_errno(), "setns back to the test's namespace")
        # A large buffer so that bursts of cloud fragments are counted, not dropped (33 = SO_RCVBUFFORCE).
        self.sock.setsockopt(socket.SOL_SOCKET, 33, 64 << 20)
        self.sock.settimeout(0.1)
        self.multicast_udp = 0
        self.unicast_udp_bytes = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.sock.recv(65536)
            except TimeoutError:
                continue
            self._count(frame)

    def _count(self, frame: bytes) -> None:
        ethertype = int.from_bytes(frame[12:14], "big")
        if ethertype == 0x0800 and frame[23] == 17:  # IPv4 UDP
            dst = frame[30:34]
            if 224 <= dst[0] < 240 or dst[3] == 255 or frame[0] & 1:
                self.multicast_udp += 1
            else:
                self.unicast_udp_bytes += len(frame)
        elif ethertype == 0x86DD and frame[20] == 17 and frame[38] == 0xFF:  # IPv6 UDP to ff00::/8
            self.multicast_udp += 1

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.sock.close()


def salt_cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "salt_bringup.cli", *args]


def free_domain() -> int:
    lease = DomainLease()  # the namespaces are isolated, but salt's lease files are shared with other runs
    lease.release()
    return lease.domain_id


def label_files(run: Path) -> dict[str, bytes]:
    sequence = run / "semantic_kitti" / "sequences" / "00"
    return {str(p.relative_to(sequence)): p.read_bytes()
            for folder in ("labels", "presegments") for p in sorted((sequence / folder).iterdir())}


def point_labels(run: Path) -> dict[tuple[str, int], np.ndarray]:
    return {(topic, stamp): np.asarray(msg.labels) for topic, _, stamp, msg in read_messages(run / "labels.mcap")
            if topic.startswith("/salt/labels/")}


def test_graph_split_over_two_hosts_gives_the_labels_of_one_host(tmp_path, two_hosts):
    started = time.monotonic()
    bag = tmp_path / "urban.mcap"
    # No IMU: the gyro prior (work in progress) makes odometry depend on when IMU samples arrive,
    # so even two single-host runs can differ; this test is about the split, not that.
    run(*salt_cli("sim", "--scenario", "urban", "--lidar", "hdl64", "--frames", str(FRAMES), "--density", "0.25",
                  "--no-imu", "--out", str(bag), "--quiet"), timeout=120)
    clouds = [msg for topic, _, _, msg in read_messages(bag) if topic.startswith("/lidar/")]
    assert len(clouds) == FRAMES

    single = tmp_path / "single"
    run(*salt_cli("label", str(bag), "--out", str(single), "--graph", "baseline"), timeout=120)

    # Host A: salt without the labeler, discovery to HOST_B only. Host B: the labeler by hand.
    split = tmp_path / "split"
    domain = free_domain()
    sniffer = VethSniffer(two_hosts.a, two_hosts.veth_a)
    try:
        salt_a = two_hosts.start(two_hosts.a, salt_cli("label", str(bag), "--out", str(split), "--graph", "baseline",
                                                       "--remote", REMOTE_NODE, "--static-peers", HOST_B,
                                                       "--domain-id", str(domain), "--stall-timeout", "60"),
                                 dict(os.environ), tmp_path / "host_a.log")
        wait_for(lambda: (split / "params.yaml").exists() or salt_a.poll() is not None, 30, "RUN/params.yaml")
        assert salt_a.poll() is None, (tmp_path / "host_a.log").read_text()
        node_b = two_hosts.start(two_hosts.b, [sys.executable, "-m", REMOTE_MODULE, "--ros-args", "--params-file",
                                               str(split / "params.yaml")],
                                 ros_environment(domain, HOST_A), tmp_path / "host_b.log")
        try:
            status = salt_a.wait(timeout=120)
        except subprocess.TimeoutExpired:
            status = None
        host_a_log = (tmp_path / "host_a.log").read_text()
        assert status == 0, f"salt on host A: {status}\n{host_a_log}\nhost B:\n{(tmp_path / 'host_b.log').read_text()}"
        assert f"expecting '{REMOTE_NODE}' from another host" in host_a_log
        assert "python -m salt_segmentation.baseline_node --ros-args" in host_a_log
        # A remote node keeps running after the run (README): Ctrl-C stops it cleanly.
        assert node_b.poll() is None, (tmp_path / "host_b.log").read_text()
        os.killpg(node_b.pid, signal.SIGINT)
        assert node_b.wait(timeout=15) == 0, (tmp_path / "host_b.log").read_text()
        assert f"end of stream after {FRAMES} frames" in (tmp_path / "host_b.log").read_text()
    finally:
        sniffer.stop()

    for run_dir in (single, split):
        summary = json.loads((run_dir / "run.json").read_text())
        assert summary["frames_in"] == summary["frames_out"] == FRAMES, run_dir
    assert label_files(split) == label_files(single)
    assert len(label_files(single)) == 2 * FRAMES
    single_labels, split_labels = point_labels(single), point_labels(split)
    assert len(single_labels) == FRAMES and split_labels.keys() == single_labels.keys()
    for key, labels in single_labels.items():
        assert labels.tobytes() == split_labels[key].tobytes(), key
    seq = Path("semantic_kitti", "sequences", "00", "poses.txt")
    assert (split / seq).read_bytes() == (single / seq).read_bytes()

    # Nothing but unicast crossed the "network", and the clouds did cross it (no shared memory).
    assert sniffer.multicast_udp == 0, f"{sniffer.multicast_udp} multicast/broadcast UDP frames on the veth"
    min_cloud_bytes = sum(c.width * c.height for c in clouds) * 12  # x, y, z float32 at least
    assert sniffer.unicast_udp_bytes > min_cloud_bytes, (sniffer.unicast_udp_bytes, min_cloud_bytes)
    print(f"\ntwo-host test: {time.monotonic() - started:.1f} s; {sniffer.unicast_udp_bytes / 1e6:.1f} MB unicast "
          f"UDP over the veth, 0 multicast", file=sys.stderr)
