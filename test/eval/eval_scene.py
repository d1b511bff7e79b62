"""A sequence built from point blocks, for the salt_eval metric tests."""

from __future__ import annotations

import numpy as np

from salt_eval.metrics import evaluate_sequence


class Scene:
    """A sequence built from point blocks: (frame, raw class, instance, predicted id, n)."""

    def __init__(self) -> None:
        self.blocks: list[tuple[int, int, int, int, int]] = []

    def add(self, frame: int, raw_class: int, instance: int, pred: int, n: int) -> Scene:
        self.blocks.append((frame, raw_class, instance, pred, n))
        return self

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        frame = np.concatenate([np.full(n, f) for f, _, _, _, n in self.blocks])
        gt = np.concatenate([np.full(n, c | (i << 16), np.uint32) for _, c, i, _, n in self.blocks])
        pred = np.concatenate([np.full(n, p, np.uint32) for _, _, _, p, n in self.blocks])
        return frame, gt, pred

    def evaluate(self, **kwargs):
        return evaluate_sequence(*self.arrays(), **kwargs)


def row(result, name: str) -> dict:
    return next(r for r in result.per_class if r["class"] == name)
