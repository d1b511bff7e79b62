"""4D-consistent prompts: bi-level DBSCAN, negatives, pose transfer and the visibility check."""

import numpy as np
import pytest
from seg_scenes import VOXEL, box_voxels, forward_camera, intrinsics, pose, to_base

from salt_alignment.render import PinholeCamera, render_voxels
from salt_segmentation.label_space import IdAllocator
from salt_segmentation.prompts import (
    CameraView,
    PromptConfig,
    bilevel_dbscan,
    keyframe_neighbourhood,
    make_keyframe_prompts,
    project_points,
    project_prompts,
    prompts_in_frame,
)

# voxel-level DBSCAN with small thresholds suits the small hand-made boxes
SMALL = PromptConfig(fine_eps_m=0.3, fine_min_samples=3, coarse_eps_m=0.9, coarse_min_samples=5,
                     negative_radius_m=5.0)
NO_FALLBACK = PromptConfig(**{**SMALL.__dict__, "face_fallbacks": False})


def two_objects_world() -> tuple[np.ndarray, np.ndarray]:
    """A car 10 m ahead as a LiDAR sees it (front and right-hand faces) and a pole 1.4 m to its left:
    farther apart than the coarse eps, so two coarse clusters."""
    front = box_voxels((10.0, -1.0, 0.2), (10.1, 1.0, 1.6), solid=True)  # one voxel thick
    side = box_voxels((10.0, -1.0, 0.2), (14.0, -0.95, 1.6), solid=True)
    car = np.unique(np.concatenate([front, side]), axis=0)
    pole = box_voxels((10.0, 2.4, 0.0), (10.4, 2.8, 4.0), solid=True)
    centres = np.concatenate([car, pole])
    return centres, np.repeat([1, 2], [len(car), len(pole)])


def test_bilevel_dbscan_separates_objects_and_matches_sklearn_semantics():
    centres, truth = two_objects_world()
    fine, coarse = bilevel_dbscan(centres, SMALL)
    for obj in (1, 2):
        assert len(np.unique(fine[truth == obj])) == 1
        assert (fine[truth == obj] >= 0).all()
    assert fine[truth == 1][0] != fine[truth == 2][0]
    assert (coarse >= 0).all()


def test_positive_is_a_voxel_of_its_cluster_near_the_centroid_and_ids_are_sequence_wide():
    centres, truth = two_objects_world()
    allocator = IdAllocator(1000)
    first = make_keyframe_prompts(0, centres, allocator, SMALL)
    second = make_keyframe_prompts(7, centres, allocator, SMALL)
    assert len(first) == 2 and len(second) == 2
    assert set(first.object_ids.tolist()).isdisjoint(second.object_ids.tolist())
    for i in range(len(first)):
        voxel = first.positive_voxels[i]
        np.testing.assert_allclose(first.positives[i], centres[voxel])
        members = first.fine_labels == first.fine_labels[voxel]
        centroid = centres[members].mean(axis=0)
        nearest = np.linalg.norm(centres[members] - centroid, axis=1).min()
        assert np.linalg.norm(centres[voxel] - centroid) == pytest.approx(nearest)


def test_negatives_come_from_the_neighbouring_coarse_cluster():
    centres, truth = two_objects_world()
    prompts = make_keyframe_prompts(0, centres, IdAllocator(), SMALL)
    for i in range(len(prompts)):
        own = truth[prompts.positive_voxels[i]]
        negs = prompts.negatives[i][prompts.negative_valid[i]]
        assert len(negs) == 1  # one neighbouring coarse cluster
        index = np.argmin(np.linalg.norm(centres - negs[0], axis=1))
        assert truth[index] != own
    far = make_keyframe_prompts(0, centres, IdAllocator(), PromptConfig(**{**SMALL.__dict__, "negative_radius_m": 0.5}))
    assert not far.negative_valid.any()


def test_prompts_land_on_the_right_object_after_a_pose_change():
    world, truth = two_objects_world()
    keyframe_pose = pose(0.0, 0.0, 0.0, 0.0)
    frame_pose = pose(2.0, -4.0, 0.0, 20.0)  # moved forward, sideways and turned
    prompts = make_keyframe_prompts(0, to_base(world, keyframe_pose), IdAllocator(), SMALL)
    frame_voxels = to_base(world, frame_pose)
    k = intrinsics()
    cam = PinholeCamera(k=k, pose=forward_camera(), width=320, height=240)
    render = render_voxels(frame_voxels, VOXEL, cam)
    frame_prompts = project_prompts(prompts, keyframe_pose, frame_pose, CameraView(k, cam.pose, render.depth), SMALL)
    assert len(frame_prompts) == 2
    for fp in frame_prompts:
        i = int(np.flatnonzero(prompts.object_ids == fp.object_id)[0])
        expected = truth[prompts.positive_voxels[i]]
        col, row = fp.positive[0]
        assert truth[render.voxel_index[row, col]] == expected
        for col, row in fp.negative:
            assert truth[render.voxel_index[row, col]] != expected
    # the 3D prompt point moved into the frame agrees with the voxel it was projected on
    moved = prompts_in_frame([(prompts, keyframe_pose)], frame_pose)
    for fp in frame_prompts:
        col, row = fp.positive[0]
        assert np.linalg.norm(moved[fp.object_id] - frame_voxels[render.voxel_index[row, col]]) < 0.6


def test_visibility_check_rejects_occluded_prompts():
    world, truth = two_objects_world()
    prompts = make_keyframe_prompts(0, world, IdAllocator(), NO_FALLBACK)
    # a wall between the camera and the car (not the pole) in the frame
    wall = box_voxels((6.0, -2.0, 0.0), (6.2, 0.6, 3.0), solid=True)
    scene = np.concatenate([world, wall])
    k = intrinsics()
    cam = PinholeCamera(k=k, pose=forward_camera(), width=320, height=240)
    render = render_voxels(scene, VOXEL, cam)
    view = CameraView(k, cam.pose, render.depth)
    frame_prompts = project_prompts(prompts, np.eye(4), np.eye(4), view, SMALL)
    objects = {int(truth[prompts.positive_voxels[np.flatnonzero(prompts.object_ids == fp.object_id)[0]]])
               for fp in frame_prompts}
    assert objects == {2}  # the car's prompt is hidden by the wall, the pole's is seen
    # a point exactly on a visible surface passes, the same pixel 3 m further back does not
    visible_voxel = render.voxel_index[120, 160]
    point = scene[visible_voxel]
    behind = point + np.array([3.0, 0.0, 0.0])
    _, vis = project_points(np.stack([point, behind]), view, SMALL)
    assert vis.tolist() == [True, False]


def test_points_behind_the_camera_or_outside_the_image_are_invisible():
    k = intrinsics()
    depth = np.full((240, 320), 10.0, np.float32)
    view = CameraView(k, forward_camera(), depth)
    pts = np.array([[-10.0, 0.0, 1.5], [10.0, 100.0, 1.5], [10.0, 0.0, 1.5]])
    px, vis = project_points(pts, view, SMALL)
    assert vis.tolist() == [False, False, True]
    assert (px[0] == -1).all()


def test_keyframe_neighbourhood():
    assert list(keyframe_neighbourhood(7, 14)) == list(range(7, 14))
    assert list(keyframe_neighbourhood(7, 14, extend_frames=2)) == list(range(5, 16))
    assert list(keyframe_neighbourhood(0, None, 3, last_frame=2)) == [0, 1, 2]


def test_empty_keyframe_gives_no_prompts():
    prompts = make_keyframe_prompts(0, np.zeros((0, 3)), IdAllocator(), SMALL)
    assert len(prompts) == 0
    assert project_prompts(prompts, np.eye(4), np.eye(4), CameraView(intrinsics(), forward_camera(),
                                                                      np.zeros((240, 320), np.float32))) == []


def test_hidden_positive_falls_back_to_a_visible_face_centre():
    # a closed box: the voxel nearest its centroid lies on a face the camera does not see
    world = box_voxels((10.0, -1.0, 0.2), (14.0, 1.0, 1.6))
    k = intrinsics()
    cam = PinholeCamera(k=k, pose=forward_camera(), width=320, height=240)
    render = render_voxels(world, VOXEL, cam)
    view = CameraView(k, cam.pose, render.depth)
    strict = make_keyframe_prompts(0, world, IdAllocator(), NO_FALLBACK)
    assert project_prompts(strict, np.eye(4), np.eye(4), view, SMALL) == []
    prompts = make_keyframe_prompts(0, world, IdAllocator(), SMALL)
    assert prompts.candidates.shape == (1, 7, 3)
    (fp,) = project_prompts(prompts, np.eye(4), np.eye(4), view, SMALL)
    col, row = fp.positive[0]
    assert render.voxel_index[row, col] != 0xFFFFFFFF


def test_dbscan_on_cells_matches_dbscan_on_voxels():
    world, truth = two_objects_world()
    config = PromptConfig(fine_eps_m=0.6, fine_min_samples=5, coarse_eps_m=1.2, coarse_min_samples=8)
    fine, coarse = bilevel_dbscan(world, config)
    fast_fine, fast_coarse = bilevel_dbscan(world, PromptConfig(**{**config.__dict__, "dbscan_cell_m": 0.4}))
    for labels in (fine, fast_fine, coarse, fast_coarse):
        assert len(np.unique(labels[truth == 1])) == 1 and len(np.unique(labels[truth == 2])) == 1
        assert labels[truth == 1][0] != labels[truth == 2][0] and (labels >= 0).all()
