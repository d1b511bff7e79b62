"""Compiled graph passes of the ground regions (pure core, numba): Felzenszwalb-style merging on a
sparse cell graph, and a greedy merge of adjacent regions by their mean features.

Both are union-find sweeps over edges in a given order: sequential by nature (each merge changes the
next decision), so they are compiled rather than vectorised.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from salt_common.union_find import find_root as _find


@njit(cache=True, nogil=True)
def graph_merge(n_nodes: int, edge_a: np.ndarray, edge_b: np.ndarray, weight: np.ndarray,
                node_size: np.ndarray, scale: float, min_size: float, small_max_weight: float) -> np.ndarray:
    """Felzenszwalb & Huttenlocher (2004) on a graph: edges in increasing ``weight`` order; two
    components merge when the edge is no heavier than either one's internal difference plus
    ``scale / size``. A second sweep merges a component under ``min_size`` into the neighbour of its
    lightest edge if that edge weighs at most ``small_max_weight`` (a small patch that differs clearly,
    a strip of sidewalk, stays itself). Returns the root of every node."""
    parent = np.arange(n_nodes)
    internal = np.zeros(n_nodes)
    size = node_size.astype(np.float64).copy()
    for sweep in range(2):
        for e in range(edge_a.size):
            a = _find(parent, edge_a[e])
            b = _find(parent, edge_b[e])
            if a == b:
                continue
            w = weight[e]
            if sweep == 0:
                join = w <= min(internal[a] + scale / size[a], internal[b] + scale / size[b])
            else:
                join = (size[a] < min_size or size[b] < min_size) and w <= small_max_weight
            if join:
                if size[a] < size[b]:
                    a, b = b, a
                parent[b] = a
                size[a] += size[b]
                internal[a] = max(w, internal[a], internal[b])
    roots = np.empty(n_nodes, np.int64)
    for i in range(n_nodes):
        roots[i] = _find(parent, i)
    return roots


@njit(cache=True, nogil=True)
def _feature_distance(sums: np.ndarray, weight: np.ndarray, scales: np.ndarray, a: int, b: int) -> float:
    total = 0.0
    for f in range(sums.shape[1]):
        total += abs(sums[a, f] / weight[a] - sums[b, f] / weight[b]) / scales[f]
    return total


@njit(cache=True, nogil=True)
def region_merge(n_regions: int, pair_a: np.ndarray, pair_b: np.ndarray, feature_sums: np.ndarray,
                 weight: np.ndarray, scales: np.ndarray, threshold: float, rounds: int) -> np.ndarray:
    """Greedy merge of adjacent regions whose weighted mean features differ by at most ``threshold``
    (sum over features of |difference| / scale), closest pairs first; means are updated after each
    merge (a region's mean does not creep along a gradient the way a chain of cell edges does).
    Returns the root of every region."""
    parent = np.arange(n_regions)
    sums = feature_sums.copy()
    mass = weight.astype(np.float64).copy()
    for _ in range(rounds):
        cost = np.empty(pair_a.size)
        for e in range(pair_a.size):
            a = _find(parent, pair_a[e])
            b = _find(parent, pair_b[e])
            cost[e] = np.inf if a == b else _feature_distance(sums, mass, scales, a, b)
        merged = 0
        for e in np.argsort(cost):
            if cost[e] > threshold:
                break
            a = _find(parent, pair_a[e])
            b = _find(parent, pair_b[e])
            if a == b:
                continue
            if _feature_distance(sums, mass, scales, a, b) > threshold:
                continue
            if mass[a] < mass[b]:
                a, b = b, a
            parent[b] = a
            sums[a] += sums[b]
            mass[a] += mass[b]
            merged += 1
        if merged == 0:
            break
    roots = np.empty(n_regions, np.int64)
    for i in range(n_regions):
        roots[i] = _find(parent, i)
    return roots


@njit(cache=True, nogil=True)
def first_hits(local_i: np.ndarray, local_j: np.ndarray, index: np.ndarray, step_i: np.ndarray,
               step_j: np.ndarray, step_count: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each cell and direction, the first occupied cell along the direction's steps: ``index``
    (H, W) holds a cell's number or -1; ``step_i/j[d, s]`` the s-th offset of direction d (the first
    ``step_count[d]`` are valid). Returns edges (a, b) and their lengths in cells."""
    n, directions = local_i.size, step_i.shape[0]
    edge_a = np.empty(n * directions, np.int64)
    edge_b = np.empty(n * directions, np.int64)
    length = np.empty(n * directions)
    found = 0
    for c in range(n):
        for d in range(directions):
            for s in range(step_count[d]):
                hit = index[local_i[c] + step_i[d, s], local_j[c] + step_j[d, s]]
                if hit >= 0:
                    edge_a[found] = c
                    edge_b[found] = hit
                    length[found] = np.sqrt(float(step_i[d, s] ** 2 + step_j[d, s] ** 2))
                    found += 1
                    break
    return edge_a[:found], edge_b[:found], length[:found]


@njit(cache=True, nogil=True)
def window_sums(local_i: np.ndarray, local_j: np.ndarray, index: np.ndarray, per_cell: np.ndarray,
                half: int) -> np.ndarray:
    """For each cell, the sums of ``per_cell`` (C, F) over the occupied cells of its (2 half + 1)^2
    window; ``index`` holds each cell's number at (local_i + half, local_j + half), -1 where empty.
    A box filter on the occupied cells only: its cost follows the cells, not the frame's extent."""
    n, features = per_cell.shape
    out = np.zeros((n, features))
    for c in range(n):
        for di in range(-half, half + 1):
            for dj in range(-half, half + 1):
                hit = index[local_i[c] + half + di, local_j[c] + half + dj]
                if hit >= 0:
                    for f in range(features):
                        out[c, f] += per_cell[hit, f]
    return out
