"""Connected components of occupied voxels (pure core, vectorised)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

# 13 of the 26 neighbour offsets: each undirected edge is found once.
_HALF_NEIGHBOURHOOD = np.array(
    [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
     if (dx, dy, dz) > (0, 0, 0)], dtype=np.int64)


def voxel_keys(xyz: np.ndarray, voxel_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(unique integer voxel coordinates (V, 3), voxel index of each point (N,))."""
    coords = np.floor(np.asarray(xyz, dtype=np.float64) / voxel_size_m).astype(np.int64)
    unique, inverse = np.unique(coords, axis=0, return_inverse=True)
    return unique, inverse.reshape(-1)


def _pack(coords: np.ndarray) -> np.ndarray:
    # 21 bits per axis (offset to be non-negative) fit one int64 key.
    shifted = coords + (1 << 20)
    return (shifted[:, 0] << 42) | (shifted[:, 1] << 21) | shifted[:, 2]


def connected_voxel_components(voxels: np.ndarray) -> np.ndarray:
    """Component label (0..C-1) of each voxel under 26-connectivity."""
    n = len(voxels)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    keys = _pack(voxels)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    rows, cols = [], []
    for offset in _HALF_NEIGHBOURHOOD:
        neighbour = _pack(voxels + offset)
        pos = np.searchsorted(sorted_keys, neighbour)
        pos = np.minimum(pos, n - 1)
        hit = sorted_keys[pos] == neighbour
        rows.append(np.flatnonzero(hit))
        cols.append(order[pos[hit]])
    rows_all, cols_all = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(rows_all), dtype=np.int8), (rows_all, cols_all)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels


def cluster_points(xyz: np.ndarray, voxel_size_m: float, min_points: int) -> np.ndarray:
    """Cluster id per point (1..K, by decreasing size); 0 for clusters under ``min_points``."""
    if len(xyz) == 0:
        return np.zeros(0, dtype=np.uint32)
    voxels, point_voxel = voxel_keys(xyz, voxel_size_m)
    component = connected_voxel_components(voxels)[point_voxel]
    sizes = np.bincount(component)
    # Deterministic ids: larger clusters first, ties broken by component label.
    rank = np.lexsort((np.arange(len(sizes)), -sizes))
    new_id = np.empty(len(sizes), dtype=np.uint32)
    new_id[rank] = np.arange(1, len(sizes) + 1, dtype=np.uint32)
    new_id[sizes < min_points] = 0
    return new_id[component]
