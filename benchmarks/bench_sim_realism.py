"""How honest is the simulator? The easy and the realistic street side by side (issue 16 item 3).

Simulates ``urban`` (the easy street: classes kept apart) and ``urban_real`` (classes touch,
8-15 cm kerbs, overlapping road / parking / sidewalk / lawn intensities, per-beam sensor
calibration) with the same sensor, frames and seed, labels both with the graph (``salt
label``) and scores them (``salt eval``); optionally also real labelled scans (``--real``),
converted with ``salt convert-kitti`` and scored with the semantic-kitti classes. Prints PQ and
"points to fix" (% of the ground-truth-labelled points whose predicted segment's majority class
over the sequence is not their own) side by side.

    .venv/bin/python benchmarks/bench_sim_realism.py --frames 20 --seed 7
    .venv/bin/python benchmarks/bench_sim_realism.py --ground-method cmeans   # the paper's ground clustering
    .venv/bin/python benchmarks/bench_sim_realism.py --frames 20 --seed 7 \\
        --real ../shared/data/real-labelled/kitti-scan ../shared/data/real-labelled/rellis3d-offroad
    # label with another source tree's graph (e.g. `git archive HEAD src | tar -x -C /tmp/head`)
    .venv/bin/python benchmarks/bench_sim_realism.py --graph-src /tmp/head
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

SALT = [sys.executable, "-m", "salt_bringup.cli"]
SIM_SCENARIOS = ("urban", "urban_real")


def _run(command: list[str], env: dict | None = None) -> None:
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command[:4])} ... failed ({done.returncode}): {done.stderr[-2000:]}")


def points_to_fix(run: Path, gt: Path, classes: str) -> float:
    """% of evaluated points whose segment's sequence-majority class is not theirs (for an eval
    without the ``points_to_fix`` summary key)."""
    from salt_eval.classes import get_class_map
    from salt_eval.io import load
    from salt_eval.semantic import oracle_point_classes

    data = load(run, gt)
    class_map = get_class_map(classes)
    gt_class = class_map.map_raw(data.gt_label & 0xFFFF).astype(np.int64)
    predicted = oracle_point_classes(data.pred_segment, gt_class, class_map.n_classes)
    evaluated = gt_class > 0
    return float(100.0 * (predicted != gt_class)[evaluated].mean())


def label_and_score(bag: Path, gt: Path, run: Path, classes: str, label_env: dict | None,
                    params: Path | None = None) -> dict:
    started = time.monotonic()
    _run([*SALT, "label", str(bag), "--out", str(run), "--force", *(["--params", str(params)] if params else [])],
         label_env)
    label_s = time.monotonic() - started
    _run([*SALT, "eval", "--run", str(run), "--gt", str(gt), "--classes", classes])
    result = json.loads((run / "eval.json").read_text())
    summary, info = result["summary"], result["info"]
    to_fix = summary.get("points_to_fix")
    if to_fix is None:
        to_fix = points_to_fix(run, gt, classes)
    return {"PQ": summary["PQ"], "PQ_th": summary.get("PQ_th"), "PQ_st": summary.get("PQ_st"),
            "mIoU": summary["mIoU"], "points_to_fix": to_fix,
            "to_fix_in_ground": info.get("points_to_fix_in_ground_pct"),
            "to_fix_in_objects": info.get("points_to_fix_in_objects_pct"),
            "frames": info["frames"], "points": info["evaluated_points"], "label_s": label_s}


def _label_env(graph_src: Path | None) -> dict | None:
    """Environment for ``salt label``: the graph packages of ``graph_src`` first on the path."""
    if graph_src is None:
        return None
    src = graph_src / "src" if (graph_src / "src").is_dir() else graph_src
    packages = [str(p) for p in sorted(src.glob("salt_*")) if p.is_dir() and p.name not in ("salt_msgs", "salt_sim")]
    if not packages:
        raise SystemExit(f"{graph_src}: no salt_* packages")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*packages, *filter(None, [env.get("PYTHONPATH")])])
    return env


def _f(value: float | None) -> str:
    return "    -" if value is None else f"{value:5.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=20, help="frames per simulated bag (default 20)")
    parser.add_argument("--seed", type=int, default=7, help="simulation seed (default 7)")
    parser.add_argument("--lidar", default="hdl64", help="salt sim --lidar (default hdl64, as the KITTI scans)")
    parser.add_argument("--scenarios", nargs="+", default=list(SIM_SCENARIOS), choices=list(SIM_SCENARIOS))
    parser.add_argument("--real", nargs="*", type=Path, default=[],
                        help="real labelled SemanticKITTI-style folders (velodyne/, labels/) to score alongside")
    parser.add_argument("--ground-method", choices=("cmeans", "regions"), default=None,
                        help="ground_cluster method for salt label (default: the graph's own)")
    parser.add_argument("--params", type=Path, default=None, help="salt label --params YAML")
    parser.add_argument("--graph-src", type=Path, default=None,
                        help="label with the salt_* packages of this source tree (default: the installed ones)")
    parser.add_argument("--work", type=Path, default=None, help="folder for bags and runs (default: a temp dir)")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-realism-"))
    work.mkdir(parents=True, exist_ok=True)
    env = _label_env(args.graph_src)
    params = args.params
    if args.ground_method:
        if params is not None:
            raise SystemExit("give --params or --ground-method, not both")
        params = work / f"ground_{args.ground_method}.params.yaml"
        params.write_text(f"ground_cluster:\n  ros__parameters:\n    method: {args.ground_method}\n")
    rows: dict[str, dict] = {}
    for scenario in args.scenarios:
        bag = work / f"{scenario}_{args.lidar}_{args.frames}f_s{args.seed}.mcap"
        _run([*SALT, "sim", "--scenario", scenario, "--lidar", args.lidar, "--frames", str(args.frames),
              "--seed", str(args.seed), "--out", str(bag), "--force", "--quiet"])
        rows[scenario] = label_and_score(bag, bag, work / f"run_{scenario}", "salt", env, params)
        print(f"{scenario}: PQ {rows[scenario]['PQ']:.1f}, points to fix {rows[scenario]['points_to_fix']:.1f} %",
              file=sys.stderr, flush=True)
    for folder in args.real:
        name = f"real:{folder.name}"
        bag = work / f"real_{folder.name}.mcap"
        if not bag.exists():
            _run([*SALT, "convert-kitti", str(folder / "velodyne"), "--out", str(bag)])
        rows[name] = label_and_score(bag, folder, work / f"run_real_{folder.name}", "semantic-kitti", env, params)
        print(f"{name}: PQ {rows[name]['PQ']:.1f}, points to fix {rows[name]['points_to_fix']:.1f} %",
              file=sys.stderr, flush=True)

    print(f"\n{args.lidar}, {args.frames} frames, seed {args.seed}"
          f"{'' if args.graph_src is None else f', graph from {args.graph_src}'}"
          f"{'' if params is None else f', salt label --params {params}'}")
    print(f"{'scene':28s} {'PQ':>5s} {'PQ_th':>5s} {'PQ_st':>5s} {'mIoU':>5s} | {'to fix %':>8s} "
          f"{'ground':>6s} {'objects':>7s} | {'frames':>6s} {'points':>10s} {'label s':>7s}")
    for name, r in rows.items():
        print(f"{name:28s} {_f(r['PQ'])} {_f(r['PQ_th'])} {_f(r['PQ_st'])} {_f(r['mIoU'])} | "
              f"{r['points_to_fix']:8.1f} {_f(r['to_fix_in_ground']):>6s} {_f(r['to_fix_in_objects']):>7s} | "
              f"{r['frames']:6d} {r['points']:10,d} {r['label_s']:7.1f}")
    if "urban" in rows and "urban_real" in rows:
        gap = rows["urban_real"]["points_to_fix"] - rows["urban"]["points_to_fix"]
        print(f"urban_real - urban: points to fix {gap:+.1f} points, PQ "
              f"{rows['urban_real']['PQ'] - rows['urban']['PQ']:+.1f}")
    if args.json:
        args.json.write_text(json.dumps({"frames": args.frames, "seed": args.seed, "lidar": args.lidar,
                                         "params": None if params is None else params.read_text(),
                                         "results": rows}, indent=2))
    print(f"bags and runs in {work}")


if __name__ == "__main__":
    main()
