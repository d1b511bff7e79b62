"""The two ground stages as streaming cores (pure core, no rclpy): the split (Patchwork++: object /
ground / ceiling per point) and the clustering of the ground points into segments that keep their id
from frame to frame. The ground nodes and the composed runner (``salt_bringup.composed``) call them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from salt_common.config import config_from_params, validated
from salt_common.pointcloud import PointCloudError, field_as, xyz_of
from salt_common.transforms import transform_points
from salt_common.wire import CEILING_ID, POINT_CEILING, POINT_GROUND
from salt_ground.ground_cluster import GroundClusterConfig, GroundClusterer
from salt_ground.ground_regions import GroundRegionConfig, GroundRegions, beam_groups
from salt_ground.ground_split import GroundSplitConfig, GroundSplitter

__all__ = ["GroundClusterStage", "GroundSplitStage", "cmeans_config", "region_config", "segment_labels",
           "split_config"]


def split_config(values: dict[str, Any]) -> GroundSplitConfig:
    """Ground split config from validated parameter values; ValueError names a bad one."""
    return validated(config_from_params(GroundSplitConfig, values), "ground_split parameters")


def cmeans_config(values: dict[str, Any]) -> GroundClusterConfig:
    """Clustering config from validated parameter values; ValueError names a bad one."""
    config = config_from_params(GroundClusterConfig, values)
    config.min_fit_cells = max(config.min_fit_cells, 10 * config.clusters)
    config.reservoir_cells = max(config.reservoir_cells, config.min_fit_cells)
    config.fit_sample_cells = max(config.fit_sample_cells, config.min_fit_cells)
    return validated(config, "ground_cluster parameters")


def region_config(values: dict[str, Any]) -> GroundRegionConfig:
    """Region config from parameter values (cell_size_m shared with cmeans); ValueError names a bad one."""
    config = config_from_params(GroundRegionConfig, values, "regions.", cell_size_m=values["cell_size_m"])
    return validated(config, "ground_cluster parameters", "regions.")


def segment_labels(ground: np.ndarray, ground_ids: np.ndarray) -> np.ndarray:
    """uint32 label per point: ground ids on ground points, CEILING_ID on ceiling, 0 else."""
    labels = np.zeros(len(ground), dtype=np.uint32)
    labels[ground == POINT_GROUND] = ground_ids
    labels[ground == POINT_CEILING] = CEILING_ID
    return labels


def check_id_range(largest_id: int, name: str) -> None:
    """Ground ids must stay below the label space's reserved ids (salt_msgs/PointLabels)."""
    if largest_id >= CEILING_ID:
        raise ValueError(f"ground_cluster parameters: {name}={largest_id} must be below {CEILING_ID} "
                         f"(ids from {CEILING_ID} up are the ceiling, unclustered ground and objects)")


class GroundSplitStage:
    """``push(points)``: the uint8 ``ground`` value of every point (0 object, 1 ground, 2 ceiling)."""

    def __init__(self, config: GroundSplitConfig) -> None:
        self.splitter = GroundSplitter(config)

    def push(self, points: np.ndarray, topic: str = "?",
             xyz: np.ndarray | None = None) -> tuple[np.ndarray, str | None]:
        """(labels, problem): a split that fails counts every point as an object and says why. ``xyz``: the
        points' (N, 3) float32 coordinates when the caller has them."""
        try:
            return self.splitter.classify(xyz_of(points, topic) if xyz is None else xyz), None
        except (PointCloudError, ValueError, RuntimeError) as error:
            return np.zeros(len(points), np.uint8), f"ground split failed ({error}); every point counted as an object"


class GroundClusterStage:
    """``push(points, ground, pose)``: the segment id of every point of a split cloud (ground ids, the ceiling's id,
    0 on objects). ``method`` 'regions' (graph segmentation stopping at class borders) or 'cmeans'."""

    def __init__(self, method: str, values: dict[str, Any]) -> None:
        self.clusterer: GroundClusterer | GroundRegions
        if method == "regions":
            self.clusterer = GroundRegions(region_config(values))
            check_id_range(self.clusterer.config.max_regions, "regions.max_regions")
            self.description = f"ground regions, ids 1..{self.clusterer.config.max_regions}"
        else:
            self.clusterer = GroundClusterer(cmeans_config(values))
            check_id_range(self.clusterer.config.clusters, "clusters")
            self.description = f"fuzzy c-means, {self.clusterer.config.clusters} clusters"

    def push(self, points: np.ndarray, ground: np.ndarray, pose: np.ndarray, topic: str = "?") -> np.ndarray:
        """Segment ids of one split cloud (``ground``: its split per point); PointCloudError names a missing
        field."""
        on_ground = ground == POINT_GROUND
        xyz = xyz_of(points, topic)[on_ground]
        intensity = field_as(points, "intensity", np.float32, topic)[on_ground]
        names = points.dtype.names or ()
        lidar_id, ring = (field_as(points, name, dtype, topic)[on_ground] if name in names else None
                          for name, dtype in (("lidar_id", np.uint8), ("ring", np.uint16)))
        world = transform_points(pose, xyz)
        if isinstance(self.clusterer, GroundRegions):
            beam = beam_groups(xyz, lidar_id, ring, self.clusterer.config.beam_bin_deg)
            ids = self.clusterer.add_frame(world, intensity, beam=beam)
        else:
            ids = self.clusterer.add_frame(world, intensity)
        return segment_labels(ground, ids)

    def summary(self) -> str:
        regions = self.clusterer
        return (f"{regions.n_cells} ground cells" + (f", {regions.regions} regions ({regions.ids_reused} ids given "
                                                     "again)" if isinstance(regions, GroundRegions) else ""))
