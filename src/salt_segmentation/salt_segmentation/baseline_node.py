"""Baseline labeler node: /salt/scan -> /salt/labels (one segment id per merged-cloud point)."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from salt_common import topics as graph_topics
from salt_common.join_stage import JoinedFrame, JoinInput, JoinStageNode
from salt_common.params import ParamSpec
from salt_common.pointcloud import PointCloudError, field_as, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import as_u32
from salt_common.ros_stage import median_ms, point_labels, run_node
from salt_ground.ground_split import GroundSplitConfig, estimate_sensor_height
from salt_msgs.msg import PointLabels, Scan
from salt_segmentation.baseline import BaselineConfig, label_scan, label_scan_with_ground

PARAMS = [
    ParamSpec("voxel_size_m", 0.5, "voxel edge for clustering object points, m", min_value=0.01, max_value=10.0),
    ParamSpec("min_cluster_points", 10, "clusters with fewer points stay unlabelled (id 0)",
              min_value=1, max_value=100000),
    ParamSpec("sensor_height_m", 0.0, "height of the base frame above the ground, m (Patchwork++); "
              "used when auto_sensor_height is false", min_value=-10.0, max_value=10.0),
    ParamSpec("auto_sensor_height", True, "estimate sensor_height_m from the first scan (KITTI's Velodyne "
              "frame ~1.73 m, a base frame on the ground ~0 m) and keep it"),
    ParamSpec("max_range_m", 80.0, "Patchwork++ maximum range, m", min_value=1.0, max_value=1000.0),
    ParamSpec("input_topic", graph_topics.SCAN, "merged scans to label"),
    ParamSpec("ground_source", "patchwork", "'patchwork': split the ground here, ground = one segment; "
              "'ground_stages': take the 'ground' field of the input scan (ground_split node) and the ground "
              "cluster ids of ground_labels_topic (ground_cluster node)", choices=("patchwork", "ground_stages")),
    ParamSpec("ground_labels_topic", graph_topics.GROUND_LABELS, "ground cluster ids (ground_source 'ground_stages')"),
    ParamSpec("output_topic", graph_topics.LABELS, "segment ids aligned with the merged cloud"),
    ParamSpec("end_timeout_s", 60.0, "after the end of stream, how long to wait for scans in flight",
              min_value=0.0, max_value=3600.0),
]


class BaselineLabelerNode(JoinStageNode):
    output_type = PointLabels
    ordered = False  # each frame is labelled on its own, as soon as its inputs are in

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("baseline_labeler", PARAMS, **node_kwargs)
        self.config = BaselineConfig(
            voxel_size_m=self.params["voxel_size_m"], min_cluster_points=self.params["min_cluster_points"],
            ground=GroundSplitConfig(sensor_height_m=self.params["sensor_height_m"],
                                     max_range_m=self.params["max_range_m"]))
        self.use_ground_stages = self.params["ground_source"] == "ground_stages"
        self.height_estimated = False
        self.ground_topic = self.params["ground_labels_topic"]
        inputs = [JoinInput(self.input_topic, Scan)]
        if self.use_ground_stages:
            inputs.append(JoinInput(self.ground_topic, PointLabels))
        self.connect_inputs(inputs)

    def process(self, frame: JoinedFrame) -> list[PointLabels]:
        return [self.label(frame.one(self.input_topic), frame.one(self.ground_topic))]

    def incomplete(self, frame: JoinedFrame) -> tuple[list[PointLabels], str]:
        scan = frame.one(self.input_topic)
        if scan is None:
            return [], "no scan to label"
        # Never lose a frame: without its ground labels it gets the self-contained baseline.
        return [self.label(scan, None)], "labelled with the Patchwork++ baseline instead"

    def label(self, scan: Scan, ground: PointLabels | None) -> PointLabels:
        try:
            points = pointcloud2_to_array(scan.cloud, self.input_topic)
            xyz = xyz_of(points, self.input_topic)
            if self.params["auto_sensor_height"] and not self.height_estimated and len(xyz) >= 100:
                self.config.ground.sensor_height_m = estimate_sensor_height(xyz)
                self.height_estimated = True
                self.get_logger().info(f"sensor height estimated from frame {scan.frame_index}: "
                                       f"{self.config.ground.sensor_height_m:.2f} m")
            if ground is None:
                labels = label_scan(xyz, self.config)
            else:
                ground_mask = field_as(points, "ground", np.uint8, self.input_topic) > 0
                ground_ids = as_u32(ground.labels)
                if len(ground_ids) != len(xyz):
                    raise PointCloudError(self.ground_topic, "labels",
                                          f"{len(ground_ids)} ground labels for {len(xyz)} points")
                labels = label_scan_with_ground(xyz, ground_mask, ground_ids, self.config)
        except PointCloudError as error:
            self.get_logger().error(f"frame {scan.frame_index}: {error}; all points unlabelled")
            labels = np.zeros(int(scan.cloud.width) * int(scan.cloud.height), np.uint32)
        return point_labels(scan.header, scan.frame_index, self.input_topic, labels)

    def summary(self) -> str:
        return f"end of stream after {self.published} frames; median {median_ms(self.stage_ms):.1f} ms/frame"


def main(argv: list[str] | None = None) -> int:
    return run_node(BaselineLabelerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
