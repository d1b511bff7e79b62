"""Pseudo-camera node: /salt/superframe -> one salt_msgs/PseudoImage per camera on
/salt/pseudo_image, and sensor_msgs/Image views for RViz/Foxglove (salt_common.ros_stage.StageNode)."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from sensor_msgs.msg import Image

from salt_alignment.pictures import save_keyframe_picture
from salt_alignment.pseudo_camera import PseudoCameraConfig, PseudoCameraStage, View
from salt_common import topics as graph_topics
from salt_common.config import config_from_params, param_specs
from salt_common.params import ParamSpec
from salt_common.pointcloud import PointCloudError, field_as, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import f32_array, matrix_to_pose, pose_msg_to_matrix, u8_array, u32_array
from salt_common.ros_stage import StageNode, data_qos, median_ms, run_node
from salt_msgs.msg import PseudoImage, Superframe

# The stage's parameters come from PseudoCameraConfig's knobs; these few are the node's own.
NODE_PARAMS = [
    ParamSpec("input_topic", graph_topics.SUPERFRAME, "superframes to render"),
    ParamSpec("output_topic", graph_topics.PSEUDO_IMAGE, "one salt_msgs/PseudoImage per camera and superframe"),
    ParamSpec("pictures_dir", "", "folder for PNG pictures of the first keyframes' pseudo-images (the "
              "report shows them); empty = none"),
    ParamSpec("pictures_keyframes", 3, "keyframes saved as pictures", min_value=0, max_value=1000),
    ParamSpec("image_cameras", [0], "cameras also published as sensor_msgs/Image on <output>/cam<i>/rgb"),
    ParamSpec("end_timeout_s", 60.0, "after the end of stream, how long to wait for superframes in flight, s",
              min_value=0.0, max_value=3600.0),
]
PARAMS = param_specs(PseudoCameraConfig) + NODE_PARAMS


class PseudoCameraNode(StageNode):
    input_type, output_type, noun = Superframe, PseudoImage, "superframes"
    burst_output = True  # eight images per superframe

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("pseudo_camera", PARAMS, **node_kwargs)
        self.stage = PseudoCameraStage(config_from_params(PseudoCameraConfig, self.params))
        self.frames_out = 0
        self.pictures = 0
        self.image_pubs = {i: self.create_publisher(Image, f"{self.output_topic}/cam{i}/rgb", data_qos(4))
                           for i in self.params["image_cameras"]}
        self.connect()

    def process(self, superframe: Superframe) -> list[PseudoImage]:
        try:
            voxels = pointcloud2_to_array(superframe.voxels, self.input_topic)
            centres = xyz_of(voxels, self.input_topic).astype(np.float64)
            intensity = field_as(voxels, "intensity", np.float32, self.input_topic)
        except PointCloudError as error:
            self.get_logger().error(f"frame {superframe.frame_index}: {error}; rendered empty")
            centres, intensity = np.zeros((0, 3)), np.zeros(0, np.float32)
        views = self.stage.process(centres, intensity, float(superframe.voxel_size_m),
                                   pose_msg_to_matrix(superframe.pose), bool(superframe.is_keyframe))
        self.frames_out += 1
        if superframe.is_keyframe and self.params["pictures_dir"] and self.pictures < self.params["pictures_keyframes"]:
            self.pictures += 1
            save_keyframe_picture(self.params["pictures_dir"], superframe.frame_index, [v.rgb for v in views])
        return [self._message(superframe, view, len(views)) for view in views]

    def _message(self, superframe: Superframe, view: View, camera_count: int) -> PseudoImage:
        msg = PseudoImage()
        msg.header.stamp = superframe.header.stamp
        msg.header.frame_id = f"pseudo_camera_{view.camera_index}"
        msg.frame_index = superframe.frame_index
        msg.camera_index = view.camera_index
        msg.camera_count = camera_count
        msg.rgb = self._image(view.rgb, msg.header)
        msg.voxel_index = u32_array(view.render.voxel_index.reshape(-1))
        msg.depth_m = f32_array(view.render.depth.reshape(-1))
        msg.k = [float(v) for v in view.camera.k.reshape(-1)]
        msg.camera_pose = matrix_to_pose(view.camera.pose)
        return msg

    def published_hook(self, msg: PseudoImage) -> None:
        image_pub = self.image_pubs.get(msg.camera_index)
        if image_pub is not None and image_pub.get_subscription_count():  # for a viewer only
            image_pub.publish(msg.rgb)

    @staticmethod
    def _image(rgb: np.ndarray, header) -> Image:
        image = Image()
        image.header = header
        image.height, image.width = int(rgb.shape[0]), int(rgb.shape[1])
        image.encoding = "rgb8"
        image.step = image.width * 3
        image.data = u8_array(rgb)
        return image

    def frames_done(self) -> int:
        return self.frames_out  # the output topic counts images, the StreamEnd's frames superframes

    def summary(self) -> str:
        return f"end of stream after {self.frames_out} superframes; median {median_ms(self.stage_ms):.1f} ms"


def main(argv: list[str] | None = None) -> int:
    return run_node(PseudoCameraNode, argv)


if __name__ == "__main__":
    sys.exit(main())
