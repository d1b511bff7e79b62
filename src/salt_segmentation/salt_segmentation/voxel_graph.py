"""Voxel-grid operations of Algorithm 2, most compiled with numba (pure core): voxel keys and neighbour
offsets, connected components of same-label voxels, the per-voxel vote, label growth on the grid and
per-group min / max / first.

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

from salt_common.union_find import find_root as _find

_BITS = 21  # per axis: keys up to +-2^20 voxels (+-200 km at 0.2 m)


def pack_keys(keys: np.ndarray) -> np.ndarray:
    """(V, 3) int64 voxel coordinates -> (V,) int64; linear in each axis."""
    shifted = np.asarray(keys, dtype=np.int64) + (1 << (_BITS - 1))
    return (shifted[:, 0] << (2 * _BITS)) | (shifted[:, 1] << _BITS) | shifted[:, 2]


def pack_offset(offset: np.ndarray) -> int:
    return int((int(offset[0]) << (2 * _BITS)) + (int(offset[1]) << _BITS) + int(offset[2]))


def voxel_keys(centres: np.ndarray, voxel_size: float) -> np.ndarray:
    """Integer voxel coordinates (V, 3) of points or voxel centres (centre = (key + 0.5) * size)."""
    return np.floor(np.asarray(centres, dtype=np.float64) / voxel_size).astype(np.int64)


def half_offsets(radius: int) -> np.ndarray:
    """Half of the cube neighbourhood of ``radius`` voxel steps per axis (the offsets > (0, 0, 0) in
    lexicographic order): each undirected neighbour pair is found once, from one side."""
    r = range(-radius, radius + 1)
    return np.array([(x, y, z) for x in r for y in r for z in r if (x, y, z) > (0, 0, 0)], dtype=np.int64)


def first_per_group(group: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Index of the element with the smallest ``key`` for each distinct ``group`` value (sorted by group;
    ties: the lower index)."""
    order = np.lexsort((key, group))
    first = np.ones(order.size, dtype=bool)
    first[1:] = group[order[1:]] != group[order[:-1]]
    return order[first]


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
    # counting sort of the votes by voxel (O(votes)), then the mode of each voxel's votes: a voxel sees
    # one to a few distinct ids (the masks of the objects around it), so each vote is counted against a
    # short list of the ids seen so far; a voxel with many distinct ids falls back to a sort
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
    max_distinct = 16
    seen = np.empty(max_distinct, dtype=np.int64)
    counts = np.empty(max_distinct, dtype=np.int64)
    for v in range(n_voxels):
        a, b = starts[v], starts[v + 1]
        if a == b:
            continue
        n_seen = 0
        overflow = False
        for k in range(a, b):
            x = bucket[k]
            found = False
            for m in range(n_seen):
                if seen[m] == x:
                    counts[m] += 1
                    found = True
                    break
            if not found:
                if n_seen == max_distinct:
                    overflow = True
                    break
                seen[n_seen] = x
                counts[n_seen] = 1
                n_seen += 1
        if not overflow:
            best, best_count = seen[0], counts[0]
            for m in range(1, n_seen):  # most votes; on a tie the smaller id
                if counts[m] > best_count or (counts[m] == best_count and seen[m] < best):
                    best, best_count = seen[m], counts[m]
            labels[v] = best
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


def ball_offsets(radius_voxels: float) -> np.ndarray:
    """Integer offsets (O, 3) within ``radius_voxels`` of the origin (origin excluded), nearest first;
    offsets at equal distance in lexicographic order (the tie order of ``grow_lattice_labels``)."""
    r = int(np.floor(radius_voxels))
    span = np.arange(-r, r + 1)
    grid = np.stack(np.meshgrid(span, span, span, indexing="ij"), axis=-1).reshape(-1, 3)
    d2 = (grid**2).sum(axis=1)
    keep = (d2 > 0) & (d2 <= radius_voxels**2)
    grid, d2 = grid[keep], d2[keep]
    order = np.lexsort((grid[:, 2], grid[:, 1], grid[:, 0], d2))
    return grid[order].astype(np.int64)


@njit(cache=True, nogil=True)
def _neighbour_table(sorted_keys: np.ndarray, order: np.ndarray, query_sorted: np.ndarray,
                     column_deltas: np.ndarray, dz_lo: np.ndarray, dz_hi: np.ndarray, slot: np.ndarray,
                     n_offsets: int) -> np.ndarray:
    """(Q, O) voxel index of each (sorted) query voxel's neighbour at each offset (-1: none).

    The offsets are grouped by column (dx, dy): a column's neighbours are consecutive in key order (z is
    the lowest bits), so per column one merge-walk pointer finds the first key >= key + delta(dx, dy,
    dz_lo) and a short forward scan the rest; ``slot[g, dz - dz_lo[g]]`` is the offset's column in the
    table (-1 outside the ball). Rows are written in order: one pass over the queries."""
    n, q, groups = sorted_keys.size, query_sorted.size, column_deltas.size
    table = np.full((q, n_offsets), -1, dtype=np.int32)
    pointer = np.zeros(groups, dtype=np.int64)
    for i in range(q):
        key = query_sorted[i]
        for g in range(groups):
            base = key + column_deltas[g]
            lo = base + dz_lo[g]
            j = pointer[g]
            while j < n and sorted_keys[j] < lo:
                j += 1
            pointer[g] = j
            hi = base + dz_hi[g]
            while j < n and sorted_keys[j] <= hi:
                s = slot[g, sorted_keys[j] - lo]
                if s >= 0:
                    table[i, s] = order[j]
                j += 1
    return table


@njit(cache=True, nogil=True)
def _grow(table: np.ndarray, todo: np.ndarray, labels: np.ndarray, neighbours: int, iterations: int) -> None:
    n_todo, n_offsets = table.shape
    frontier = labels != 0
    votes = np.empty(neighbours, dtype=np.int64)
    winners = np.zeros(n_todo, dtype=np.int64)
    for _ in range(iterations):
        any_changed = False
        for t in range(n_todo):
            winners[t] = 0
            if labels[todo[t]] != 0:
                continue
            near = False
            for o in range(n_offsets):
                v = table[t, o]
                if v >= 0 and frontier[v]:
                    near = True
                    break
            if not near:
                continue
            found = 0
            for o in range(n_offsets):  # nearest first: the first `neighbours` labelled ones vote
                v = table[t, o]
                if v >= 0 and labels[v] != 0:
                    votes[found] = labels[v]
                    found += 1
                    if found == neighbours:
                        break
            best, best_count = 0, 0
            for a in range(found):  # the most frequent label; on a tie the nearest (seen first)
                count = 0
                for b in range(found):
                    if votes[b] == votes[a]:
                        count += 1
                if count > best_count:
                    best, best_count = votes[a], count
            winners[t] = best
            if best != 0:
                any_changed = True
        frontier[:] = False
        if not any_changed:
            break
        for t in range(n_todo):
            if winners[t] != 0:
                labels[todo[t]] = winners[t]
                frontier[todo[t]] = True


def grow_lattice_labels(labels: np.ndarray, keys: np.ndarray, radius_voxels: float, neighbours: int = 8,
                        iterations: int = 4) -> np.ndarray:
    """Label growth (Algorithm 2 step 3.3) on voxels of one grid: integer ``keys`` (V, 3). Each round,
    every unlabelled voxel with a voxel labelled in the round before within ``radius_voxels`` takes the
    most frequent label of its ``neighbours`` nearest labelled voxels within the radius (ties: the
    nearest; voxels at equal distance in ``ball_offsets`` order). On the grid the neighbours are fixed
    offsets, found once per call by merge walks: no k-d trees rebuilt each round."""
    labels = np.array(labels, dtype=np.int64, copy=True)
    todo = np.flatnonzero(labels == 0)
    if todo.size == 0 or todo.size == labels.size or radius_voxels < 1.0 or iterations < 1 or neighbours < 1:
        return labels.astype(np.uint32)
    packed = pack_keys(keys)
    order = np.argsort(packed, kind="stable")
    todo = todo[np.argsort(packed[todo], kind="stable")]  # queries in key order: the walks only go forwards
    offsets = ball_offsets(radius_voxels)
    column_deltas, dz_lo, dz_hi, slot = _column_groups(offsets)
    table = _neighbour_table(np.ascontiguousarray(packed[order]), order.astype(np.int32),
                             np.ascontiguousarray(packed[todo]), column_deltas, dz_lo, dz_hi, slot, len(offsets))
    _grow(table, todo, labels, int(neighbours), int(iterations))
    return labels.astype(np.uint32)


def _column_groups(offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Offsets grouped by (dx, dy): packed column delta, dz range and dz -> table column of each group."""
    columns = sorted({(int(o[0]), int(o[1])) for o in offsets})
    span = int(np.abs(offsets[:, 2]).max()) * 2 + 1
    slot = np.full((len(columns), span), -1, dtype=np.int64)
    dz_lo = np.zeros(len(columns), dtype=np.int64)
    dz_hi = np.zeros(len(columns), dtype=np.int64)
    for g, (dx, dy) in enumerate(columns):
        mine = np.flatnonzero((offsets[:, 0] == dx) & (offsets[:, 1] == dy))
        dz_lo[g], dz_hi[g] = offsets[mine, 2].min(), offsets[mine, 2].max()
        slot[g, offsets[mine, 2] - dz_lo[g]] = mine  # the table column is the offset's rank by distance
    column_deltas = np.array([pack_offset(np.array([dx, dy, 0])) for dx, dy in columns], dtype=np.int64)
    return column_deltas, dz_lo, dz_hi, slot


@njit(cache=True, nogil=True)
def _group_extents(group: np.ndarray, values: np.ndarray, n_groups: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.full((n_groups, values.shape[1]), np.inf)
    hi = np.full((n_groups, values.shape[1]), -np.inf)
    for i in range(group.size):
        g = group[i]
        for d in range(values.shape[1]):
            v = values[i, d]
            if v < lo[g, d]:
                lo[g, d] = v
            if v > hi[g, d]:
                hi[g, d] = v
    return lo, hi


def group_extents(group: np.ndarray, values: np.ndarray, n_groups: int) -> tuple[np.ndarray, np.ndarray]:
    """Per group 0..n_groups-1 the column-wise min and max of ``values`` (N,) or (N, D) (float64; +inf /
    -inf for empty groups): ``np.minimum.at`` / ``np.maximum.at`` in one compiled pass (~20x faster)."""
    values = np.asarray(values, dtype=np.float64)
    flat = values.ndim == 1
    columns = values.reshape(len(values), 1 if flat else values.shape[1])  # (0, D) too: no -1 to infer
    lo, hi = _group_extents(np.ascontiguousarray(group, dtype=np.int64), np.ascontiguousarray(columns),
                            int(n_groups))
    return (lo[:, 0], hi[:, 0]) if flat else (lo, hi)
