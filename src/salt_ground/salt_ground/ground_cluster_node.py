"""Ground clustering node: split Scans in, ground segment ids (salt_msgs/PointLabels) out.

Labels are aligned 1:1 with the Scan cloud: 0 for object points, 1..N for ground points and N + 1
for ceiling points (indoor mode), which form one segment of their own. ``method`` picks the core:
``regions`` (default; ground_regions.GroundRegions: graph segmentation of a world-frame BEV grid on
per-beam normalised intensity, roughness and kerb steps, N = regions.max_regions) or ``cmeans``
(the paper's fuzzy c-means on intensity histograms, ground_cluster.GroundClusterer, N = clusters).
Either way the same patch keeps its id in every frame.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from salt_common import topics as graph_topics
from salt_common.config import config_from_params, param_specs
from salt_common.params import ParamSpec
from salt_common.pointcloud import (
    PointCloudError,
    field_as,
    pointcloud2_to_array,
    xyz_of,
)
from salt_common.ros_msgs import u32_array
from salt_common.ros_stage import StageNode, run_node
from salt_common.transforms import pose_msg_to_matrix, transform_points
from salt_common.wire import CEILING_ID, POINT_CEILING, POINT_GROUND
from salt_ground.ground_cluster import GroundClusterConfig, GroundClusterer
from salt_ground.ground_regions import GroundRegionConfig, GroundRegions, beam_groups
from salt_msgs.msg import PointLabels, Scan

# The stage's parameters come from the cores' knobs: GroundClusterConfig's flat (cmeans, and the shared
# cell_size_m), GroundRegionConfig's as regions.*; these few are the node's own.
NODE_PARAMS = [
    ParamSpec("input_topic", graph_topics.SCAN_SPLIT, "salt_msgs/Scan with the uint8 field 'ground'"),
    ParamSpec("output_topic", graph_topics.GROUND_LABELS, "salt_msgs/PointLabels (segment_id) per Scan"),
    ParamSpec("method", "regions", "regions: graph segmentation that stops at class borders (intensity per "
              "beam, roughness, kerbs); cmeans: the paper's fuzzy c-means on intensity histograms",
              choices=("regions", "cmeans")),
    ParamSpec("end_timeout_s", 30.0, "after the end of stream, how long to wait for scans still in "
              "flight before flushing", min_value=0.0, max_value=3600.0),
]
PARAMS = param_specs(GroundClusterConfig) + param_specs(GroundRegionConfig, "regions.") + NODE_PARAMS


def cmeans_config(values: dict[str, Any]) -> GroundClusterConfig:
    """Clustering config from validated parameter values; ValueError names a bad one."""
    config = config_from_params(GroundClusterConfig, values)
    config.min_fit_cells = max(config.min_fit_cells, 10 * config.clusters)
    config.reservoir_cells = max(config.reservoir_cells, config.min_fit_cells)
    config.fit_sample_cells = max(config.fit_sample_cells, config.min_fit_cells)
    try:
        config.validate()
    except ValueError as error:
        raise ValueError(f"ground_cluster parameters: {error}") from error
    return config


def region_config(values: dict[str, Any]) -> GroundRegionConfig:
    """Region config from parameter values (cell_size_m shared with cmeans); ValueError names a bad one."""
    config = config_from_params(GroundRegionConfig, values, "regions.", cell_size_m=values["cell_size_m"])
    try:
        config.validate()
    except ValueError as error:
        raise ValueError(f"ground_cluster parameters: regions.{error}") from error
    return config


def segment_labels(ground: np.ndarray, ground_ids: np.ndarray) -> np.ndarray:
    """uint32 label per point: ground ids on ground points, CEILING_ID on ceiling, 0 else."""
    labels = np.zeros(len(ground), dtype=np.uint32)
    labels[ground == POINT_GROUND] = ground_ids
    labels[ground == POINT_CEILING] = CEILING_ID
    return labels


def _check_id_range(largest_id: int, name: str) -> None:
    """Ground ids must stay below the label space's reserved ids (salt_msgs/PointLabels)."""
    if largest_id >= CEILING_ID:
        raise ValueError(f"ground_cluster parameters: {name}={largest_id} must be below {CEILING_ID} "
                         f"(ids from {CEILING_ID} up are the ceiling, unclustered ground and objects)")


class GroundClusterNode(StageNode):
    input_type, output_type = Scan, PointLabels
    noun = "scans"

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("ground_cluster", PARAMS, **node_kwargs)
        self.clusterer: GroundClusterer | GroundRegions
        if self.params["method"] == "regions":
            self.clusterer = GroundRegions(region_config(self.params))
            _check_id_range(self.clusterer.config.max_regions, "regions.max_regions")
            summary = f"ground regions, ids 1..{self.clusterer.config.max_regions}"
        else:
            self.clusterer = GroundClusterer(cmeans_config(self.params))
            _check_id_range(self.clusterer.config.clusters, "clusters")
            summary = f"fuzzy c-means, {self.clusterer.config.clusters} clusters"
        self.connect()
        self.get_logger().info(f"{self.input_topic} -> {self.output_topic} ({summary})")

    def process(self, msg: Scan) -> list[PointLabels] | None:
        try:
            points = pointcloud2_to_array(msg.cloud, self.input_topic)
            ground = field_as(points, "ground", np.uint8, self.input_topic, kinds="u")
            on_ground = ground == POINT_GROUND
            xyz = xyz_of(points, self.input_topic)[on_ground]
            intensity = field_as(points, "intensity", np.float32, self.input_topic)[on_ground]
            names = points.dtype.names or ()
            lidar_id, ring = (field_as(points, name, dtype, self.input_topic)[on_ground] if name in names else None
                              for name, dtype in (("lidar_id", np.uint8), ("ring", np.uint16)))
        except PointCloudError as error:
            self.get_logger().error(f"frame {msg.frame_index}: {error}; scan dropped")
            return None
        pose = pose_msg_to_matrix(msg.pose)
        world = transform_points(pose, xyz)
        if isinstance(self.clusterer, GroundRegions):
            beam = beam_groups(xyz, lidar_id, ring, self.clusterer.config.beam_bin_deg)
            ids = self.clusterer.add_frame(world, intensity, beam=beam)
        else:
            ids = self.clusterer.add_frame(world, intensity)
        out = PointLabels()
        out.header = msg.header
        out.frame_index = msg.frame_index
        out.source_topic = self.input_topic
        out.source_stamp = msg.header.stamp
        out.encoding = "segment_id"
        out.labels = u32_array(segment_labels(ground, ids))
        return [out]

    def summary(self) -> str:
        return (f"end of stream after {self.published} scans, {self.clusterer.n_cells} ground cells"
                + (f", {self.clusterer.regions} regions ({self.clusterer.ids_reused} ids given again)"
                   if isinstance(self.clusterer, GroundRegions) else ""))


def main(argv: list[str] | None = None) -> int:
    return run_node(GroundClusterNode, argv)


if __name__ == "__main__":
    sys.exit(main())
