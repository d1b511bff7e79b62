"""The batch and the live profile side by side (issue 17): frames/s, latency and label quality.

For each drive (simulated: the dense urban HDL-64E drive, the indoor VLP-16 drive, the campus three-LiDAR
rig; or a real labelled scan of ../shared/data/real-labelled/), in one run:

* batch: `salt label` (the paper's profile, the multi-process graph), as fast as it goes;
* live: `salt label --profile live` as fast as it goes (frames/s), and paced at the recorded 10 Hz
  (`--rate 1`: every cloud arrives at its due time; latency from then to its labels out; a profile that
  cannot keep up shows it as a growing latency, never as dropped frames);

then `salt eval` on each: PQ, LSTQ, points to fix, clicks.

    .venv/bin/python benchmarks/bench_live.py                       # the three simulated drives, 100 frames
    .venv/bin/python benchmarks/bench_live.py --drives urban --frames 40
    .venv/bin/python benchmarks/bench_live.py --drives kitti-scan rellis3d-offroad
    .venv/bin/python benchmarks/bench_live.py --drives urban --no-batch --variants live --rounds 2 \
        --params a.yaml b.yaml                                      # two live settings, alternating
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SALT = [sys.executable, "-m", "salt_bringup.cli"]
DRIVES = {  # name -> (salt sim arguments, salt label arguments)
    "urban": (["--scenario", "urban", "--lidar", "hdl64"], []),
    "indoor": (["--scenario", "indoor", "--lidar", "vlp16"], ["--indoor"]),
    "campus": (["--scenario", "campus", "--lidar", "campus_rig"], []),
}
REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real-labelled"
REAL_SCANS = ("kitti-scan", "rellis3d-offroad")


def drive_bag(work: Path, drive: str, frames: int, seed: int) -> tuple[Path, list[str], list[str]]:
    """(bag, salt label arguments, salt eval arguments) of a drive, made once into ``work``."""
    if drive in REAL_SCANS:
        bag = work / f"{drive}.mcap"
        if not bag.exists():
            subprocess.run([*SALT, "convert-kitti", str(REAL / drive / "velodyne"), "--out", str(bag)], check=True,
                           capture_output=True)
        return bag, [], ["--gt", str(REAL / drive), "--classes", "semantic-kitti"]
    sim, label_args = DRIVES[drive]
    bag = work / f"{drive}_{frames}_s{seed}.mcap"
    if not bag.exists():
        subprocess.run([*SALT, "sim", *sim, "--frames", str(frames), "--seed", str(seed), "--out", str(bag)],
                       check=True, capture_output=True)
    return bag, label_args, ["--gt", str(bag)]


def run(bag: Path, out: Path, options: list[str], eval_args: list[str]) -> dict:
    started = time.monotonic()
    result = subprocess.run([*SALT, "label", str(bag), "--out", str(out), "--force", *options], capture_output=True,
                            text=True)
    command_s = time.monotonic() - started
    if result.returncode != 0:
        raise SystemExit(f"salt label {' '.join(options)} failed ({result.returncode}):\n{result.stderr[-3000:]}")
    subprocess.run([*SALT, "eval", "--run", str(out), *eval_args], check=True, capture_output=True)
    summary = json.loads((out / "run.json").read_text())
    scores = json.loads((out / "eval.json").read_text())["summary"]
    return {"frames_in": summary["frames_in"], "frames_out": summary["frames_out"], "wall_s": summary["wall_s"],
            "command_s": command_s, "latency_ms": summary.get("latency_ms"), "scores": scores,
            "heavy": (summary.get("heavy_windows"), summary.get("heavy_applied")),
            "stage_ms": summary.get("stage_ms_median", {})}


def line(drive: str, name: str, result: dict) -> str:
    s, latency = result["scores"], result["latency_ms"]
    lstq = f"{s['LSTQ']:5.1f}" if s.get("LSTQ") is not None else "    -"
    timing = (f"latency p50 {latency['p50']:6.0f} p95 {latency['p95']:6.0f} max {latency['max']:6.0f} ms"
              if latency else "latency -")
    return (f"{drive:9s} {name:18s} frames {result['frames_out']:4d}/{result['frames_in']:4d} "
            f"{result['frames_out'] / max(result['wall_s'], 1e-9):5.2f} fr/s | {timing} | PQ {s['PQ']:5.1f} "
            f"LSTQ {lstq} to fix {s['points_to_fix']:4.1f} % clicks {s['clicks']:5d}"
            + (f" | heavy windows {result['heavy'][0]}, landed {result['heavy'][1]}" if result["heavy"][0] else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drives", nargs="+", default=list(DRIVES), choices=[*DRIVES, *REAL_SCANS])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--work", type=Path, help="folder for bags and runs (default: a temp dir)")
    parser.add_argument("--no-batch", action="store_true", help="the live profile only")
    parser.add_argument("--variants", nargs="+", default=["live", "live_10hz"], choices=["live", "live_10hz"],
                        help="the live runs: as fast as it goes, and paced at the recorded 10 Hz")
    parser.add_argument("--params", type=Path, nargs="+", help="--params files for the live runs (e.g. a live: "
                        "section); several: each is a variant of its own (named by its file), side by side")
    parser.add_argument("--rounds", type=int, default=1, help="run the variants this many times, alternating "
                        "(timings side by side on a shared machine)")
    parser.add_argument("--tag", default="", help="suffix of the run folders (runs of two versions side by side)")
    parser.add_argument("--discard-runs", action="store_true", help="remove each run folder once evaluated (a "
                        "100-frame dense run writes ~0.8 GB)")
    parser.add_argument("--json", type=Path, help="also write every result here")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-live-"))
    results: dict[str, dict[str, dict]] = {}
    for drive in args.drives:
        bag, label_args, eval_args = drive_bag(work, drive, args.frames, args.seed)
        variants: dict[str, list[str]] = {} if args.no_batch else {"batch": []}
        for params in args.params or [None]:
            live = ["--profile", "live", *(["--params", str(params)] if params else [])]
            suffix = f"-{params.stem}" if params and len(args.params) > 1 else ""
            variants.update({f"{name}{suffix}": options for name, options in
                             {"live": live, "live_10hz": [*live, "--rate", "1"]}.items() if name in args.variants})
        for round_index in range(args.rounds):
            for name, options in variants.items():
                result = run(bag, work / f"{drive}_{name}{args.tag}", [*options, *label_args], eval_args)
                key = name if args.rounds == 1 else f"{name} #{round_index + 1}"
                results.setdefault(drive, {})[key] = result
                if args.discard_runs:
                    shutil.rmtree(work / f"{drive}_{name}{args.tag}", ignore_errors=True)
                stages = ", ".join(f"{k} {v:.0f}" for k, v in sorted(result["stage_ms"].items()))
                print(f"{line(drive, key, result)}\n          stage ms/frame (median): {stages}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    print(f"bags and runs in {work} (--json: every figure)")


if __name__ == "__main__":
    main()
