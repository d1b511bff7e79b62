"""Segmentation node in one process (messages handed to its callbacks, no DDS traffic): a frame whose
segmentation raises still gets labels, once, and the failure is counted for the writer's report."""

import os

import numpy as np
import pytest

N_POINTS = 40
SIZE = 8  # pixels per side of the one pseudo-camera


@pytest.fixture
def ros():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from rclpy.context import Context

    from salt_bringup.domain import DomainLease

    lease = DomainLease()
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    yield context
    rclpy.shutdown(context=context)
    lease.release()


def frame_messages(index: int):
    """Superframe (a 5-voxel bar, half the points on it, half ground), ground labels and one image."""
    from salt_common.pointcloud import structured
    from salt_common.ros_msgs import f32_array, matrix_to_pose, to_ros_pointcloud2, u8_array, u32_array
    from salt_msgs.msg import PointLabels, PseudoImage, Superframe

    centres = np.array([[5.0 + 0.2 * i, 0.0, 0.5] for i in range(5)], np.float32)
    superframe = Superframe()
    superframe.header.frame_id = "base_link"
    superframe.header.stamp.sec = index
    superframe.frame_index = index
    superframe.is_keyframe = index == 0
    superframe.voxel_size_m = 0.2
    voxels = structured(x=centres[:, 0], y=centres[:, 1], z=centres[:, 2],
                        intensity=np.ones(5, np.float32), count=np.full(5, 4, np.uint32))
    superframe.voxels = to_ros_pointcloud2(voxels, superframe.header)
    point_voxel = np.full(N_POINTS, 0xFFFFFFFF, np.uint32)
    point_voxel[: N_POINTS // 2] = np.arange(N_POINTS // 2) % 5
    superframe.point_voxel = u32_array(point_voxel)
    superframe.pose = matrix_to_pose(np.eye(4))
    ground = PointLabels()
    ground.header = superframe.header
    ground.frame_index = index
    ground.labels = u32_array(np.where(point_voxel == 0xFFFFFFFF, 3, 0).astype(np.uint32))
    image = PseudoImage()
    image.header = superframe.header
    image.frame_index = index
    image.camera_index = 0
    image.rgb.height = image.rgb.width = SIZE
    image.rgb.encoding = "rgb8"
    image.rgb.step = SIZE * 3
    image.rgb.data = u8_array(np.zeros(SIZE * SIZE * 3, np.uint8))
    image.depth_m = f32_array(np.zeros(SIZE * SIZE, np.float32))
    image.voxel_index = u32_array(np.full(SIZE * SIZE, 0xFFFFFFFF, np.uint32))
    image.k = [100.0, 0.0, 4.0, 0.0, 100.0, 4.0, 0.0, 0.0, 1.0]
    image.camera_pose = matrix_to_pose(np.eye(4))
    return superframe, ground, image


def test_a_failing_frame_gets_fallback_labels_once(ros, monkeypatch):
    from rclpy.parameter import Parameter

    from salt_common.ros_stage import FAILED_FRAMES_KEY
    from salt_segmentation.segmentation_node import SegmentationNode

    node = SegmentationNode(context=ros, parameter_overrides=[Parameter("cameras", value=1),
                                                              Parameter("window_frames", value=1)])
    sent: list[tuple[int, np.ndarray]] = []
    monkeypatch.setattr(node, "_send", lambda labels, header, index: sent.append((index, labels.copy())))
    push = node.pipeline.push

    def failing_push(frame):
        if frame.frame_index == 2:
            raise ValueError("injected failure")
        return push(frame)

    monkeypatch.setattr(node.pipeline, "push", failing_push)
    for index in range(5):
        superframe, ground, image = frame_messages(index)
        node.on_superframe(superframe)
        node.on_ground(ground)
        node.on_image(image)
    report = node.finish()
    indices = [index for index, _ in sent]
    assert sorted(indices) == [0, 1, 2, 3, 4]  # every frame once, the failed one included
    fallback = dict(sent)[2]
    assert len(fallback) == N_POINTS
    assert (fallback[N_POINTS // 2:] == 3).all() and (fallback[: N_POINTS // 2] == 0).all()  # ground kept
    assert report.extra_counts == {FAILED_FRAMES_KEY: 1} and "FAILED on 1 frames" in report.summary
    node.destroy_node()
