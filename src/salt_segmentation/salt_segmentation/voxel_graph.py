"""Connected components of same-label voxels on the voxel grid, compiled with numba (pure core).

Voxel coordinates are packed into one int64 per voxel, linearly: the key of the neighbour at offset
(dx, dy, dz) is the voxel's key plus a constant. So for one offset, the neighbour keys of the
sorted voxels are sorted too, and all neighbours are found by one merge walk over the sorted keys
(O(V) per offset, instead of a binary search per voxel). Same-label neighbours are joined with a
union-find; components are numbered by their smallest voxel index, as scipy's connected_components
numbers them, so results do not depend on which of the two ran.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_BITS = 21  # per axis: keys up to +-2^20 voxels (+-200 km at 0.2 m)


def pack_keys(keys: np.ndarray) -> np.ndarray:
    """(V, 3) int64 voxel coordinates -> (V,) int64; linear in each axis."""
    shifted = np.asarray(keys, dtype=np.int64) + (1 << (_BITS - 1))
    return (shifted[:, 0] << (2 * _BITS)) | (shifted[:, 1] << _BITS) | shifted[:, 2]


def pack_offset(offset: np.ndarray) -> int:
    return int((int(offset[0]) << (2 * _BITS)) + (int(offset[1]) << _BITS) + int(offset[2]))


@njit(cache=True, nogil=True)
def _find(parent: np.ndarray, i: int) -> int:
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@njit(cache=True, nogil=True)
def _join_same_label_neighbours(sorted_keys: np.ndarray, sorted_labels: np.ndarray, deltas: np.ndarray,
                                parent: np.ndarray) -> None:
    n = sorted_keys.size
    for d in range(deltas.size):
        delta = deltas[d]
        j = 0
        for i in range(n):
            target = sorted_keys[i] + delta
            while j < n and sorted_keys[j] < target:
                j += 1
            if j == n:
                break
            if sorted_keys[j] == target and sorted_labels[j] == sorted_labels[i]:
                a, b = _find(parent, i), _find(parent, j)
                if a != b:
                    if a < b:
                        parent[b] = a
                    else:
                        parent[a] = b


@njit(cache=True, nogil=True)
def _roots(parent: np.ndarray) -> np.ndarray:
    out = np.empty(parent.size, dtype=np.int64)
    for i in range(parent.size):
        out[i] = _find(parent, i)
    return out


def label_components(keys: np.ndarray, labels: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Component id (0..C-1) per voxel: voxels with equal ``labels`` whose integer ``keys`` (V, 3)
    differ by one of ``offsets`` (half of a symmetric neighbourhood, (O, 3)) are connected."""
    n = len(labels)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    packed = pack_keys(keys)
    order = np.argsort(packed, kind="stable")
    sorted_keys = np.ascontiguousarray(packed[order])
    sorted_labels = np.ascontiguousarray(np.asarray(labels)[order].astype(np.int64))
    deltas = np.array([pack_offset(o) for o in offsets], dtype=np.int64)
    deltas = deltas[deltas > 0]  # the half neighbourhood: each pair once, found from its lower key
    parent = np.arange(n, dtype=np.int64)
    _join_same_label_neighbours(sorted_keys, sorted_labels, deltas, parent)
    root_sorted = _roots(parent)
    # back to voxel order; number components by their smallest voxel index (scipy's order)
    root = np.empty(n, dtype=np.int64)
    root[order] = order[root_sorted]  # a component's representative: one of its voxel indices
    smallest = np.full(n, n, dtype=np.int64)
    np.minimum.at(smallest, root, np.arange(n))
    _, component = np.unique(smallest[root], return_inverse=True)
    return component.reshape(-1).astype(np.int64)


@njit(cache=True, nogil=True)
def _vote(voxel: np.ndarray, ids: np.ndarray, n_voxels: int) -> np.ndarray:
    # counting sort of the votes by voxel (O(votes)), then the mode of each voxel's few ids
    starts = np.zeros(n_voxels + 1, dtype=np.int64)
    for v in voxel:
        starts[v + 1] += 1
    for v in range(n_voxels):
        starts[v + 1] += starts[v]
    fill = starts[:-1].copy()
    bucket = np.empty(voxel.size, dtype=np.int64)
    for k in range(voxel.size):
        bucket[fill[voxel[k]]] = ids[k]
        fill[voxel[k]] += 1
    labels = np.zeros(n_voxels, dtype=np.int64)
    for v in range(n_voxels):
        a, b = starts[v], starts[v + 1]
        if a == b:
            continue
        votes = np.sort(bucket[a:b])
        best, best_count, run = votes[0], 1, 1
        for k in range(1, votes.size):
            run = run + 1 if votes[k] == votes[k - 1] else 1
            if run > best_count:  # strictly more: on a tie the smaller id (seen first) stays
                best, best_count = votes[k], run
        labels[v] = best
    return labels


def vote_labels(voxel: np.ndarray, ids: np.ndarray, n_voxels: int) -> np.ndarray:
    """Per voxel 0..n_voxels-1 the id with most votes (ties: the smaller id; 0 without votes), from
    one (voxel, id) pair per vote."""
    return _vote(np.ascontiguousarray(voxel, dtype=np.int64), np.ascontiguousarray(ids, dtype=np.int64),
                 int(n_voxels))
