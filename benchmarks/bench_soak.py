"""Soak run: a long simulated bag through the real multi-process graph, printing the RSS of
every node over time and its slope. Memory must stay flat (bounded queues and windows), not grow
with length.

    .venv/bin/python benchmarks/bench_soak.py --frames 2000 --graph baseline --density 0.2
    .venv/bin/python benchmarks/bench_soak.py --frames 2000 --graph salt --density 0.3 --every-s 30
    # live-like overload: replay at recorded speed without lockstep (odometry drops the oldest)
    .venv/bin/python benchmarks/bench_soak.py --frames 2000 --graph salt --density 0.3 --no-lockstep --rate 1

The slope is a least-squares line through the samples after the first quarter (start-up: imports,
KISS-ICP's map filling, the windows filling), in MB per minute and MB per 1,000 frames.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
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


def frames_written(run: Path) -> int:
    """Frames on disk so far (the writer's SemanticKITTI scans); cheap enough to count every sample."""
    try:
        return sum(1 for _ in os.scandir(run / "semantic_kitti" / "sequences" / "00" / "velodyne"))
    except FileNotFoundError:
        return 0


def slope(times_s: np.ndarray, values: np.ndarray) -> float:
    """Least-squares MB per second (0 with fewer than two distinct times)."""
    if len(times_s) < 2 or np.ptp(times_s) == 0:
        return 0.0
    return float(np.polyfit(times_s, values, 1)[0])


def report(rows: list[tuple[float, int, dict[str, float]]]) -> None:
    # Samples taken while the graph shuts down (some nodes already gone) would read as a fall.
    full = max((len(sample) for _, _, sample in rows), default=0)
    rows = [row for row in rows if len(row[2]) == full]
    if len(rows) < 4:
        print(f"{len(rows)} samples: too few for a slope (lower --every-s)")
        return
    settled = rows[len(rows) // 4:]
    times = np.array([t for t, _, _ in settled])
    frames = np.array([f for _, f, _ in settled], dtype=float)
    names = sorted({name for _, _, sample in settled for name in sample})
    frames_per_s = slope(times, frames)
    print(f"slope over the last {len(settled)} of {len(rows)} samples ({times[0]:.0f}-{times[-1]:.0f} s, "
          f"{frames_per_s:.2f} frames/s):")
    for name in [*names, "total"]:
        values = np.array([sum(s.values()) if name == "total" else s.get(name, 0.0) for _, _, s in settled])
        per_s = slope(times, values)
        per_1000 = f"{1000 * per_s / frames_per_s:+8.1f} MB/1000 frames" if frames_per_s > 0 else ""
        print(f"  {name:>16}  {values[0]:7.0f} -> {values[-1]:7.0f} MB  {60 * per_s:+7.2f} MB/min  {per_1000}")
    quarter = max(len(rows) // 4, 1)
    early = np.mean([sum(s.values()) for _, _, s in rows[quarter:2 * quarter]])
    late = np.mean([sum(s.values()) for _, _, s in rows[-quarter:]])
    print(f"mean RSS second quarter {early:.0f} MB, last quarter {late:.0f} MB ({100 * (late - early) / early:+.1f} %)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--graph", default="baseline", help="salt | baseline_ground | baseline")
    parser.add_argument("--density", type=float, default=0.2, help="salt sim --density (0.3 keeps the salt "
                        "graph's 2,000 frames feasible on 2 cores)")
    parser.add_argument("--every-s", type=float, default=10.0, help="seconds between RSS samples")
    parser.add_argument("--rate", type=float, help="salt label --rate (default: lockstep, as fast as it goes)")
    parser.add_argument("--no-lockstep", action="store_true", help="salt label --no-lockstep: the input does not "
                        "wait for the graph, the odometry's overload_policy drop_oldest bounds the queues")
    parser.add_argument("--params", type=Path, help="salt label --params")
    parser.add_argument("--work", type=Path, default=None, help="folder for the bag and the run (default: a temp)")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-soak-"))
    work.mkdir(parents=True, exist_ok=True)
    bag = work / f"soak_{args.frames}_d{args.density:g}.mcap"
    if not bag.exists():
        started = time.monotonic()
        subprocess.run([*SALT, "sim", "--scenario", "urban", "--lidar", "hdl64", "--frames", str(args.frames),
                        "--seed", "23", "--density", str(args.density), "--no-imu", "--out", str(bag)],
                       check=True, capture_output=True)
        print(f"simulated {bag} in {time.monotonic() - started:.0f} s", flush=True)
    run = work / f"run_{args.graph}"
    command = [*SALT, "label", str(bag), "--out", str(run), "--force", "--graph", args.graph]
    command += ["--rate", str(args.rate)] if args.rate is not None else []
    command += ["--no-lockstep"] if args.no_lockstep else []
    command += ["--params", str(args.params)] if args.params else []
    print(" ".join(command[2:]), flush=True)
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    root, started, rows = psutil.Process(process.pid), time.monotonic(), []
    while process.poll() is None:
        time.sleep(args.every_s)
        try:
            sample = node_rss(root)
        except psutil.Error:
            break
        if len(sample) <= 1:  # the nodes are gone: the run is ending
            continue
        rows.append((time.monotonic() - started, frames_written(run), sample))
        elapsed, done, _ = rows[-1]
        print(f"{elapsed:7.0f} s  {done:5d} frames  total {sum(sample.values()):7.0f} MB  "
              + "  ".join(f"{k} {v:.0f}" for k, v in sorted(sample.items())), flush=True)
    print(f"exit {process.wait()} after {time.monotonic() - started:.0f} s; {len(rows)} samples; run in {run}")
    summary_path = run / "run.json"
    if summary_path.exists():
        summary = json.loads(summary_path.read_text())
        print(f"frames in {summary['frames_in']}, labels out {summary['frames_out']}, "
              f"dropped {summary.get('frames_dropped', 0)}, skipped {len(summary.get('skipped_frames', []))}")
    report(rows)


if __name__ == "__main__":
    main()
