"""Camera node: the LiDAR path's labels of each merged cloud + the cameras' images -> the labels refined by
the images (salt_camera.CameraStage), between the segmentation and the writer.

Joins ``/salt/scan`` (the merged cloud and its pose) and the LiDAR-only labels by frame index; keeps the
images and CameraInfo of the chosen cameras as they arrive; the cameras' transforms come from the
``camera_extrinsics`` parameter (a bag's /tf_static, given by `salt label`) or the robot's /tf_static.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from salt_camera.camera_params import PARAMS, camera_extrinsics, camera_stage_from_values, camera_topics
from salt_common.join_stage import JoinedFrame, JoinInput, JoinStageNode
from salt_common.pointcloud import PointCloudError, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import as_u32, pose_msg_to_matrix
from salt_common.ros_stage import StageReport, control_qos, data_qos, point_labels, run_node, tf_static_qos
from salt_common.tf_tree import StaticTfTree, normalise_frame
from salt_msgs.msg import PointLabels, Scan, StreamEnd

__all__ = ["CameraNode", "main"]


def _message_class(msgtype: str) -> Any:
    from sensor_msgs.msg import CompressedImage, Image

    return CompressedImage if msgtype.endswith("CompressedImage") else Image


class CameraNode(JoinStageNode):
    output_type = PointLabels
    noun = "frames"

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("camera", PARAMS, **node_kwargs)
        p = self.params
        self.tree = StaticTfTree()
        self.base_frame = normalise_frame(p["base_frame"])
        live = None if camera_extrinsics(p) else self._live_transform
        self.cameras = camera_stage_from_values(p, live)
        self.upstream_failed = 0
        self.problems_logged = 0
        if self.cameras is None:
            raise ValueError("camera parameters: 'camera.image_topics' names no camera")
        from sensor_msgs.msg import CameraInfo

        for image_topic, image_type, info_topic in camera_topics(p):
            self.create_subscription(_message_class(image_type), image_topic,
                                     lambda msg, t=image_topic: self.cameras.push_image(t, msg), data_qos(50))
            self.create_subscription(CameraInfo, info_topic, lambda msg, t=info_topic: self.cameras.push_info(t, msg),
                                     data_qos(50))
        if live is not None and p["tf_static_topic"]:
            from tf2_msgs.msg import TFMessage

            self.create_subscription(TFMessage, p["tf_static_topic"], self.tree.add_message, tf_static_qos())
        self.topics = {"scan": p["scan_topic"], "labels": p["labels_topic"]}
        self.create_subscription(StreamEnd, f"{p['labels_topic'].rstrip('/')}/end", self._on_labels_end, control_qos())
        self.connect_inputs([JoinInput(self.topics["scan"], Scan), JoinInput(self.topics["labels"], PointLabels)])
        self.get_logger().info(f"{', '.join(self.cameras.feeds)} refine {self.topics['labels']} -> {self.output_topic}")

    def _live_transform(self, frame_id: str) -> np.ndarray | None:
        """T_base_camera from the robot's /tf_static (None until it has the camera's frame)."""
        if frame_id not in self.tree or self.base_frame not in self.tree:
            return None
        return self.tree.lookup(self.base_frame, frame_id)

    def _on_labels_end(self, msg: StreamEnd) -> None:
        # the segmentation's failed frames are passed on to the writer's account (run.json)
        self.upstream_failed = dict(zip(msg.topics, msg.counts, strict=True)).get(StreamEnd.FAILED_FRAMES, 0)

    def process(self, frame: JoinedFrame) -> list[PointLabels]:
        scan, labels = frame.one(self.topics["scan"]), frame.one(self.topics["labels"])
        try:
            xyz = np.asarray(xyz_of(pointcloud2_to_array(scan.cloud, self.topics["scan"])), dtype=np.float64)
        except PointCloudError as error:
            self.get_logger().error(f"frame {frame.index}: {error}; its LiDAR labels passed on")
            return [labels]
        stamp = int(scan.header.stamp.sec) * 1_000_000_000 + int(scan.header.stamp.nanosec)
        values = as_u32(labels.labels)
        if len(values) != len(xyz):
            self.get_logger().error(f"frame {frame.index}: topic '{self.topics['labels']}', field 'labels': "
                                    f"{len(values)} labels for {len(xyz)} points; passed on unrefined")
            return [labels]
        refined = self.cameras.refine(frame.index, stamp, xyz, pose_msg_to_matrix(scan.pose), values)
        for problem in self.cameras.problems[self.problems_logged:]:
            self.get_logger().warning(problem)
        self.problems_logged = len(self.cameras.problems)
        return [point_labels(labels.header, frame.index, labels.source_topic, refined)]

    def incomplete(self, frame: JoinedFrame) -> tuple[list[PointLabels], str]:
        labels = frame.one(self.topics["labels"])
        if labels is None:
            return [], "no LiDAR labels to pass on"
        return [labels], "its LiDAR labels passed on unrefined (no scan)"

    def finish(self) -> StageReport:
        report = super().finish()
        if self.params["run_dir"]:  # `salt label` merges it into run.json once the writer has written that
            from pathlib import Path

            from salt_camera.camera_params import write_camera_report

            write_camera_report(Path(self.params["run_dir"]), self.cameras)
        return report

    def extra_counts(self) -> dict[str, int]:
        return {StreamEnd.FAILED_FRAMES: int(self.upstream_failed)}

    def summary(self) -> str:
        used = ", ".join(f"{feed.image_topic} {feed.frames_used}" for feed in self.cameras.feeds.values())
        median = self.cameras.summary()["camera_ms_median"]
        return f"end of stream after {self.published} frames; frames refined per camera: {used}; median {median} ms"


def main(argv: list[str] | None = None) -> int:
    return run_node(CameraNode, argv)


if __name__ == "__main__":
    sys.exit(main())
