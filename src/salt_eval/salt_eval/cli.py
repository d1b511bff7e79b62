"""``salt eval --run RUN_DIR --gt GT.mcap|GT_KITTI_SEQ_DIR [--json OUT.json]``.

Scores a ``salt label`` run's presegmentation with the zero-shot protocol of the SALT paper
(semantic oracle + stuff merging, semantic-kitti-api matching, LSTQ); see
:mod:`salt_eval.metrics` for the formulas. Prints a table and writes JSON (default
``RUN_DIR/eval.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from salt_common.wire import OBJECT_ID_BASE  # ground ids below, objects from here (salt_msgs/PointLabels)
from salt_eval.classes import CLASS_MAPS, DEFAULT_CLASS_MAP
from salt_eval.io import EvalInputError, load
from salt_eval.metrics import evaluate_sequence
from salt_eval.result import format_result


def build_parser(prog: str = "salt eval") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[1].replace("\n", " "))
    parser.add_argument("--run", required=True, type=Path, help="output folder of `salt label` (RUN_DIR)")
    parser.add_argument("--gt", required=True, type=Path,
                        help="ground truth: the simulated bag (.mcap/.db3/rosbag2 folder, /gt/<name>/labels) "
                             "or a SemanticKITTI sequence folder with labels/")
    parser.add_argument("--json", type=Path, default=None, help="JSON output (default RUN_DIR/eval.json)")
    add_protocol_arguments(parser)
    return parser


def add_protocol_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``salt eval`` and ``salt report``."""
    parser.add_argument("--classes", choices=sorted(CLASS_MAPS), default=DEFAULT_CLASS_MAP,
                        help="class map: 'salt' keeps other-structure/other-object, "
                             "'semantic-kitti' ignores them like the benchmark (default %(default)s)")
    parser.add_argument("--min-points", type=int, default=50,
                        help="segments under this many points are neither FP nor FN (default %(default)s)")
    parser.add_argument("--pred-folder", default="presegments", choices=("presegments", "labels"),
                        help="SemanticKITTI input only: which run folder holds the predictions")
    parser.add_argument("--missing", default="unlabelled", choices=("unlabelled", "skip"),
                        help="ground-truth clouds/frames the run did not label: count their points as "
                             "unlabelled (default) or leave them out")


def evaluate_run(run_dir: Path, gt: Path, classes: str = DEFAULT_CLASS_MAP, min_points: int = 50,
                 pred_folder: str = "presegments", with_points: bool = False,
                 missing: str = "unlabelled") -> tuple[dict[str, Any], Any]:
    """(result dict as written to eval.json, loaded SequenceData)."""
    started = time.perf_counter()
    data = load(run_dir, gt, with_points=with_points, pred_folder=pred_folder, missing=missing)
    loaded = time.perf_counter()
    result = evaluate_sequence(data.frame, data.gt_label, data.pred_segment, class_map=classes,
                               min_points=min_points, pred_is_ground=data.pred_segment < OBJECT_ID_BASE).to_dict()
    result["info"].update({
        "ground_segment_ids": f"1..{OBJECT_ID_BASE - 1}",
        "run": str(run_dir), "ground_truth": str(gt), "source": data.source,
        "load_s": round(loaded - started, 3), "metrics_s": round(time.perf_counter() - loaded, 3),
    })
    result["warnings"] = list(data.warnings)
    return result, data


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.min_points < 1:
        print("salt eval: --min-points must be >= 1", file=sys.stderr)
        return 2
    try:
        result, _ = evaluate_run(args.run, args.gt, args.classes, args.min_points, args.pred_folder,
                                 missing=args.missing)
    except (EvalInputError, FileNotFoundError) as error:
        print(f"salt eval: {error}", file=sys.stderr)
        return 1
    out = args.json or args.run / "eval.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(out)
    lines = [f"salt eval: {result['info']['source']}"]
    lines += [f"warning: {warning}" for warning in result["warnings"]]
    lines += [format_result(result), f"wrote {out}"]
    try:
        print("\n".join(lines), flush=True)
    except BrokenPipeError:  # piped into head: the JSON is written, the rest of the table is not wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
