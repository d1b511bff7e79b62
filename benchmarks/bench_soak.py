"""Soak run: a long simulated bag through the real multi-process graph, printing the RSS of
every node over time. Memory must stay flat (bounded queues and windows), not grow with length.

    .venv/bin/python benchmarks/bench_soak.py --frames 2000 --graph baseline
    .venv/bin/python benchmarks/bench_soak.py --frames 300 --graph salt --density 0.2
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

SALT = [sys.executable, "-m", "salt_bringup.cli"]


def node_rss(root: psutil.Process) -> dict[str, float]:
    """MB per node process (named by its module), plus `salt` itself."""
    out = {"salt": root.memory_info().rss / 2**20}
    for child in root.children(recursive=True):
        try:
            args = child.cmdline()
            name = next((a.split(".")[-1] for a in args if a.endswith("_node")), child.name())
            out[name] = out.get(name, 0.0) + child.memory_info().rss / 2**20
        except psutil.Error:
            continue
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--graph", default="baseline")
    parser.add_argument("--density", type=float, default=0.2, help="salt sim --density")
    parser.add_argument("--every-s", type=float, default=10.0, help="seconds between RSS samples")
    parser.add_argument("--work", type=Path, default=None)
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-soak-"))
    bag = work / f"soak_{args.frames}.mcap"
    if not bag.exists():
        subprocess.run([*SALT, "sim", "--scenario", "urban", "--lidar", "hdl64", "--frames", str(args.frames),
                        "--seed", "23", "--density", str(args.density), "--no-imu", "--out", str(bag)],
                       check=True, capture_output=True)
    process = subprocess.Popen([*SALT, "label", str(bag), "--out", str(work / "run"), "--force", "--graph",
                                args.graph], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    root, started, rows = psutil.Process(process.pid), time.monotonic(), []
    while process.poll() is None:
        time.sleep(args.every_s)
        try:
            sample = node_rss(root)
        except psutil.Error:
            break
        rows.append((time.monotonic() - started, sample))
        total = sum(sample.values())
        print(f"{rows[-1][0]:7.0f} s  total {total:7.0f} MB  " +
              "  ".join(f"{k} {v:.0f}" for k, v in sorted(sample.items())), flush=True)
    print(f"exit {process.wait()}; {len(rows)} samples; run in {work / 'run'}")
    if len(rows) >= 4:
        quarter = max(len(rows) // 4, 1)
        early = sum(sum(s.values()) for _, s in rows[quarter:2 * quarter]) / quarter
        late = sum(sum(s.values()) for _, s in rows[-quarter:]) / quarter
        print(f"mean RSS second quarter {early:.0f} MB, last quarter {late:.0f} MB "
              f"({100 * (late - early) / early:+.1f} %)")


if __name__ == "__main__":
    main()
