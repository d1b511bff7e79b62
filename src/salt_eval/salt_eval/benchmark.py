"""Timing of :func:`salt_eval.metrics.evaluate_sequence` on a synthetic sequence.

``python -m salt_eval.benchmark [--frames 100] [--points 120000]`` prints seconds per
sequence. A benchmark, not a test: the numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from salt_eval.metrics import evaluate_sequence

CLASSES = np.array([0, 10, 30, 40, 48, 50, 70, 72])
THINGS = np.array([10, 30])


def synthetic_sequence(frames: int, points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frame, gt_label, pred_segment): random classes/instances, a prediction with 10 % noise ids."""
    rng = np.random.default_rng(seed)
    n = frames * points
    frame = np.repeat(np.arange(frames), points)
    raw = rng.choice(CLASSES, size=n)
    instance = np.where(np.isin(raw, THINGS), rng.integers(1, 40, n), 0)
    gt = (raw | (instance << 16)).astype(np.uint32)
    pred = (instance * 100 + raw).astype(np.uint32)
    noisy = rng.random(n) < 0.1
    pred[noisy] = rng.integers(0, 20000, int(noisy.sum()))
    return frame, gt, pred


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m salt_eval.benchmark", description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--points", type=int, default=120_000, help="points per frame")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)
    data = synthetic_sequence(args.frames, args.points)
    times = []
    for _ in range(args.repeat):
        started = time.perf_counter()
        result = evaluate_sequence(*data)
        times.append(time.perf_counter() - started)
    print(f"{args.frames} frames x {args.points:,} points: best {min(times):.2f} s "
          f"({args.frames * args.points / min(times) / 1e6:.1f} M points/s); PQ {result.summary['PQ']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
