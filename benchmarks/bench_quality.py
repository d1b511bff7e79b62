"""Label quality, annotator effort, speed and memory of the graphs on simulated and real scans.

For each scenario: `salt sim` makes a bag (seeds other than the demo bags'), or, for the real
scans of ../shared/data/real-labelled/ (`kitti-scan`, `rellis3d-offroad`), `salt convert-kitti`
turns the scan into a bag; then for each variant `salt label` + `salt eval` (real scans: the
strict semantic-kitti classes); prints a table like the paper's ablation table with the
annotator's effort (points to fix, clicks, things split), the end-to-end frames/s, the
per-stage median ms/frame and the peak RSS of the whole graph.

    .venv/bin/python benchmarks/bench_quality.py --frames 100 --scenarios urban indoor campus
    .venv/bin/python benchmarks/bench_quality.py --frames 40 --scenarios urban --variants baseline salt
    .venv/bin/python benchmarks/bench_quality.py --scenarios kitti-scan rellis3d-offroad \
        --variants salt ground_cmeans ground_no_beam ground_no_roughness ground_no_steps
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil
import yaml

SCENARIOS = {  # scenario -> (salt sim arguments, salt label arguments)
    "urban": (["--scenario", "urban", "--lidar", "hdl64"], []),  # the easy street: classes kept apart
    # classes touch as on real streets; calibrated on the real scans (bench_sim_realism.py)
    "urban_real": (["--scenario", "urban_real", "--lidar", "hdl64"], []),
    "indoor": (["--scenario", "indoor", "--lidar", "vlp16"], ["--indoor"]),
    "campus": (["--scenario", "campus", "--lidar", "campus_rig"], []),
}
REAL_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real-labelled"
REAL_SCANS = ("kitti-scan", "rellis3d-offroad")  # folders of REAL_DATA: velodyne/*.bin + labels/*.label
for _scan in REAL_SCANS:
    SCENARIOS[_scan] = ([], [])


def _ground(**regions: object) -> dict:
    return {"ground_cluster": {"regions": regions}}


VARIANTS = {  # name -> (graph, parameter overrides[, extra `salt label` options])
    "baseline": ("baseline", {}),
    "baseline_ground": ("baseline_ground", {}),
    "salt": ("salt", {}),
    "bev_view": ("salt", {"pseudo_camera": {"view": "bev"}}),
    "origin_view": ("salt", {"pseudo_camera": {"view": "origin"}}),
    "3d_nms_only": ("salt", {"segmentation": {"fusion": {"use_4d_nms": False, "use_smoothing": False}}}),
    "4d_nms_no_smoothing": ("salt", {"segmentation": {"fusion": {"use_smoothing": False}}}),
    "no_4d_nms": ("salt", {"segmentation": {"fusion": {"use_4d_nms": False}}}),
    "images_640x480": ("salt", {"pseudo_camera": {"image_width_px": 640, "image_height_px": 480}}),
    "images_480x360": ("salt", {"pseudo_camera": {"image_width_px": 480, "image_height_px": 360}}),
    "images_320x240": ("salt", {"pseudo_camera": {"image_width_px": 320, "image_height_px": 240}}),
    "cameras_4": ("salt", {"pseudo_camera": {"cameras": 4}}),
    "cameras_6": ("salt", {"pseudo_camera": {"cameras": 6}}),
    "search_5x5": ("salt", {"pseudo_camera": {"t_candidates": 5, "alpha_candidates": 5}}),
    # ground: the paper's fuzzy c-means instead of the regions, and the regions without one cue each
    "ground_cmeans": ("salt", {"ground_cluster": {"method": "cmeans"}}),
    "ground_no_beam": ("salt", _ground(beam_normalise=False)),
    "ground_no_intensity": ("salt", _ground(intensity_weight=0.0)),
    "ground_no_roughness": ("salt", _ground(roughness_weight=0.0)),
    "ground_no_steps": ("salt", _ground(step_weight=0.0)),
    "ground_no_region_merge": ("salt", _ground(region_merge_rounds=0)),
    "ground_no_strips": ("salt", _ground(strip_passes=0)),  # strips along borders kept as regions
    # the clicks / points to fix trade-off: smaller or larger least region (default 200 points)
    "ground_min_100": ("salt", _ground(min_region_points=100)),
    "ground_min_300": ("salt", _ground(min_region_points=300)),
    "ground_min_500": ("salt", _ground(min_region_points=500)),
    # processes: the salt graph's default runs ground_split + ground_cluster + superframe in one container
    "one_process_per_node": ("salt", {}, ["--group", "none"]),
    "no_fork": ("salt", {}, ["--no-fork"]),  # every node process its own interpreter (no fork server)
    # the cameras on 2 threads in pseudo_camera and segmentation (the default: one after another)
    "threads_2": ("salt", {"pseudo_camera": {"threads": 2}, "segmentation": {"threads": 2}}),
    # lockstep window (frames in flight; the default is 36): speed against memory
    "window_24": ("salt", {"player": {"window_frames": 24}, "odometry": {"in_flight_frames": 24}}),
    "window_36": ("salt", {"player": {"window_frames": 36}, "odometry": {"in_flight_frames": 36}}),
}
SALT = [sys.executable, "-m", "salt_bringup.cli"]


def peak_rss_of_tree(process: subprocess.Popen, stop: threading.Event, out: dict, interval_s: float = 0.5,
                     count_root: bool = False) -> None:
    """Sum of RSS over `salt` and every node process it started, sampled every 0.5 s; and the sum of
    their PSS (proportional set size): the node processes are forked from one server and share its
    imported libraries, which the RSS sum counts once per process. ``count_root``: the CPU of `salt`
    itself too (as 'salt')."""
    root = psutil.Process(process.pid)
    peak, peak_pss, samples, started = 0, 0, [], time.monotonic()
    cpu_s: dict[str, float] = {}  # node module -> its last CPU time (user + system), start-up included
    while not stop.is_set():
        try:
            children = root.children(recursive=True)
            total = root.memory_info().rss + sum(c.memory_info().rss for c in children)
            peak = max(peak, total)
            pss = 0
            for member in (root, *children):
                with contextlib.suppress(psutil.Error):
                    pss += member.memory_full_info().pss
            peak_pss = max(peak_pss, pss)
            samples.append((time.monotonic() - started, total / 2**20))
            for child in children:
                with contextlib.suppress(psutil.Error):
                    cmdline = child.cmdline()
                    name = next((a for a in cmdline if a.endswith("_node")), child.name())
                    if "salt_bringup.container" in cmdline:  # several nodes in one process
                        name = "+".join(a.split(":")[0].rsplit(".", 1)[-1] for a in cmdline
                                        if a.endswith("Node") and ":" in a)
                    times = child.cpu_times()
                    cpu_s[name.rsplit(".", 1)[-1]] = times.user + times.system
            if count_root:
                times = root.cpu_times()
                cpu_s["salt"] = times.user + times.system
        except psutil.Error:
            pass
        time.sleep(interval_s)
    out["peak_rss_mb"] = peak / 2**20
    out["peak_pss_mb"] = peak_pss / 2**20
    out["cpu_s"] = cpu_s
    # RSS at tenths of the run (does memory grow with the bag's length?)
    if samples:
        duration = samples[-1][0]
        out["rss_mb_by_tenth"] = [round(max((m for t, m in samples if t <= duration * k / 10), default=0.0))
                                  for k in range(1, 11)]


def run_variant(bag: Path, out: Path, graph: str, overrides: dict, extra: list[str],
                gt: Path | None = None, classes: str | None = None) -> dict:
    command = [*SALT, "label", str(bag), "--out", str(out), "--force", "--graph", graph, *extra]
    if overrides:
        params = out.with_suffix(".params.yaml")
        params.write_text(yaml.safe_dump({n: {"ros__parameters": v} for n, v in overrides.items()}))
        command += ["--params", str(params)]
    started = time.monotonic()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    stop, memory = threading.Event(), {}
    sampler = threading.Thread(target=peak_rss_of_tree, args=(process, stop, memory), daemon=True)
    sampler.start()
    _, stderr = process.communicate()
    wall = time.monotonic() - started
    stop.set()
    sampler.join()
    if process.returncode != 0:
        raise RuntimeError(f"salt label failed ({process.returncode}): {stderr[-2000:]}")
    scoring = ["--classes", classes] if classes else []
    subprocess.run([*SALT, "eval", "--run", str(out), "--gt", str(gt or bag), *scoring], check=True,
                   capture_output=True)
    scores = json.loads((out / "eval.json").read_text())["summary"]
    run = json.loads((out / "run.json").read_text())
    return {"scores": scores, "frames": run["frames_out"], "wall_s": wall, "graph_s": run["wall_s"],
            "stage_ms": run["stage_ms_median"], **memory}


def _f(value: float | None) -> str:
    """A score, or '-' where it is undefined (no thing class in a real scan's ground truth, ...)."""
    return "    -" if value is None else f"{value:5.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--seed", type=int, default=11, help="simulation seed (demo bags use others)")
    parser.add_argument("--density", type=float, default=1.0, help="salt sim --density (1 = full resolution)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=list(SCENARIOS))
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--work", type=Path, default=None, help="folder for bags and runs (default: a temp dir)")
    parser.add_argument("--json", type=Path, default=None, help="also write all results here")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-bench-"))
    results: dict[str, dict[str, dict]] = {}
    for scenario in args.scenarios:
        sim_args, label_args = SCENARIOS[scenario]
        gt, classes = None, None
        if scenario in REAL_SCANS:
            gt, classes = REAL_DATA / scenario, "semantic-kitti"
            bag = work / f"{scenario}.mcap"
            if not bag.exists():
                subprocess.run([*SALT, "convert-kitti", str(gt / "velodyne"), "--out", str(bag)], check=True,
                               capture_output=True)
        else:
            bag = work / f"{scenario}_{args.frames}_s{args.seed}.mcap"
        if not bag.exists():
            subprocess.run([*SALT, "sim", *sim_args, "--frames", str(args.frames), "--seed", str(args.seed),
                            "--density", str(args.density), "--out", str(bag)], check=True, capture_output=True)
        for variant in args.variants:
            graph, overrides, *options = VARIANTS[variant]
            result = run_variant(bag, work / f"{scenario}_{variant}", graph, overrides,
                                 [*label_args, *(options[0] if options else [])], gt, classes)
            results.setdefault(scenario, {})[variant] = result
            s = result["scores"]
            print(f"{scenario:7s} {variant:20s} PQ {s['PQ']:5.1f} RQ {s['RQ']:5.1f} SQ {s['SQ']:5.1f} "
                  f"PQ_th {_f(s['PQ_th'])} PQ_st {_f(s['PQ_st'])} mIoU {s['mIoU']:5.1f} LSTQ {_f(s['LSTQ'])} | "
                  f"to fix {s['points_to_fix']:4.1f} % clicks {s['clicks']:4d} split {s['things_split']:3d} | "
                  f"{result['frames'] / result['graph_s']:4.2f} fr/s (whole command {result['wall_s']:.1f} s), "
                  f"peak RSS {result.get('peak_rss_mb', 0):6.0f} MB "
                  f"(PSS {result.get('peak_pss_mb', 0):6.0f} MB)",
                  flush=True)
            if "rss_mb_by_tenth" in result:
                tenths = " ".join(map(str, result["rss_mb_by_tenth"]))
                print(f"        peak RSS up to each tenth of the run, MB: {tenths}", flush=True)
            if result.get("cpu_s"):
                cpu = result["cpu_s"]
                print(f"        CPU ms/frame per node (start-up included; {sum(cpu.values()):.1f} s in all, "
                      f"{sum(cpu.values()) / result['wall_s']:.2f} cores busy on average): " + ", ".join(
                          f"{k} {1e3 * v / max(result['frames'], 1):.0f}" for k, v in sorted(cpu.items(),
                                                                                        key=lambda kv: -kv[1])),
                      flush=True)
            print("        stage ms/frame (median): " + ", ".join(
                f"{k} {v:.0f}" for k, v in sorted(result["stage_ms"].items())), flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    print(f"bags and runs in {work}")


if __name__ == "__main__":
    main()
