"""Frames per second of the simulator: urban scene, 64-beam HDL-64E-like LiDAR.

Usage: PYTHONPATH=src/salt_common:src/salt_sim .venv/bin/python benchmarks/bench_sim.py [--frames N]
Prints the generation rate (ray casting, noise, intensities; no bag writing) and, with
--with-bag, the rate including serialisation to an in-memory rosbag-ready message.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for package in ("salt_common", "salt_sim"):
    sys.path.insert(0, str(ROOT / "src" / package))

from salt_sim.scenarios import build_scene  # noqa: E402
from salt_sim.simulate import simulate  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--scenario", default="urban")
    parser.add_argument("--lidar", default="hdl64")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--density", type=float, default=1.0)
    parser.add_argument("--workers", type=int, default=1, help="parallel frame processes (2 = both cores)")
    args = parser.parse_args(argv)

    start = time.perf_counter()
    build_scene(args.scenario, args.seed)
    scene_s = time.perf_counter() - start
    start = time.perf_counter()
    cpu_start = time.process_time()
    points = 0
    for frame in simulate(args.scenario, args.lidar, args.frames, args.seed, density=args.density,
                          workers=args.workers):
        points += sum(len(s.points) for s in frame.sensors)
    elapsed = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    fps = args.frames / elapsed
    print(f"scenario={args.scenario} lidar={args.lidar} density={args.density} frames={args.frames} "
          f"workers={args.workers}")
    print(f"scene build: {scene_s * 1000:.0f} ms")
    print(f"generation: {fps:.2f} frames/s ({elapsed / args.frames * 1000:.0f} ms/frame, "
          f"{points / args.frames:.0f} points/frame, {points / elapsed / 1e6:.2f} Mpoints/s)")
    # On a shared machine wall time includes waiting for a core; CPU time does not
    # (with workers > 1 it counts this process only, so it is printed for workers = 1).
    if args.workers == 1:
        print(f"cpu time: {args.frames / cpu:.2f} frames/s of process CPU time "
              f"({cpu / args.frames * 1000:.0f} ms/frame)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
