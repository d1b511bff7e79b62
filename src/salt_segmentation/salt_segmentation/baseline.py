"""The honest baseline labeler: per scan, Patchwork++ ground split, voxel clustering of
the rest, ground as one segment. No temporal association: ids restart every scan."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from salt_common.wire import OBJECT_ID_BASE
from salt_ground.ground_split import GroundSplitConfig, split_ground
from salt_segmentation.voxel_clusters import cluster_points

GROUND_SEGMENT_ID = 1
FIRST_OBJECT_ID = 2
# With ground clusters, objects start above the ground id range (as salt_segmentation.label_space).


@dataclass
class BaselineConfig:
    voxel_size_m: float = 0.5
    min_cluster_points: int = 10
    ground: GroundSplitConfig = field(default_factory=GroundSplitConfig)


def label_scan(xyz: np.ndarray, config: BaselineConfig) -> np.ndarray:
    """Segment id per point: 1 = ground, 2.. = object clusters, 0 = unlabelled (tiny clusters)."""
    labels = np.zeros(len(xyz), dtype=np.uint32)
    if len(xyz) == 0:
        return labels
    ground = split_ground(xyz, config.ground)
    labels[ground] = GROUND_SEGMENT_ID
    objects = np.flatnonzero(~ground)
    clusters = cluster_points(xyz[objects], config.voxel_size_m, config.min_cluster_points)
    labels[objects] = np.where(clusters > 0, clusters + (FIRST_OBJECT_ID - 1), 0)
    return labels


def label_scan_with_ground(xyz: np.ndarray, ground_mask: np.ndarray, ground_ids: np.ndarray,
                           config: BaselineConfig) -> np.ndarray:
    """Like ``label_scan`` but the ground split and ground segment ids come from the ground
    stages (Patchwork++ node + fuzzy c-means clusters); objects are ids 1000 and up."""
    labels = np.zeros(len(xyz), dtype=np.uint32)
    if len(xyz) == 0:
        return labels
    labels[ground_mask] = ground_ids[ground_mask]
    objects = np.flatnonzero(~ground_mask)
    clusters = cluster_points(xyz[objects], config.voxel_size_m, config.min_cluster_points)
    labels[objects] = np.where(clusters > 0, clusters + (OBJECT_ID_BASE - 1), 0)
    return labels
