"""End to end on a tiny synthetic street: prompts -> render -> watershed -> Algorithm 2 -> 4D NMS/smoothing
-> per-point labels. Objects get one id each, the same id in every frame, across a keyframe change."""

import numpy as np
from seg_scenes import VOXEL, box_voxels, pose, to_base

from salt_alignment.render import render_voxels
from salt_alignment.rig import PseudoCameraRig, RigGeometry, ground_frame
from salt_common.wire import NO_VOXEL
from salt_segmentation.label_space import frame_point_labels
from salt_segmentation.pipeline import PipelineConfig, RenderedView, SuperframeInput, ZeroShotSegmentation
from salt_segmentation.superframe_fusion import FusionConfig


def street() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    def car(lo: tuple, hi: tuple) -> np.ndarray:  # no underside: a LiDAR never sees it
        shell = box_voxels(lo, hi)
        return shell[shell[:, 2] > lo[2] + VOXEL]

    objects = [
        car((8.0, -5.0, 0.2), (12.5, -3.2, 1.7)),
        car((16.0, -5.0, 0.2), (20.5, -3.2, 1.6)),
        car((14.0, 3.0, 0.2), (18.0, 4.8, 1.5)),
        box_voxels((9.0, 4.0, 0.0), (9.4, 4.4, 5.0), solid=True),  # pole
        box_voxels((2.0, 9.0, 0.0), (26.0, 9.2, 5.0), solid=True),  # facade
    ]
    centres = np.concatenate(objects)
    truth = np.repeat(np.arange(1, len(objects) + 1), [len(o) for o in objects])
    intensity = np.array([0.0, 0.8, 0.7, 0.75, 0.55, 0.35])[truth]
    return centres, truth, intensity


def run_street(threads: int = 1) -> tuple[list, ZeroShotSegmentation]:
    world, truth, intensity = street()
    geometry = RigGeometry(n_cameras=4, width=320, height=240, fx=210.0, fy=210.0, distance=12.0)
    rig = PseudoCameraRig.build(geometry, t=6.0, alpha=np.deg2rad(25.0))
    cameras = rig.cameras(ground_frame(np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), 0.0, np.array([8.0, 0, 0])),
                          6.0, np.deg2rad(25.0))
    grey = np.repeat((intensity * 255).astype(np.uint8)[:, None], 3, axis=1)
    config = PipelineConfig(fusion=FusionConfig(window_frames=2), threads=threads)
    pipeline = ZeroShotSegmentation(config)
    finals = []
    n_frames = 8
    for t in range(n_frames):
        frame_pose = pose(0.5 * t, 0.0, 0.0, 2.0 * t)
        centres = to_base(world, frame_pose)
        views = []
        for cam in cameras:
            r = render_voxels(centres, VOXEL, cam, grey)
            views.append(RenderedView(r.rgb, r.depth, r.voxel_index, cam.k, cam.pose))
        frame = SuperframeInput(t, t % 4 == 0, centres, VOXEL, frame_pose, views, counts=np.full(len(centres), 5))
        finals += pipeline.push(frame)
    finals += pipeline.flush()
    return finals, pipeline


def test_pipeline_labels_objects_consistently_over_frames():
    world, truth, _ = street()
    n_frames = 8
    finals, pipeline = run_street()
    assert [f.frame_index for f in finals] == list(range(n_frames))
    assert pipeline.stats["keyframes"] == 2 and pipeline.stats["objects"] == 10

    chosen = {}
    for obj in np.unique(truth):
        labels = np.concatenate([f.voxel_labels[truth == obj] for f in finals])
        ids, counts = np.unique(labels, return_counts=True)
        chosen[int(obj)] = int(ids[np.argmax(counts)])
        assert chosen[obj] != 0
        # one id covers the object in every frame, also after the keyframe change at frame 4 (voxels no
        # camera sees and label growth does not reach stay unlabelled; the writer fills those points)
        assert (labels == chosen[obj]).mean() > 0.9, obj
        for f in finals:
            assert (f.voxel_labels[truth == obj] == chosen[obj]).mean() > 0.75, (obj, f.frame_index)
            assert set(np.unique(f.voxel_labels[truth == obj]).tolist()) <= {0, chosen[obj]}
    assert len(set(chosen.values())) == len(chosen)  # distinct objects, distinct ids

    # per-point labels of the last frame: object points through the superframe voxels, ground points from
    # the ground clusterer, every point labelled
    last = finals[-1]
    n_ground = 50
    point_voxel = np.concatenate([np.arange(len(world), dtype=np.uint32), np.full(n_ground, NO_VOXEL)])
    ground = np.concatenate([np.zeros(len(world), np.uint32), np.full(n_ground, 4, np.uint32)])
    labels = frame_point_labels(point_voxel, last.voxel_labels, ground)
    assert (labels != 0).all()
    assert (labels[len(world):] == 4).all()


def test_cameras_segmented_on_threads_give_the_same_labels():
    one, _ = run_street(threads=1)
    two, pipeline = run_street(threads=2)
    assert pipeline.threads.threads == 2
    assert [f.frame_index for f in two] == [f.frame_index for f in one]
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a.voxel_labels, b.voxel_labels)
