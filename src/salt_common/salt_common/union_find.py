"""Union-find for compiled graph passes (numba): one root search shared by the kernels that merge
voxels (salt_segmentation.voxel_graph) and ground cells (salt_ground.region_kernels)."""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["find_root"]


@njit(cache=True, nogil=True)
def find_root(parent: np.ndarray, node: int) -> int:
    """The root of ``node`` in the forest ``parent``, compressing the path on the way."""
    root = node
    while parent[root] != root:
        root = parent[root]
    while parent[node] != root:
        following = parent[node]
        parent[node] = root
        node = following
    return root
