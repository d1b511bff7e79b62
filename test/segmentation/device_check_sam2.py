"""Device check for the SAM2 backend (not a test): the video path on CUDA with bf16 autocast, a randomly
initialised model (no weights ship here) or a real checkpoint when given. Prints per-frame time and peak
GPU memory; exits non-zero when masks come back with the wrong shape or ids.

    .venv/bin/python test/segmentation/device_check_sam2.py --device cuda --frames 16 [--checkpoint X.pt]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src" / "salt_segmentation"))

from salt_segmentation.prompts import FramePrompt
from salt_segmentation.sam2_backend import Sam2Config, Sam2Segmenter
from salt_segmentation.segmenter_base import SegmenterFrame


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--objects", type=int, default=8)
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--config", default="configs/sam2.1/sam2.1_hiera_t.yaml")
    parser.add_argument("--image-size", type=int, default=0, help="0 = the model's")
    parser.add_argument("--chunk", type=int, default=0)
    parser.add_argument("--reverse", action="store_true")
    args = parser.parse_args(argv)
    import torch

    h, w = 480, 640
    rng = np.random.default_rng(0)
    frames = [SegmenterFrame(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), np.ones((h, w), np.float32))
              for _ in range(args.frames)]
    ids = list(range(1000, 1000 + args.objects))
    prompts = [[FramePrompt(i, np.array([[40 + 60 * k, 200]]), np.array([[20 + 60 * k, 400]])) for k, i in
                enumerate(ids)] if f % 4 == 0 else [] for f in range(args.frames)]
    config = Sam2Config(checkpoint=args.checkpoint or "", allow_random_weights=args.checkpoint is None,
                        device=args.device, model_config=args.config, image_size_px=args.image_size,
                        chunk_frames=args.chunk, reverse=args.reverse,
                        mask_threshold=-1e9 if args.checkpoint is None else 0.0, offload_video_to_cpu=True)
    started = time.perf_counter()
    segmenter = Sam2Segmenter(config)
    built = time.perf_counter() - started
    started = time.perf_counter()
    out = segmenter.segment(frames, prompts)
    elapsed = time.perf_counter() - started
    peak = torch.cuda.max_memory_allocated() / 2**30 if args.device.startswith("cuda") else float("nan")
    ok = len(out) == args.frames and all(m.shape == (h, w) and m.dtype == bool for f in out for m in f.values())
    if args.checkpoint is None:
        ok = ok and all(set(f) == set(ids) for f in out)
    print(f"device {args.device}: build {built:.1f} s, {elapsed / args.frames * 1e3:.0f} ms/frame for {args.objects} "
          f"objects, peak GPU {peak:.2f} GiB, masks ok: {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
