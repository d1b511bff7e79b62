"""Renders/s of the voxel hull renderer next to a plain point splat, with the hole fraction of each.

    PYTHONPATH=src/salt_common:src/salt_alignment .venv/bin/python benchmarks/bench_render.py

A synthetic ~100k-voxel street superframe (salt_alignment.synthetic) rendered at 640x480 by the
default rig's cameras. Hole fraction: empty pixels inside the morphological closing (7x7) of the
filled mask, i.e. gaps within surfaces, not the open background. Figures are medians over the runs
(wall clock) plus the best run; the machine is shared, so run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("salt_common", "salt_alignment"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

from salt_alignment.render import hole_fraction, render_points, render_voxels  # noqa: E402
from salt_alignment.rig import PseudoCameraRig, ground_frame  # noqa: E402
from salt_alignment.synthetic import make_street_scene  # noqa: E402


def timed(fn, repeats: int) -> tuple[list[float], object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return times, result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--voxel-size", type=float, default=0.2)
    parser.add_argument("--cameras", type=int, default=1, help="rig cameras to render (primary first)")
    parser.add_argument("--save-png", type=Path, default=None, help="folder for example images")
    args = parser.parse_args(argv)

    scene = make_street_scene(voxel_size=args.voxel_size)
    rig = PseudoCameraRig.build()
    cameras = rig.cameras(ground_frame([1, 0, 0], [0, 0, 1], 0.0), 6.0, np.deg2rad(20.0))[: args.cameras]
    colours = (np.repeat(scene.intensity[:, None], 3, axis=1) * 255).astype(np.uint8)
    print(f"superframe: {len(scene.centres)} voxels of {args.voxel_size} m, image 640x480, "
          f"{args.repeats} runs per camera")
    variants = {
        "voxel hull (default)": lambda cam: render_voxels(scene.centres, scene.voxel_size, cam, colours),
        "voxel hull, no occlusion cull": lambda cam: render_voxels(
            scene.centres, scene.voxel_size, cam, colours, occlusion_cull=False),
        "voxel hull, pure (rect_max_px=0)": lambda cam: render_voxels(
            scene.centres, scene.voxel_size, cam, colours, rect_max_px=0),
        "point splat (centres, 1 px)": lambda cam: render_points(scene.centres, cam, colours),
        "point splat (centres, 3x3 px)": lambda cam: render_points(scene.centres, cam, colours, radius_px=1),
    }
    print(f"{'renderer':36s} {'median/s':>9s} {'best/s':>8s} {'holes':>7s} {'filled':>7s} {'visible':>8s}")
    for name, fn in variants.items():
        all_times, holes, filled, visible = [], [], [], []
        for i, cam in enumerate(cameras):
            fn(cam)  # warm-up
            times, res = timed(lambda cam=cam, fn=fn: fn(cam), args.repeats)
            all_times += times
            holes.append(hole_fraction(res.filled))
            filled.append(float(res.filled.mean()))
            visible.append(res.visible_count())
            if args.save_png is not None:
                import cv2

                args.save_png.mkdir(parents=True, exist_ok=True)
                tag = name.split(" (")[0].replace(" ", "_").replace(",", "")
                cv2.imwrite(str(args.save_png / f"{tag}_cam{i}.png"), res.rgb[..., ::-1])
        print(f"{name:36s} {1 / statistics.median(all_times):9.1f} {1 / min(all_times):8.1f} "
              f"{np.mean(holes):7.3f} {np.mean(filled):7.3f} {np.mean(visible):8.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
