"""The camera mode (salt_camera) on the simulated drives: LiDAR-only against with the camera, day and night.

For each scenario `salt sim` makes two bags with one calibrated front camera, the same seed and LiDAR,
once by day (`--camera front`) and once at night (`--camera front-night`: an almost black, noisy image);
each bag is labelled twice with `salt label --composed` (all stages in one process, byte-identical to
the graph), `--cameras none` (LiDAR-only) and `--cameras auto` (the camera stage refines the labels),
and scored with `salt eval` (the zero-shot protocol, classes salt). One row per (scenario, light,
cameras): PQ, LSTQ, points to fix %, clicks, frames/s (run.json frames_out / wall_s), the camera
stage's median ms per frame (run.json stage_ms_median["camera"], and in brackets camera_ms_median:
label_with_cameras alone), its share of the per-frame time (camera ms / sum of the stage medians) and
the wall-time ratio of the run with the camera to the run without; then the deltas camera - LiDAR-only
against the targets of issue 20 (day: points to fix lower and PQ >= +1; night: PQ and points to fix
no worse; one camera: at most +30 % time per frame), with the share of the points whose presegment id
the camera changed. The LiDAR-only labels of the day and the night bag must be identical (the camera
does not change the LiDAR): the presegments and labels files of the two runs are compared byte for byte.

    .venv/bin/python benchmarks/bench_camera_sim.py --frames 40 --scenarios urban_real --work /tmp/salt-camsim
    .venv/bin/python benchmarks/bench_camera_sim.py --frames 40 --scenarios urban_real urban --repeat 2
    .venv/bin/python benchmarks/bench_camera_sim.py --frames 40 --scenarios urban_real urban campus
    .venv/bin/python benchmarks/bench_camera_sim.py --frames 40 --size 1280x720 --seed 11 --density 1.0

The commands it runs per scenario (S: the scenario, L: its LiDAR, e.g. urban_real / hdl64):

    salt sim --scenario S --lidar L --frames 40 --seed 11 --density 1.0 --camera front|front-night \
        --camera-size 640x360 --out WORK/S_40f_s11_d1_640x360_day|night.mcap --quiet
    salt label BAG --out WORK/S_day|night_none|auto --cameras none|auto --composed --force
    salt eval --run WORK/S_day_none --gt BAG --json WORK/S_day_none/eval.json

Bags already in --work (same name: scenario, frames, seed, density, size, light) are reused; the runs
are always redone (without --keep-runs, each run's labels.mcap and velodyne/ are removed once it is
scored; --repeat N: N times per camera mode, the timings of the fastest). Timings are of the
machine it runs on (other processes included).
"""

from __future__ import annotations

import argparse
import filecmp
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SALT = [sys.executable, "-m", "salt_bringup.cli"]
SCENARIOS = {  # scenario -> salt sim arguments (as in bench_quality.py)
    "urban_real": ["--scenario", "urban_real", "--lidar", "hdl64"],
    "urban": ["--scenario", "urban", "--lidar", "hdl64"],
    "campus": ["--scenario", "campus", "--lidar", "campus_rig"],
}
LIGHTS = {"day": "front", "night": "front-night"}  # light -> salt sim --camera
CAMERAS = ("none", "auto")  # salt label --cameras
SEQUENCE = Path("semantic_kitti") / "sequences" / "00"


def make_bag(scenario: str, light: str, args: argparse.Namespace, work: Path) -> Path:
    name = f"{scenario}_{args.frames}f_s{args.seed}_d{args.density:g}_{args.size}_{light}.mcap"
    bag = work / name
    if not bag.exists():
        command = [*SALT, "sim", *SCENARIOS[scenario], "--frames", str(args.frames), "--seed", str(args.seed),
                   "--density", str(args.density), "--camera", LIGHTS[light], "--camera-size", args.size,
                   "--out", str(bag), "--quiet"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            bag.unlink(missing_ok=True)
            raise RuntimeError(f"salt sim failed ({done.returncode}): {done.stderr[-2000:]}")
    return bag


def label_and_score(bag: Path, run: Path, cameras: str, keep: bool = False) -> dict:
    command = [*SALT, "label", str(bag), "--out", str(run), "--cameras", cameras, "--composed", "--force"]
    started, before = time.monotonic(), resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(command, capture_output=True, text=True)
    command_s, after = time.monotonic() - started, resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)  # the whole command's CPU
    if done.returncode != 0:
        raise RuntimeError(f"salt label failed ({done.returncode}): {done.stderr[-2000:]}")
    subprocess.run([*SALT, "eval", "--run", str(run), "--gt", str(bag), "--json", str(run / "eval.json")],
                   check=True, capture_output=True)
    scores = json.loads((run / "eval.json").read_text())["summary"]
    summary = json.loads((run / "run.json").read_text())
    if not keep:  # ~0.3 GB a run: the labels bag and the scans' copy go, presegments/ and labels/ stay
        (run / "labels.mcap").unlink(missing_ok=True)
        shutil.rmtree(run / SEQUENCE / "velodyne", ignore_errors=True)
    frames = summary.get("frames") or []
    return {"scores": scores, "frames_out": summary["frames_out"], "wall_s": summary["wall_s"],
            "command_s": command_s, "cpu_s": cpu_s, "stage_ms": summary["stage_ms_median"],
            "cameras": summary.get("cameras") or [], "camera_ms_median": summary.get("camera_ms_median"),
            "frames_without_camera": [f.get("frame") for f in frames if not f.get("cameras")],
            "problems": summary.get("problems") or []}


def same_labels(run_a: Path, run_b: Path) -> tuple[bool, str]:
    """Whether the two runs wrote byte-identical presegments/ and labels/ files (and which differ if not)."""
    notes = []
    for folder in ("presegments", "labels"):
        a, b = run_a / SEQUENCE / folder, run_b / SEQUENCE / folder
        names_a = sorted(p.name for p in a.glob("*.label"))
        names_b = sorted(p.name for p in b.glob("*.label"))
        if not names_a or names_a != names_b:
            notes.append(f"{folder}: files {len(names_a)} vs {len(names_b)}")
            continue
        _, mismatch, errors = filecmp.cmpfiles(a, b, names_a, shallow=False)
        if mismatch or errors:
            notes.append(f"{folder}: {len(mismatch) + len(errors)} of {len(names_a)} files differ "
                         f"(first {sorted(mismatch + errors)[0]})")
        else:
            notes.append(f"{folder}: {len(names_a)} files identical")
    return all("identical" in n for n in notes), "; ".join(notes)


def relabelled(run_lidar: Path, run_camera: Path) -> float | None:
    """% of the points whose presegment id the camera changed (same bag, LiDAR-only against with the camera)."""
    a, b = run_lidar / SEQUENCE / "presegments", run_camera / SEQUENCE / "presegments"
    changed = total = 0
    for path in sorted(a.glob("*.label")):
        other = b / path.name
        if not other.is_file():
            return None
        x, y = np.fromfile(path, dtype=np.uint32), np.fromfile(other, dtype=np.uint32)
        if x.size != y.size:
            return None
        changed, total = changed + int(np.count_nonzero(x != y)), total + x.size
    return 100 * changed / total if total else None


def _camera_ms(result: dict) -> float | None:
    return result["stage_ms"].get("camera")


def row(scenario: str, light: str, cameras: str, result: dict, wall_ratio: float | None) -> str:
    s = result["scores"]
    fps = result["frames_out"] / result["wall_s"]
    camera = _camera_ms(result)
    if camera is None:
        camera_text = f"{'-':>17s} {'-':>6s} {'-':>6s}"
    else:
        share = camera / sum(result["stage_ms"].values())
        inner = result["camera_ms_median"]
        camera_text = (f"{camera:6.0f} ({'-' if inner is None else f'{inner:5.0f}'}) {100 * share:5.1f}% "
                       f"{'-' if wall_ratio is None else f'{wall_ratio:5.2f}x':>6s}")
    lstq = "    -" if s.get("LSTQ") is None else f"{s['LSTQ']:5.1f}"
    return (f"{scenario:10s} {light:5s} {cameras:4s} | {s['PQ']:5.1f} {lstq} {s['points_to_fix']:6.2f} "
            f"{s['clicks']:6d} | {fps:5.2f} | {camera_text}")


def delta_row(scenario: str, light: str, lidar: dict, camera: dict, changed: float | None) -> str:
    a, b = lidar["scores"], camera["scores"]
    d_pq, d_fix = b["PQ"] - a["PQ"], b["points_to_fix"] - a["points_to_fix"]
    d_lstq = "    -" if a.get("LSTQ") is None or b.get("LSTQ") is None else f"{b['LSTQ'] - a['LSTQ']:+5.1f}"
    wall = camera["wall_s"] / camera["frames_out"] / (lidar["wall_s"] / lidar["frames_out"]) - 1
    cpu = camera["cpu_s"] / camera["frames_out"] / (lidar["cpu_s"] / lidar["frames_out"]) - 1
    stages = sum(v for k, v in camera["stage_ms"].items() if k != "camera")
    cam_ms = _camera_ms(camera) or 0.0
    if light == "day":
        quality = d_fix < 0 and d_pq >= 1.0
        target = "day: to fix lower and PQ >= +1"
    else:
        quality = d_fix <= 0 and d_pq >= 0
        target = "night: PQ and to fix no worse"
    cost = wall <= 0.30
    return (f"{scenario:10s} {light:5s} cam-lidar | PQ {d_pq:+5.1f} LSTQ {d_lstq} to fix {d_fix:+6.2f} "
            f"clicks {b['clicks'] - a['clicks']:+5d} relabelled {'-' if changed is None else f'{changed:.2f}'} % | "
            f"time/frame {100 * wall:+5.1f}% (wall), CPU {100 * cpu:+5.1f}%, camera "
            f"{cam_ms:.0f} ms = +{100 * cam_ms / stages:.1f}% of the other stages' medians | targets: "
            f"{target} {'PASS' if quality else 'FAIL'}; <= +30 % time {'PASS' if cost else 'FAIL'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--scenarios", nargs="+", default=["urban_real"], choices=list(SCENARIOS))
    parser.add_argument("--work", type=Path, default=None, help="folder for bags and runs (default: a temp dir)")
    parser.add_argument("--size", default="640x360", help="camera image size WxH (salt sim --camera-size)")
    parser.add_argument("--seed", type=int, default=11, help="simulation seed (the demo bags use 0)")
    parser.add_argument("--density", type=float, default=1.0, help="salt sim --density (1 = full resolution)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="label each bag this many times per camera mode; timings of the fastest run (wall_s)")
    parser.add_argument("--keep-runs", action="store_true",
                        help="keep each run's labels.mcap and velodyne/ copy (~0.3 GB a run at 40 frames)")
    parser.add_argument("--json", type=Path, default=None, help="also write all results here")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-camsim-"))
    work.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    results: dict[str, dict[str, dict[str, dict]]] = {}
    notes: list[str] = []
    header = (f"{'scenario':10s} {'light':5s} {'cams':4s} | {'PQ':>5s} {'LSTQ':>5s} {'fix%':>6s} {'clicks':>6s} | "
              f"{'fr/s':>5s} | {'cam ms (inner)':>17s} {'share':>6s} {'wall':>6s}")
    rows, deltas = [], []
    for scenario in args.scenarios:
        for light in LIGHTS:
            try:
                bag = make_bag(scenario, light, args, work)
            except RuntimeError as error:
                notes.append(f"{scenario} {light}: skipped, the simulated camera does not work there: {error}")
                print(notes[-1], flush=True)
                continue
            for cameras in CAMERAS:
                runs = [label_and_score(bag, work / f"{scenario}_{light}_{cameras}", cameras, args.keep_runs)
                        for _ in range(max(args.repeat, 1))]
                result = min(runs, key=lambda r: r["wall_s"] / max(r["frames_out"], 1))
                result["wall_s_all"] = [r["wall_s"] for r in runs]
                result["cpu_s"] = min(r["cpu_s"] for r in runs)
                if any(r["scores"] != runs[0]["scores"] for r in runs):
                    notes.append(f"{scenario} {light} {cameras}: scores differ between the repeats")
                results.setdefault(scenario, {}).setdefault(light, {})[cameras] = result
            pair = results[scenario][light]
            if not pair["auto"]["cameras"] or pair["auto"]["camera_ms_median"] is None:
                notes.append(f"{scenario} {light}: the camera was never used (run.json cameras "
                             f"{pair['auto']['cameras']}, problems {pair['auto']['problems'][:3]})")
            ratio = pair["auto"]["wall_s"] / pair["none"]["wall_s"]
            for cameras in CAMERAS:
                rows.append(row(scenario, light, cameras, pair[cameras], ratio if cameras == "auto" else None))
                print(rows[-1], flush=True)
            changed = relabelled(work / f"{scenario}_{light}_none", work / f"{scenario}_{light}_auto")
            deltas.append(delta_row(scenario, light, pair["none"], pair["auto"], changed))
            print(deltas[-1], flush=True)
            missing = pair["auto"]["frames_without_camera"]
            if missing:
                notes.append(f"{scenario} {light}: {len(missing)} of {pair['auto']['frames_out']} frames labelled "
                             f"without the camera (frames {missing[:10]}{' ...' if len(missing) > 10 else ''})")
            for cameras in CAMERAS:
                for problem in pair[cameras]["problems"][:5]:
                    notes.append(f"{scenario} {light} {cameras}: problem: {problem}")
        if {"day", "night"} <= set(results.get(scenario, {})):
            same, detail = same_labels(work / f"{scenario}_day_none", work / f"{scenario}_night_none")
            notes.append(f"{scenario}: LiDAR-only labels of the day and the night bag "
                         f"{'IDENTICAL' if same else 'DIFFER'} ({detail})")
            print(notes[-1], flush=True)
    total = time.monotonic() - started
    print()
    print(f"camera mode on the simulated drives: {args.frames} frames, seed {args.seed}, density {args.density:g}, "
          f"camera {args.size}, salt label --composed")
    print(header)
    print("-" * len(header))
    print("\n".join(rows))
    print()
    print("\n".join(deltas))
    print()
    print("cam ms: the camera stage's median ms/frame (run.json stage_ms_median['camera']; in brackets "
          "camera_ms_median, label_with_cameras alone); share: of the sum of the stage medians; wall: run.json "
          "wall_s with the camera / without; CPU: user+system s of the whole `salt label` command (start-up "
          "included) per frame; relabelled: points whose presegment id the camera changed"
          + (f"; timings: the fastest of {args.repeat} runs each" if args.repeat > 1 else ""))
    for note in notes:
        print(f"note: {note}")
    print(f"benchmark wall time {total:.0f} s; bags and runs in {work}")
    if args.json:
        args.json.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                         "results": results, "notes": notes, "wall_s": total}, indent=2))


if __name__ == "__main__":
    main()
