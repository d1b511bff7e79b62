"""The camera stage's ROS parameters (section ``camera``) and the stage built from them (no rclpy: the
composed runner and the camera node both read them)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from salt_common import topics as graph_topics
from salt_common.config import config_from_params, param_specs
from salt_common.params import ParamSpec
from salt_common.transforms import transforms_by_key

from .camera_stage import CameraFeed, CameraStage
from .frame_refine import CameraStageConfig

__all__ = ["CAMERA_REPORT", "NODE_PARAMS", "PARAMS", "camera_extrinsics", "camera_stage_from_values", "camera_topics",
           "write_camera_report"]

CAMERA_REPORT = "camera.json"  # the camera node's report in the run folder, merged into run.json

NODE_PARAMS = [
    ParamSpec("image_topics", [""], "camera image topics (sensor_msgs/Image or CompressedImage); [''] = no camera"),
    ParamSpec("image_types", [""], "message type of each image topic (sensor_msgs/msg/Image or CompressedImage)"),
    ParamSpec("info_topics", [""], "the CameraInfo topic of each image topic"),
    ParamSpec("camera_extrinsics", [0.0], "each camera's optical frame in the base frame: 7 numbers "
              "[x, y, z, qx, qy, qz, qw] per camera, from the bag's /tf_static; [0.0] = read /tf_static live"),
    ParamSpec("tf_static_topic", "/tf_static", "where a live robot's camera transforms come from"),
    ParamSpec("base_frame", "base_link", "the odometry's base frame (the frame of the merged cloud)"),
    ParamSpec("scan_topic", graph_topics.SCAN, "merged clouds with their poses (odometry)"),
    ParamSpec("labels_topic", graph_topics.LIDAR_ONLY_LABELS, "the LiDAR path's labels of the merged clouds"),
    ParamSpec("output_topic", graph_topics.LABELS, "the labels refined by the cameras (the writer reads them)"),
    ParamSpec("run_dir", "", "the run folder: the node leaves its report there (camera.json) for run.json"),
    ParamSpec("end_timeout_s", 120.0, "after the end of stream, how long to wait for inputs in flight, s",
              min_value=0.0, max_value=3600.0),
]
PARAMS = param_specs(CameraStageConfig) + NODE_PARAMS


def camera_topics(values: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(image topic, image type, info topic) of each camera the parameters name."""
    images = [t for t in values["image_topics"] if t]
    types, infos = list(values["image_types"]), list(values["info_topics"])
    if len(types) != len(images) or len(infos) != len(images):
        raise ValueError(f"parameters 'camera.image_topics' ({len(images)}), 'camera.image_types' ({len(types)}) "
                         f"and 'camera.info_topics' ({len(infos)}) must name one entry per camera")
    return list(zip(images, types, infos, strict=True))


def camera_extrinsics(values: dict[str, Any]) -> dict[str, np.ndarray]:
    """image topic -> T_base_camera (4x4) from ``camera_extrinsics`` ({}: none given)."""
    images = [t for t in values["image_topics"] if t]
    return transforms_by_key(images, list(values["camera_extrinsics"]), "camera.camera_extrinsics", "camera")


def camera_stage_from_values(values: dict[str, Any], live_transforms: Any = None) -> CameraStage | None:
    """The stage of the parameter values (None without a camera). The transforms come from
    ``camera_extrinsics``, else from ``live_transforms(frame_id)`` (T_base_camera, e.g. the robot's
    /tf_static), else the camera waits."""
    cameras = camera_topics(values)
    if not cameras:
        return None
    config: CameraStageConfig = config_from_params(CameraStageConfig, values)
    config.validate()
    given = camera_extrinsics(values)

    def camera_from_base(image_topic: str, frame_id: str) -> np.ndarray | None:
        base_camera = given.get(image_topic)
        if base_camera is None and live_transforms is not None:
            base_camera = live_transforms(frame_id)
        return None if base_camera is None else np.linalg.inv(base_camera)

    feeds = [CameraFeed(image, info) for image, _, info in cameras]
    return CameraStage(feeds, config, camera_from_base)


def write_camera_report(run_dir: Path, cameras: CameraStage) -> None:
    """``RUN/camera.json``: what the camera node did (run.json takes it in once the writer wrote it)."""
    report = {**cameras.summary(), "problems": list(cameras.problems),
              "cameras_of_frame": {str(index): used for index, used in cameras.cameras_of_frame.items()}}
    (run_dir / CAMERA_REPORT).write_text(json.dumps(report, indent=1))
