"""Baseline labeler node: /salt/scan -> /salt/labels (one segment id per merged-cloud point)."""

from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.node import Node

from salt_common import topics as graph_topics
from salt_common.params import ParamSpec, declare_parameters
from salt_common.pointcloud import PointCloudError, field_as, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import as_u32, u32_array
from salt_common.ros_stage import StageEnd, StageReport, data_qos, median_ms, run_node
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


class BaselineLabelerNode(Node):
    def __init__(self) -> None:
        super().__init__("baseline_labeler")
        self.params = declare_parameters(self, PARAMS)
        self.config = BaselineConfig(
            voxel_size_m=self.params["voxel_size_m"], min_cluster_points=self.params["min_cluster_points"],
            ground=GroundSplitConfig(sensor_height_m=self.params["sensor_height_m"],
                                     max_range_m=self.params["max_range_m"]))
        self.input_topic = self.params["input_topic"]
        self.output_topic = self.params["output_topic"]
        self.use_ground_stages = self.params["ground_source"] == "ground_stages"
        self.pending_scans: dict[int, Scan] = {}
        self.height_estimated = False
        self.pending_ground: dict[int, PointLabels] = {}
        ground_topic = self.params["ground_labels_topic"]
        self.frames_out = 0
        self.stage_ms: list[float] = []
        self.pub = self.create_publisher(PointLabels, self.output_topic, data_qos())
        self.create_subscription(Scan, self.input_topic, self.on_scan, data_qos())
        if self.use_ground_stages:
            self.create_subscription(PointLabels, ground_topic, self.on_ground, data_qos())
        inputs = [self.input_topic, ground_topic] if self.use_ground_stages else [self.input_topic]
        self.end = StageEnd(self, inputs, self.output_topic, self.params["end_timeout_s"], self.finish)

    def on_scan(self, scan: Scan) -> None:
        self.end.count(self.input_topic)
        if not self.use_ground_stages:
            self.label(scan, None)
            return
        self.pending_scans[scan.frame_index] = scan
        self._join(scan.frame_index)

    def on_ground(self, ground: PointLabels) -> None:
        self.end.count(self.params["ground_labels_topic"])
        self.pending_ground[ground.frame_index] = ground
        self._join(ground.frame_index)

    def _join(self, index: int) -> None:
        if index in self.pending_scans and index in self.pending_ground:
            self.label(self.pending_scans.pop(index), self.pending_ground.pop(index))

    def label(self, scan: Scan, ground: PointLabels | None) -> None:
        started = time.perf_counter()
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
                    raise PointCloudError(self.params["ground_labels_topic"], "labels",
                                          f"{len(ground_ids)} ground labels for {len(xyz)} points")
                labels = label_scan_with_ground(xyz, ground_mask, ground_ids, self.config)
        except PointCloudError as error:
            self.get_logger().error(f"frame {scan.frame_index}: {error}; all points unlabelled")
            labels = np.zeros(int(scan.cloud.width) * int(scan.cloud.height), np.uint32)
        out = PointLabels()
        out.header = scan.header
        out.frame_index = scan.frame_index
        out.source_topic = self.input_topic
        out.source_stamp = scan.header.stamp
        out.encoding = "segment_id"
        out.labels = u32_array(labels)
        self.pub.publish(out)
        self.frames_out += 1
        self.stage_ms.append((time.perf_counter() - started) * 1e3)

    def finish(self) -> StageReport:
        for index in sorted(self.pending_scans):
            # Never lose a frame: without its ground labels it gets the self-contained baseline.
            self.get_logger().error(f"frame {index}: no ground labels arrived; labelled with the "
                                    "Patchwork++ baseline instead")
            self.label(self.pending_scans.pop(index), None)
        self.pending_ground.clear()
        summary = f"end of stream after {self.frames_out} frames; median {median_ms(self.stage_ms):.1f} ms/frame"
        return StageReport(self.frames_out, summary, self.stage_ms)


def main(argv: list[str] | None = None) -> int:
    return run_node(BaselineLabelerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
