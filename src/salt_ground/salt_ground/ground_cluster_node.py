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
from salt_common.config import param_specs
from salt_common.params import ParamSpec
from salt_common.pointcloud import PointCloudError, field_as, pointcloud2_to_array
from salt_common.ros_msgs import u32_array
from salt_common.ros_stage import StageNode, run_node
from salt_common.transforms import pose_msg_to_matrix
from salt_ground.ground_cluster import GroundClusterConfig
from salt_ground.ground_regions import GroundRegionConfig
from salt_ground.ground_stages import GroundClusterStage, cmeans_config, region_config, segment_labels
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


class GroundClusterNode(StageNode):
    input_type, output_type = Scan, PointLabels
    noun = "scans"

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("ground_cluster", PARAMS, **node_kwargs)
        self.stage = GroundClusterStage(self.params["method"], self.params)
        self.clusterer = self.stage.clusterer
        self.connect()
        self.get_logger().info(f"{self.input_topic} -> {self.output_topic} ({self.stage.description})")

    def process(self, msg: Scan) -> list[PointLabels] | None:
        try:
            points = pointcloud2_to_array(msg.cloud, self.input_topic)
            ground = field_as(points, "ground", np.uint8, self.input_topic, kinds="u")
            labels = self.stage.push(points, ground, pose_msg_to_matrix(msg.pose), self.input_topic)
        except PointCloudError as error:
            self.get_logger().error(f"frame {msg.frame_index}: {error}; scan dropped")
            return None
        out = PointLabels()
        out.header = msg.header
        out.frame_index = msg.frame_index
        out.source_topic = self.input_topic
        out.source_stamp = msg.header.stamp
        out.encoding = "segment_id"
        out.labels = u32_array(labels)
        return [out]

    def summary(self) -> str:
        return f"end of stream after {self.published} scans, {self.stage.summary()}"


def main(argv: list[str] | None = None) -> int:
    return run_node(GroundClusterNode, argv)


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["PARAMS", "GroundClusterNode", "cmeans_config", "main", "region_config", "segment_labels"]
