"""Connected components of occupied voxels (pure core, vectorised)."""

from __future__ import annotations

import numpy as np

from salt_segmentation.voxel_graph import half_offsets, label_components, voxel_keys

# 13 of the 26 neighbour offsets: each undirected edge is found once.
_HALF_NEIGHBOURHOOD = half_offsets(1)


def occupied_voxels(xyz: np.ndarray, voxel_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(unique integer voxel coordinates (V, 3), voxel index of each point (N,))."""
    unique, inverse = np.unique(voxel_keys(xyz, voxel_size_m), axis=0, return_inverse=True)
    return unique, inverse.reshape(-1)


def connected_voxel_components(voxels: np.ndarray) -> np.ndarray:
    """Component label (0..C-1) of each voxel under 26-connectivity (numbered by smallest voxel index)."""
    return label_components(voxels, np.zeros(len(voxels), dtype=np.int64), _HALF_NEIGHBOURHOOD)


def cluster_points(xyz: np.ndarray, voxel_size_m: float, min_points: int) -> np.ndarray:
    """Cluster id per point (1..K, by decreasing size); 0 for clusters under ``min_points``."""
    if len(xyz) == 0:
        return np.zeros(0, dtype=np.uint32)
    voxels, point_voxel = occupied_voxels(xyz, voxel_size_m)
    component = connected_voxel_components(voxels)[point_voxel]
    sizes = np.bincount(component)
    # Deterministic ids: larger clusters first, ties broken by component label.
    rank = np.lexsort((np.arange(len(sizes)), -sizes))
    new_id = np.empty(len(sizes), dtype=np.uint32)
    new_id[rank] = np.arange(1, len(sizes) + 1, dtype=np.uint32)
    new_id[sizes < min_points] = 0
    return new_id[component]
