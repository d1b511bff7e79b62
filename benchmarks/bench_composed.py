"""frames/s of `salt label` as the multi-process graph and `--composed` (the same stage cores in one process),
side by side on one bag, and whether their SemanticKITTI labels are byte-identical.

    .venv/bin/python benchmarks/bench_composed.py                      # the dense 100-frame urban drive
    .venv/bin/python benchmarks/bench_composed.py --bag bags/urban64.mcap --rounds 2

Without --bag the drive is simulated once into --work (`salt sim --scenario urban --lidar hdl64 --frames 100
--seed 11`, as bench_quality.py makes it). Rounds alternate graph / composed so a machine that slows down
(shared cores) hurts both alike. frames/s = frames / run.json wall_s (the writer's lifetime, the figure of
BENCHMARKS.md) and frames / the whole command (start-up and parameter resolution included); the CPU time
of the whole command's process tree per frame says what a run costs whatever else shares the machine.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SALT = [sys.executable, "-m", "salt_bringup.cli"]


def simulated_drive(work: Path, frames: int, seed: int) -> Path:
    bag = work / f"urban_{frames}_s{seed}.mcap"
    if not bag.exists():
        subprocess.run([*SALT, "sim", "--scenario", "urban", "--lidar", "hdl64", "--frames", str(frames), "--seed",
                        str(seed), "--density", "1.0", "--out", str(bag)], check=True, capture_output=True)
    return bag


def label(bag: Path, out: Path, composed: bool) -> dict:
    """One `salt label` run: frames, run.json's wall_s, the whole command's wall and CPU seconds (its
    process tree: every node process is waited for)."""
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.monotonic()
    result = subprocess.run([*SALT, "label", str(bag), "--out", str(out), "--force",
                             *(["--composed"] if composed else [])], capture_output=True, text=True)
    command_s = time.monotonic() - started
    cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (cpu_after.ru_utime - cpu_before.ru_utime) + (cpu_after.ru_stime - cpu_before.ru_stime)
    if result.returncode != 0:
        raise SystemExit(f"salt label {'--composed ' if composed else ''}failed ({result.returncode}):\n"
                         f"{result.stderr[-3000:]}")
    run = json.loads((out / "run.json").read_text())
    return {"frames": run["frames_out"], "wall_s": run["wall_s"], "command_s": command_s, "cpu_s": cpu_s,
            "stage_ms_median": run["stage_ms_median"]}


def label_files(run: Path) -> dict[str, bytes]:
    root = run / "semantic_kitti" / "sequences"
    return {str(path.relative_to(root)): path.read_bytes() for path in sorted(root.rglob("*.label"))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bag", type=Path, help="bag to label (default: the simulated dense urban drive)")
    parser.add_argument("--frames", type=int, default=100, help="frames of the simulated drive")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--rounds", type=int, default=1, help="graph / composed pairs, alternated")
    parser.add_argument("--work", type=Path, help="folder for the bag and runs (default: a temp dir)")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-composed-"))
    work.mkdir(parents=True, exist_ok=True)
    bag = args.bag.resolve() if args.bag else simulated_drive(work, args.frames, args.seed)
    print(f"bag {bag}; runs in {work}")
    rows: dict[str, list[dict]] = {"graph": [], "composed": []}
    identical = True
    for round_index in range(args.rounds):
        for mode in rows:
            rows[mode].append(label(bag, work / f"{mode}_{round_index}", composed=mode == "composed"))
        identical &= label_files(work / f"graph_{round_index}") == label_files(work / f"composed_{round_index}")
    print(f"{'mode':10s} {'frames':>6s} {'frames/s (run.json wall_s)':>28s} {'frames/s (whole command)':>26s} "
          f"{'CPU ms/frame (whole command)':>30s}")
    best = {}
    for mode, runs in rows.items():
        speeds = [r["frames"] / r["wall_s"] for r in runs]
        commands = [r["frames"] / r["command_s"] for r in runs]
        cpu = [1e3 * r["cpu_s"] / r["frames"] for r in runs]
        best[mode] = max(speeds)
        print(f"{mode:10s} {runs[0]['frames']:6d} {' / '.join(f'{v:.2f}' for v in speeds):>28s} "
              f"{' / '.join(f'{v:.2f}' for v in commands):>26s} {' / '.join(f'{v:.0f}' for v in cpu):>30s}")
        print(f"{'':10s} stage ms/frame (median, last round): "
              + ", ".join(f"{k} {v:.0f}" for k, v in runs[-1]["stage_ms_median"].items()))
    print(f"composed / graph: {best['composed'] / best['graph']:.2f}x (best rounds); labels byte-identical: "
          f"{'yes' if identical else 'NO'}")
    if not identical:
        sys.exit(1)


if __name__ == "__main__":
    main()
