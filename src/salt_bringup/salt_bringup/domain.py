"""Pick a free ROS_DOMAIN_ID on this machine and hold it for the run (pure core)."""

from __future__ import annotations

import fcntl
import os
import random
from collections.abc import Mapping
from pathlib import Path

LOCK_DIR = Path(os.environ.get("SALT_DOMAIN_LOCK_DIR", "/tmp/salt-ros-domains"))
# 0 is the default every ROS tool uses; 101-232 avoids the ranges other tools pick first.
DOMAIN_RANGE = range(101, 233)


class DomainLease:
    """An flock on LOCK_DIR/<id>.lock: held while the run lives, released by the OS if it dies."""

    def __init__(self, requested: int | None = None):
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        candidates = [requested] if requested is not None else random.sample(list(DOMAIN_RANGE), len(DOMAIN_RANGE))
        for domain in candidates:
            if not 0 <= domain <= 232:
                raise ValueError(f"ROS_DOMAIN_ID must be within 0..232, got {domain}")
            handle = open(LOCK_DIR / f"{domain}.lock", "w")  # noqa: SIM115 - held for the run
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                if requested is not None:
                    raise RuntimeError(f"ROS_DOMAIN_ID {domain} is in use by another salt run") from None
                continue
            self.domain_id = domain
            self._handle = handle
            return
        raise RuntimeError("no free ROS_DOMAIN_ID left in 101..232")

    def release(self) -> None:
        self._handle.close()


def live_domain_id(requested: int | None, environ: Mapping[str, str] = os.environ) -> int | None:
    """The domain `salt live` joins: --domain-id, else the exported ROS_DOMAIN_ID (the robot's
    topics are there), else None (a free one). `salt label` replays its own bag and keeps a free one."""
    if requested is not None:
        return requested
    value = environ.get("ROS_DOMAIN_ID", "").strip()
    if not value:
        return None
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID={value!r} is not a number within 0..232") from None


FASTDDS_PROFILE = Path(__file__).parent / "config" / "fastdds.xml"


def ros_environment(domain_id: int, static_peers: str | None = None, live: bool = False) -> dict[str, str]:
    """Environment of every process `salt` starts: loopback-only automatic discovery, own
    domain; ``static_peers`` ('hostB;10.0.0.7') adds unicast discovery of nodes on other
    hosts (no multicast) for a graph split over machines. ``live``: an exported
    ROS_AUTOMATIC_DISCOVERY_RANGE is kept (a robot's driver may run on another host of its network)."""
    env = dict(os.environ)
    if not (live and env.get("ROS_AUTOMATIC_DISCOVERY_RANGE")):
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if static_peers:
        env["ROS_STATIC_PEERS"] = static_peers
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Frequent participant announcements (config/fastdds.xml says why); a profile the user gives wins.
    if env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp" and not any(
            env.get(name) for name in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    env["PYTHONUNBUFFERED"] = "1"
    # One BLAS / OpenMP thread per node: the graph is one process per node already, and every
    # process's own thread pool on top oversubscribes the cores (a (N, 3) @ (3, 3) point transform
    # took 65 ms instead of 6 ms with OpenBLAS threads fighting the other nodes). A value the user
    # set wins (e.g. more torch threads for a SAM2 node on its own machine).
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(name, "1")
    return env
