"""Renders/s of the voxel hull renderer next to a plain point splat, with the hole fraction of each.

    PYTHONPATH=src/salt_common:src/salt_alignment .venv/bin/python benchmarks/bench_render.py

A synthetic ~100k-voxel street superframe (test/alignment/alignment_synthetic.py) rendered at 640x480 by the
default rig's cameras, with the compiled (numba, default) and the numpy reference backends. Hole
fraction: empty pixels inside the morphological closing (7x7) of the filled mask, i.e. gaps within
surfaces, not the open background. Columns: renders/s from the median and the best wall-clock run,
median process CPU ms per render and the rate it implies (robust to other load on a shared machine),
hole fraction, filled fraction, distinct visible voxels. The numba rows also give the speed-up over
the numpy row of the same options (CPU time), and the first line the cold start of the kernels.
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

sys.path.insert(0, str(ROOT / "test" / "alignment"))  # the synthetic street: a test fixture
from alignment_synthetic import make_street_scene  # noqa: E402


def timed(fn, repeats: int) -> tuple[list[float], list[float], object]:
    """Wall-clock and process CPU seconds per call (CPU time is less disturbed by other processes
    on a shared machine; the renderers are single-threaded numpy)."""
    wall, cpu, result = [], [], None
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return wall, cpu, result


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
    # First call in this process: numba import + kernel compile, or load from its cache (cache=True).
    start = time.perf_counter()
    render_voxels(scene.centres, scene.voxel_size, cameras[0], colours)
    print(f"numba first call (import + compile or cache load): {time.perf_counter() - start:.2f} s")

    def hull(backend: str, **opts):
        return lambda cam: render_voxels(scene.centres, scene.voxel_size, cam, colours, backend=backend, **opts)

    hull_options = {"": {}, ", no occlusion cull": {"occlusion_cull": False},
                    ", pure (rect_max_px=0)": {"rect_max_px": 0}}
    variants = {}
    for label, opts in hull_options.items():
        variants[f"voxel hull numba{label}"] = hull("numba", **opts)
        variants[f"voxel hull numpy{label}"] = hull("numpy", **opts)
    variants["point splat (centres, 1 px)"] = lambda cam: render_points(scene.centres, cam, colours)
    variants["point splat (centres, 3x3 px)"] = lambda cam: render_points(scene.centres, cam, colours, radius_px=1)
    print(f"{'renderer':40s} {'wall med/s':>10s} {'best/s':>7s} {'cpu ms':>7s} {'cpu/s':>6s} "
          f"{'holes':>6s} {'filled':>6s} {'visible':>7s} {'x numpy':>7s}")
    cpu_of: dict[str, float] = {}
    # numpy rows first so each numba row can print its speed-up; printed in the table's order.
    order = sorted(variants, key=lambda name: "numba" in name)
    rows: dict[str, str] = {}
    for name in order:
        fn = variants[name]
        all_times, all_cpu, holes, filled, visible = [], [], [], [], []
        for i, cam in enumerate(cameras):
            fn(cam)  # warm-up
            times, cpu, res = timed(lambda cam=cam, fn=fn: fn(cam), args.repeats)
            all_times += times
            all_cpu += cpu
            holes.append(hole_fraction(res.filled))
            filled.append(float(res.filled.mean()))
            visible.append(res.visible_count())
            if args.save_png is not None:
                import cv2

                args.save_png.mkdir(parents=True, exist_ok=True)
                tag = name.split(" (")[0].replace(" ", "_").replace(",", "")
                cv2.imwrite(str(args.save_png / f"{tag}_cam{i}.png"), res.rgb[..., ::-1])
        cpu_ms = 1e3 * statistics.median(all_cpu)
        cpu_of[name] = cpu_ms
        reference = cpu_of.get(name.replace("numba", "numpy")) if "numba" in name else None
        ratio = f"{reference / cpu_ms:7.2f}" if reference else f"{'':7s}"
        rows[name] = (f"{name:40s} {1 / statistics.median(all_times):10.1f} {1 / min(all_times):7.1f} "
                      f"{cpu_ms:7.1f} {1e3 / cpu_ms:6.1f} {np.mean(holes):6.3f} {np.mean(filled):6.3f} "
                      f"{np.mean(visible):7.0f} {ratio}")
    for name in variants:
        print(rows[name])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
