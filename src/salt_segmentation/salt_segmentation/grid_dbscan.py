"""DBSCAN on a uniform grid of cells of size eps, compiled with numba (pure core).

Prompts cluster every keyframe's voxels twice (eps 0.6 m and 1.2 m); scikit-learn's DBSCAN first
materialises every point's neighbourhood (~100 neighbours per voxel at 1.2 m on 0.2 m voxels) and
took ~0.3-0.7 s per call on 30k voxels here, a stall of the segmentation stage at each keyframe.
Here the points are sorted by cell, and a point's neighbours are searched in the 27 cells around
it (a neighbour within eps is at most one cell away; the 27 ranges are looked up once per occupied
cell), twice: once to weigh them (core points; the scan stops when the weight reaches min_samples)
and once when a core point is expanded. No neighbourhood is stored, so memory stays O(points).

The result is a DBSCAN clustering with scikit-learn's conventions: a point is core when the total
weight of the points within eps (itself included, distance <= eps) reaches ``min_samples``;
clusters are numbered in the order of their first core point; noise is -1. Core points and noise
are exactly scikit-learn's; a border point reachable from two clusters may join the other one
(DBSCAN leaves that choice to the visiting order).
"""

from __future__ import annotations

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a pinned dependency; keep the module importable
    njit = None

_jit = njit(cache=True, nogil=True) if njit is not None else (lambda f: f)

NOISE = -1


def _cell_keys(points: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cell coordinates (N, 3) int64 shifted to start at 1, packed key per point, dims (3,))."""
    cells = np.floor(points / eps).astype(np.int64)
    cells -= cells.min(axis=0) - 1  # >= 1, so the neighbour cell c - 1 is still >= 0
    dims = cells.max(axis=0) + 2
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    return cells, keys, dims


@_jit
def _cell_range(sorted_keys: np.ndarray, key: int) -> tuple[int, int]:
    """[start, stop) of the points of cell ``key`` in the sorted keys (two binary searches)."""
    lo, hi = 0, sorted_keys.size
    while lo < hi:  # first index with sorted_keys >= key
        mid = (lo + hi) >> 1
        if sorted_keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    start = lo
    hi = sorted_keys.size
    while lo < hi:  # first index with sorted_keys > key
        mid = (lo + hi) >> 1
        if sorted_keys[mid] <= key:
            lo = mid + 1
        else:
            hi = mid
    return start, lo


@_jit
def _cell_table(cells: np.ndarray, dims: np.ndarray, order: np.ndarray, sorted_keys: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 27 neighbour cells of every occupied cell as [start, stop) ranges of the sorted points, in the
    (dx, dy, dz) loop order: (starts (C, 27), stops (C, 27), occupied cell of each point (N,)). Points of
    one cell share the ranges, so the binary searches run once per cell instead of once per point."""
    n = sorted_keys.size
    n_cells = 0
    for s in range(n):
        if s == 0 or sorted_keys[s] != sorted_keys[s - 1]:
            n_cells += 1
    starts = np.empty((n_cells, 27), dtype=np.int64)
    stops = np.empty((n_cells, 27), dtype=np.int64)
    point_cell = np.empty(n, dtype=np.int64)
    c = -1
    for s in range(n):
        i = order[s]
        if s == 0 or sorted_keys[s] != sorted_keys[s - 1]:
            c += 1
            k = 0
            for dx in range(-1, 2):
                for dy in range(-1, 2):
                    for dz in range(-1, 2):
                        key = ((cells[i, 0] + dx) * dims[1] + cells[i, 1] + dy) * dims[2] + cells[i, 2] + dz
                        starts[c, k], stops[c, k] = _cell_range(sorted_keys, key)
                        k += 1
        point_cell[i] = c
    return starts, stops, point_cell


@_jit
def _within(points: np.ndarray, i: int, j: int, eps2: float) -> bool:
    d0 = points[i, 0] - points[j, 0]
    d1 = points[i, 1] - points[j, 1]
    d2 = points[i, 2] - points[j, 2]
    return d0 * d0 + d1 * d1 + d2 * d2 <= eps2


@_jit
def _core_points(points: np.ndarray, order: np.ndarray, starts: np.ndarray, stops: np.ndarray,
                 point_cell: np.ndarray, weights: np.ndarray, eps2: float, min_samples: float) -> np.ndarray:
    """Whether the total weight of the points within eps of each point (itself included) reaches
    ``min_samples``. Weights are >= 0, so the partial sums only grow: the scan of a point stops as soon as
    its sum reaches the threshold (same sums in the same order up to there: the same decision)."""
    n = points.shape[0]
    core = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        c = point_cell[i]
        acc = 0.0
        for k in range(27):
            for s in range(starts[c, k], stops[c, k]):
                j = order[s]
                if _within(points, i, j, eps2):
                    acc += weights[j]
            if acc >= min_samples:
                break
        core[i] = acc >= min_samples
    return core


@_jit
def _expand(points: np.ndarray, order: np.ndarray, starts: np.ndarray, stops: np.ndarray, point_cell: np.ndarray,
            core: np.ndarray, eps2: float) -> np.ndarray:
    """Clusters grown from core points in index order (depth-first); border points join the first."""
    n = points.shape[0]
    labels = np.full(n, -1, dtype=np.int64)
    stack = np.empty(n, dtype=np.int64)
    cluster = 0
    for seed in range(n):
        if labels[seed] != -1 or not core[seed]:
            continue
        labels[seed] = cluster
        top = 0
        stack[top] = seed
        top += 1
        while top > 0:
            top -= 1
            i = stack[top]
            c = point_cell[i]
            for k in range(27):
                for s in range(starts[c, k], stops[c, k]):
                    j = order[s]
                    if labels[j] == -1 and _within(points, i, j, eps2):
                        labels[j] = cluster
                        if core[j]:  # only core points reach further
                            stack[top] = j
                            top += 1
        cluster += 1
    return labels


def dbscan(points: np.ndarray, eps: float, min_samples: float, weights: np.ndarray | None = None) -> np.ndarray:
    """Cluster label per point (int64, NOISE = -1)."""
    if njit is None:
        raise ImportError("grid_dbscan needs numba (pip install numba)")
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    if not eps > 0:
        raise ValueError(f"eps must be > 0, got {eps}")
    if not np.isfinite(points).all():
        raise ValueError("points must be finite")
    weights = (np.ones(len(points)) if weights is None
               else np.ascontiguousarray(weights, dtype=np.float64).reshape(-1))
    if len(weights) != len(points):
        raise ValueError(f"{len(weights)} weights for {len(points)} points")
    cells, keys, dims = _cell_keys(points, eps)
    order = np.argsort(keys, kind="stable")
    sorted_keys = np.ascontiguousarray(keys[order])
    if (weights < 0).any():
        raise ValueError("weights must be >= 0 (points per voxel)")
    eps2 = float(eps) * float(eps)
    starts, stops, point_cell = _cell_table(cells, dims, order, sorted_keys)
    core = _core_points(points, order, starts, stops, point_cell, weights, eps2, float(min_samples))
    return _expand(points, order, starts, stops, point_cell, core, eps2)
