"""Baseline labeler node: /salt/scan -> /salt/labels (one segment id per merged-cloud point)."""

from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.node import Node

from salt_common.params import ParamSpec, declare_parameters
from salt_common.pointcloud import PointCloudError, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import u32_array
from salt_common.ros_stage import control_qos, data_qos, end_topic, make_stream_end, run_node, stream_end_counts
from salt_common.stream import EndOfStream
from salt_ground.ground_split import GroundSplitConfig
from salt_msgs.msg import PointLabels, Scan, StreamEnd
from salt_segmentation.baseline import BaselineConfig, label_scan

PARAMS = [
    ParamSpec("voxel_size_m", 0.5, "voxel edge for clustering object points, m", min_value=0.01, max_value=10.0),
    ParamSpec("min_cluster_points", 10, "clusters with fewer points stay unlabelled (id 0)",
              min_value=1, max_value=100000),
    ParamSpec("sensor_height_m", 1.73, "height of the base frame above the ground, m (Patchwork++)",
              min_value=-10.0, max_value=10.0),
    ParamSpec("max_range_m", 80.0, "Patchwork++ maximum range, m", min_value=1.0, max_value=1000.0),
    ParamSpec("input_topic", "/salt/scan", "merged scans to label"),
    ParamSpec("output_topic", "/salt/labels", "segment ids aligned with the merged cloud"),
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
        self.end = EndOfStream()
        self.frames_out = 0
        self.stage_ms: list[float] = []
        self.pub = self.create_publisher(PointLabels, self.output_topic, data_qos())
        self.end_pub = self.create_publisher(StreamEnd, end_topic(self.output_topic), control_qos())
        self.create_subscription(Scan, self.input_topic, self.on_scan, data_qos())
        self.create_subscription(StreamEnd, end_topic(self.input_topic), self.on_end, control_qos())
        self.create_timer(0.2, self.check_end)

    def on_scan(self, scan: Scan) -> None:
        started = time.perf_counter()
        self.end.count(self.input_topic)
        try:
            xyz = xyz_of(pointcloud2_to_array(scan.cloud, self.input_topic), self.input_topic)
            labels = label_scan(xyz, self.config)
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

    def on_end(self, msg: StreamEnd) -> None:
        self.end.announce({self.input_topic: stream_end_counts(msg).get(self.input_topic, msg.frames_sent)})

    def check_end(self) -> None:
        if self.end.ready(self.params["end_timeout_s"]):
            self.end_pub.publish(make_stream_end(self, {self.output_topic: self.frames_out}, self.frames_out,
                                                 "end_of_stream", self.stage_ms))
            median = float(np.median(self.stage_ms)) if self.stage_ms else 0.0
            self.get_logger().info(f"end of stream after {self.frames_out} frames; median {median:.1f} ms/frame")


def main(argv: list[str] | None = None) -> int:
    return run_node(BaselineLabelerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
