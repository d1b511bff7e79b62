"""Quality of the zero-shot core against the baseline on a simulated sequence (not a test; offline, no ROS).

Ground-truth poses, no odometry; the rig is fixed (no Eq. t / Eq. r optimisation). Run:
    .venv/bin/python test/segmentation/quality_sim.py --scenario urban --lidar hdl64 --frames 40 --seed 7
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[2]
for _pkg in sorted((_ROOT / "src").iterdir()):
    if (_pkg / _pkg.name).is_dir():
        sys.path.insert(0, str(_pkg))

from salt_bringup.composed import label_frames  # noqa: E402
from salt_eval.metrics import evaluate_sequence  # noqa: E402
from salt_ground.ground_split import GroundSplitConfig  # noqa: E402
from salt_segmentation.baseline import BaselineConfig, label_scan  # noqa: E402
from salt_segmentation.superframe_fusion import ABLATIONS  # noqa: E402
from salt_sim.bag_output import merged_scan  # noqa: E402
from salt_sim.simulate import simulate  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default="urban")
    parser.add_argument("--lidar", default="hdl64")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--density", type=float, default=0.2)
    parser.add_argument("--cameras", type=int, default=8)
    parser.add_argument("--variants", default="baseline,salt", help="baseline,salt,3d_nms_only,"
                        "4d_nms_without_smoothing,no_4d_nms,bev,origin,no_leftovers,box_smoothing_only")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    frames = [(f.index, *merged_scan(f), f.pose) for f in simulate(args.scenario, args.lidar, args.frames, args.seed,
                                                                     density=args.density)]
    print(f"simulated {len(frames)} frames of {args.scenario}/{args.lidar} in {time.perf_counter() - started:.1f} s, "
          f"~{np.mean([len(f[1]) for f in frames]):.0f} points/frame")
    frame_of = np.concatenate([np.full(len(f[1]), f[0]) for f in frames])
    gt = np.concatenate([f[2] for f in frames])
    rows = []
    for variant in args.variants.split(","):
        started = time.perf_counter()
        if variant == "baseline":
            config = BaselineConfig(ground=GroundSplitConfig(sensor_height_m=0.0))
            pred = np.concatenate([label_scan(f[1][:, :3], config) for f in frames])
        else:
            # the graph's stages after the odometry (ground-truth poses), salt.yaml's parameters and these
            segmentation: dict = {}
            camera: dict = {"cameras": args.cameras, "optimise": False}  # a fixed rig, as before
            if variant in ("3d_nms_only", "4d_nms_without_smoothing", "no_4d_nms"):
                segmentation["fusion"] = dict(ABLATIONS[variant])
            elif variant in ("bev", "origin"):
                camera["view"] = variant
            elif variant == "no_leftovers":
                segmentation["leftover_clusters"] = False
            elif variant == "box_smoothing_only":  # the paper's smoothing rule alone
                segmentation["fusion"] = {"overlap_fraction": 0.0}
            elif variant.startswith("overlap"):  # e.g. overlap70: overlap smoothing at 0.7
                segmentation["fusion"] = {"overlap_fraction": int(variant[len("overlap"):]) / 100.0}
            overrides = {"segmentation": segmentation, "pseudo_camera": camera,
                         "ground_split": {"sensor_height_m": 0.0}}
            if args.scenario == "indoor":  # the sim's hall: base_link on the floor, 3 m ceiling
                overrides["ground_split"].update(indoor=True, ceiling_height_m=3.0, flat_band_m=0.0)
            labelled = label_frames(((i, xyzi[:, :3], xyzi[:, 3], pose) for i, xyzi, _, pose in frames), overrides)
            assert [lf.frame_index for lf in labelled] == [f[0] for f in frames]
            pred = np.concatenate([lf.labels for lf in labelled])
            assert (pred != 0).all(), "every point must be labelled"
        elapsed = time.perf_counter() - started
        summary = evaluate_sequence(frame_of, gt, pred).summary
        rows.append((variant, summary, elapsed))
        print(f"{variant:26s} PQ {summary['PQ']:5.1f}  RQ {summary['RQ']:5.1f}  SQ {summary['SQ']:5.1f}  "
              f"mIoU {summary['mIoU']:5.1f}  LSTQ {summary['LSTQ']:5.1f}  S_assoc {summary['S_assoc']:5.1f}  "
              f"{1e3 * elapsed / len(frames):7.0f} ms/frame", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
