"""Integer keys compacted and counted without a per-point Python loop (pure numpy).

The metrics (:mod:`salt_eval.metrics`) turn every segment, track and pair into a combined
integer key; :func:`compact` numbers the distinct keys, :func:`pair_counts` counts pairs.
"""

from __future__ import annotations

import numpy as np

__all__ = ["as_int64", "compact", "pair_counts"]


def as_int64(values: np.ndarray) -> np.ndarray:
    return np.asarray(values).astype(np.int64, copy=False)


def _dense_limit(n_values: int) -> int:
    """Largest value span that is compacted with a lookup table instead of a sort."""
    return min(max(4 * n_values, 1 << 20), 1 << 24)


def compact(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sorted unique values, index of every value in them)``, like ``np.unique(...,
    return_inverse=True)`` but O(n) through a lookup table when the value span is small;
    otherwise a hash-based ``np.unique`` plus ``searchsorted``."""
    values = as_int64(values)
    if values.size == 0:
        return values[:0], np.zeros(0, dtype=np.int64)
    low = int(values.min())
    span = int(values.max()) - low + 1
    if span <= _dense_limit(values.size):
        shifted = values - low
        present = np.bincount(shifted, minlength=span) > 0
        table = np.cumsum(present) - 1
        return np.flatnonzero(present) + low, table[shifted]
    uniques = np.unique(values)
    return uniques, np.searchsorted(uniques, values)


def pair_counts(a: np.ndarray, b: np.ndarray, n_b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct pairs ``(a, b)`` of non-negative indices and how often each occurs.

    ``bincount`` over ``a * n_b + b``, in blocks of ``a`` when that span is large (a few
    passes over the keys cost less than a sort); a sort (``np.unique``) only for huge spans.
    """
    keys = as_int64(a) * np.int64(n_b) + as_int64(b)
    if keys.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy(), empty.copy()
    span = int(keys.max()) + 1
    limit = _dense_limit(keys.size)
    n_blocks = -(-span // limit)
    if n_blocks > 16:
        pairs, counts = np.unique(keys, return_counts=True)
        return pairs // n_b, pairs % n_b, counts.astype(np.int64)
    block = -(-span // n_blocks)
    pair_parts, count_parts = [], []
    for start in range(0, span, block):
        chunk = keys if n_blocks == 1 else keys[(keys >= start) & (keys < start + block)] - start
        counts = np.bincount(chunk, minlength=min(block, span - start))
        nonzero = np.flatnonzero(counts)
        pair_parts.append(nonzero + start)
        count_parts.append(counts[nonzero])
    pairs = np.concatenate(pair_parts)
    return pairs // n_b, pairs % n_b, np.concatenate(count_parts).astype(np.int64)
