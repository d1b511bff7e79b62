"""Timing of the zero-shot segmentation core per stage on the synthetic street (~115k voxels at 0.2 m).

Not a test (no timed asserts). Run: .venv/bin/python test/segmentation/bench_segmentation.py [--cameras 8]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[2]
for _pkg in ("salt_alignment", "salt_segmentation"):
    sys.path.insert(0, str(_ROOT / "src" / _pkg))

from salt_alignment.render import render_voxels  # noqa: E402
from salt_alignment.rig import PseudoCameraRig, RigGeometry, ground_frame  # noqa: E402

sys.path.insert(0, str(_ROOT / "test" / "alignment"))  # the synthetic street: a test fixture
from alignment_synthetic import make_street_scene  # noqa: E402

from salt_segmentation.label_space import IdAllocator  # noqa: E402
from salt_segmentation.prompts import (  # noqa: E402
    CameraView,
    PromptConfig,
    make_keyframe_prompts,
    project_prompts,
    prompts_in_frame,
)
from salt_segmentation.segmenter_base import SegmenterFrame  # noqa: E402
from salt_segmentation.superframe_fusion import FusionConfig, segment_superframe  # noqa: E402
from salt_segmentation.temporal_fusion import TemporalFusion  # noqa: E402
from salt_segmentation.watershed import WatershedSegmenter  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cameras", type=int, default=8)
    parser.add_argument("--frames", type=int, default=3)
    args = parser.parse_args(argv)
    scene = make_street_scene()
    n = len(scene.centres)
    counts = np.full(n, 5)
    rig = PseudoCameraRig.build(RigGeometry(n_cameras=args.cameras), t=6.0, alpha=np.deg2rad(20.0))
    cameras = rig.cameras(ground_frame(np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), 0.0), 6.0, np.deg2rad(20.0))
    grey = np.repeat((scene.intensity * 255).astype(np.uint8)[:, None], 3, axis=1)
    timings: dict[str, list[float]] = {}

    def timed(name: str, fn, *a, **k):
        start = time.perf_counter()
        out = fn(*a, **k)
        timings.setdefault(name, []).append((time.perf_counter() - start) * 1e3)
        return out

    prompts = timed("prompts (keyframe, bi-level DBSCAN)", make_keyframe_prompts, 0, scene.centres, IdAllocator(),
                    PromptConfig(), counts)
    fusion = TemporalFusion(FusionConfig(window_frames=1))
    segmenter = WatershedSegmenter()
    for t in range(args.frames):
        shifted = scene.shifted(0.5 * t)
        pose = np.eye(4)
        pose[0, 3] = 0.5 * t
        renders = [render_voxels(shifted.centres, scene.voxel_size, cam, grey) for cam in cameras]
        camera_masks = []
        for cam, r in zip(cameras, renders, strict=True):
            fp = timed("project prompts (per camera)", project_prompts, prompts, np.eye(4), pose,
                       CameraView(cam.k, cam.pose, r.depth))
            masks = timed("watershed (per camera)", segmenter.segment_frame,
                          SegmenterFrame(r.rgb, r.depth, r.voxel_index), fp)
            camera_masks.append((masks, r.voxel_index))
        seg = timed("Algorithm 2 (per superframe)", segment_superframe, shifted.centres, scene.voxel_size,
                    camera_masks, prompts_in_frame([(prompts, np.eye(4))], pose))
        timed("4D NMS + smoothing (per superframe)", fusion.push, t, seg, shifted.centres, pose, scene.voxel_size)
    print(f"{n} voxels, {len(prompts)} objects, {args.cameras} cameras 640x480, {args.frames} frames")
    for name, values in timings.items():
        print(f"  {name:40s} median {np.median(values):8.1f} ms  (n={len(values)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
