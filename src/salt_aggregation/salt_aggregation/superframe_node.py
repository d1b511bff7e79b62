"""Superframe node: split Scans in, salt_msgs/Superframe out (keyframes + voxelised windows).

The superframe of frame t goes out once frame t + floor(sn/2) has arrived; at the end of
stream the tail is flushed with shorter windows, then `<output>/end` is published.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from salt_aggregation.superframe import Superframe, SuperframeBuilder, SuperframeConfig
from salt_common import topics as graph_topics
from salt_common.config import config_from_params, param_specs, validated
from salt_common.params import ParamSpec
from salt_common.pointcloud import (
    PointCloudError,
    field_as,
    pointcloud2_to_array,
    structured,
    xyz_of,
)
from salt_common.ros_msgs import matrix_to_pose, to_ros_pointcloud2, u32_array
from salt_common.ros_stage import StageNode, run_node
from salt_common.transforms import pose_msg_to_matrix
from salt_msgs.msg import Scan
from salt_msgs.msg import Superframe as SuperframeMsg

OBJECT = 0  # value of the Scan's 'ground' field on object points

# The stage's parameters come from SuperframeConfig's knobs; these few are the node's own.
NODE_PARAMS = [
    ParamSpec("input_topic", graph_topics.SCAN_SPLIT, "salt_msgs/Scan with the uint8 field 'ground'"),
    ParamSpec("output_topic", graph_topics.SUPERFRAME, "salt_msgs/Superframe output"),
    ParamSpec("end_timeout_s", 30.0, "after the end of stream, how long to wait for scans still in "
              "flight before flushing", min_value=0.0, max_value=3600.0),
]
PARAMS = param_specs(SuperframeConfig) + NODE_PARAMS


def stage_config(values: dict[str, Any]) -> SuperframeConfig:
    """Superframe config from validated parameter values; ValueError names a bad one."""
    return validated(config_from_params(SuperframeConfig, values), "superframe parameters")


def to_message(superframe: Superframe) -> SuperframeMsg:
    header = superframe.meta
    msg = SuperframeMsg()
    msg.header = header
    msg.frame_index = superframe.frame_index
    msg.is_keyframe = superframe.is_keyframe
    msg.keyframe_index = superframe.keyframe_index
    msg.member_frames = u32_array(np.asarray(superframe.member_frames))
    msg.voxel_size_m = float(superframe.voxel_size_m)
    voxels = superframe.voxels
    msg.voxels = to_ros_pointcloud2(structured(
        x=voxels.centres[:, 0], y=voxels.centres[:, 1], z=voxels.centres[:, 2],
        intensity=voxels.intensity, count=voxels.count), header)
    msg.point_voxel = u32_array(superframe.centre_point_voxel)
    msg.pose = matrix_to_pose(superframe.pose)
    return msg


class SuperframeNode(StageNode):
    input_type, output_type = Scan, SuperframeMsg
    noun = "scans"

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("superframe", PARAMS, **node_kwargs)
        self.builder = SuperframeBuilder(stage_config(self.params))
        self.keyframes = 0
        self.connect()
        self.get_logger().info(f"{self.input_topic} -> {self.output_topic} "
                               f"(sn={self.params['window_frames']}, voxel {self.params['voxel_size_m']} m)")

    def process(self, msg: Scan) -> list[SuperframeMsg] | None:
        try:
            points = pointcloud2_to_array(msg.cloud, self.input_topic)
            is_object = field_as(points, "ground", np.uint8, self.input_topic, kinds="u") == OBJECT
            xyz = xyz_of(points, self.input_topic)
            intensity = field_as(points, "intensity", np.float32, self.input_topic)
            if not msg.pose_valid:
                self.get_logger().warning(f"frame {msg.frame_index}: pose not valid; using it anyway")
            completed = self.builder.push(msg.frame_index, pose_msg_to_matrix(msg.pose), xyz, intensity,
                                          is_object, meta=msg.header)
        except (PointCloudError, ValueError) as error:
            self.get_logger().error(f"frame {msg.frame_index}: {error}; scan left out")
            return None
        return [to_message(superframe) for superframe in completed]

    def published_hook(self, msg: SuperframeMsg) -> None:
        self.keyframes += int(msg.is_keyframe)

    def flush(self) -> list[SuperframeMsg]:
        return [to_message(superframe) for superframe in self.builder.flush()]  # the tail, shorter windows

    def summary(self) -> str:
        return f"end of stream after {self.published} superframes ({self.keyframes} keyframes)"


def main(argv: list[str] | None = None) -> int:
    return run_node(SuperframeNode, argv)


if __name__ == "__main__":
    sys.exit(main())
