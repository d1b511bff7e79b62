"""Segmentation node in one process (messages handed to its callbacks, no DDS traffic): a frame whose
segmentation raises still gets labels, once, and the failure is counted for the writer's report."""

import numpy as np
import pytest
from param_checks import ros as ros  # the fixture: an rclpy context on a domain of its own

N_POINTS = 40
SIZE = 8  # pixels per side of the one pseudo-camera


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
    image.camera_count = 1  # the segmentation waits for as many images as the renderer says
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

    from salt_msgs.msg import StreamEnd
    from salt_segmentation.segmentation_node import SegmentationNode

    node = SegmentationNode(context=ros, parameter_overrides=[Parameter("fusion.window_frames", value=1)])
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
    assert report.extra_counts == {StreamEnd.FAILED_FRAMES: 1} and "FAILED on 1 frames" in report.summary
    node.destroy_node()


def rendered_block_frame(index: int):
    """A wall of 6 x 6 voxels 6 m ahead, seen by one 32 x 32 pseudo-camera at the base origin (every voxel
    visible): the superframe, the ground labels (half the points ground) and the real render of the wall."""
    from salt_alignment.render import PinholeCamera, render_voxels
    from salt_common.ros_msgs import f32_array, matrix_to_pose, u8_array, u32_array

    superframe, ground, image = frame_messages(index)
    from salt_common.pointcloud import structured
    from salt_common.ros_msgs import to_ros_pointcloud2

    grid = np.stack(np.meshgrid(np.arange(1), np.arange(6), np.arange(6), indexing="ij"), axis=-1).reshape(-1, 3)
    centres = (np.array([6.0, -0.5, 0.0]) + 0.2 * grid).astype(np.float32)
    superframe.voxels = to_ros_pointcloud2(structured(x=centres[:, 0], y=centres[:, 1], z=centres[:, 2],
                                                      intensity=np.linspace(0, 1, len(centres), dtype=np.float32),
                                                      count=np.full(len(centres), 4, np.uint32)), superframe.header)
    point_voxel = np.full(N_POINTS, 0xFFFFFFFF, np.uint32)
    point_voxel[: N_POINTS // 2] = np.arange(N_POINTS // 2) * 3 % len(centres)
    superframe.point_voxel = u32_array(point_voxel)
    pose = np.eye(4)
    pose[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # optical z forward = base x
    k = np.array([[30.0, 0, 16], [0, 30.0, 16], [0, 0, 1]])
    rng = np.random.default_rng(index)
    render = render_voxels(centres, 0.2, PinholeCamera(k, pose, 32, 32),
                           colours=rng.integers(0, 255, (len(centres), 3), dtype=np.uint8))
    image.rgb.height = image.rgb.width = 32
    image.rgb.step = 32 * 3
    image.rgb.data = u8_array(render.rgb)
    image.depth_m = f32_array(render.depth.ravel())
    image.voxel_index = u32_array(render.voxel_index.ravel())
    image.k = [float(v) for v in k.ravel()]
    image.camera_pose = matrix_to_pose(pose)
    return superframe, ground, image


@pytest.mark.parametrize("backend", ["watershed", "sam2"])
def test_node_labels_a_prompted_object_with_either_backend(ros, monkeypatch, backend):
    """The node end to end on rendered pseudo-images: prompts found on the block, projected into the image,
    segmented, unprojected. SAM2 runs its real video path on CPU with a randomly initialised tiny model
    (no weights here; a mask threshold far below any logit makes every tracked object's mask the whole
    image, so the test checks the plumbing, not the model)."""
    from rclpy.parameter import Parameter

    from salt_segmentation.segmentation_node import SegmentationNode

    overrides = [Parameter("fusion.window_frames", value=2),
                 Parameter("prompts.fine_min_samples", value=5), Parameter("prompts.coarse_min_samples", value=5),
                 Parameter("backend", value=backend)]
    if backend == "sam2":
        overrides += [Parameter("sam2.allow_random_weights", value=True), Parameter("sam2.device", value="cpu"),
                      Parameter("sam2.image_size_px", value=64), Parameter("sam2.mask_threshold", value=-1e9)]
    node = SegmentationNode(context=ros, parameter_overrides=overrides)
    sent: list[tuple[int, np.ndarray]] = []
    monkeypatch.setattr(node, "_send", lambda labels, header, index: sent.append((index, labels.copy())))
    for index in range(4):
        for message in rendered_block_frame(index):
            {"Superframe": node.on_superframe, "PointLabels": node.on_ground,
             "PseudoImage": node.on_image}[type(message).__name__](message)
    prompted = set(node.pipeline.keyframe_prompts.object_ids.tolist())
    report = node.finish()
    assert sorted(i for i, _ in sent) == [0, 1, 2, 3] and not any(report.extra_counts.values())
    for _, labels in sent:
        assert len(labels) == N_POINTS and (labels[N_POINTS // 2:] == 3).all()  # ground ids kept
        objects = labels[: N_POINTS // 2]
        # the wall: one object, the prompted one (found by the masks, not a leftover cluster's fresh id)
        assert (objects > 0).all() and set(np.unique(objects).tolist()) <= prompted and len(prompted) == 1
    assert node.pipeline.stats["prompts"] > 0
    node.destroy_node()


def test_sam2_backend_needs_a_checkpoint_or_says_so(ros):
    from rclpy.parameter import Parameter

    from salt_segmentation.segmentation_node import SegmentationNode

    with pytest.raises(ValueError, match=r"'segmentation\.sam2\.checkpoint' is empty"):
        SegmentationNode(context=ros, parameter_overrides=[Parameter("backend", value="sam2")])
    with pytest.raises(ValueError, match=r"'segmentation\.sam2\.image_size_px': .*multiple of 16"):
        SegmentationNode(context=ros, parameter_overrides=[Parameter("backend", value="sam2"),
                                                           Parameter("sam2.allow_random_weights", value=True),
                                                           Parameter("sam2.image_size_px", value=100)])


def test_an_old_flat_parameter_name_is_refused_with_its_nested_name(ros):
    from rclpy.parameter import Parameter

    from salt_common.params import ParameterValueError, refuse_unknown_parameters
    from salt_segmentation.segmentation_node import SegmentationNode

    node = SegmentationNode(context=ros, parameter_overrides=[Parameter("use_4d_nms", value=False)])
    hint = r"'segmentation\.use_4d_nms' \(did you mean 'fusion\.use_4d_nms'\?\)"
    with pytest.raises(ParameterValueError, match=hint):
        refuse_unknown_parameters(node)
    node.destroy_node()
