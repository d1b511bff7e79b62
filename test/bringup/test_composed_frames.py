"""The composed stages on frames in memory (``salt_bringup.composed.label_frames``, what benchmarks and
quality checks use instead of a second chain): on a short simulated campus sequence every point of every
frame of every LiDAR gets a label, ground and objects both."""

import numpy as np

from salt_bringup.composed import label_frames
from salt_segmentation.label_space import LabelSpace
from salt_sim.bag_output import merged_scan
from salt_sim.simulate import simulate


def test_every_point_of_every_frame_is_labelled_on_a_simulated_campus_sequence():
    frames = [(f.index, *merged_scan(f), f.pose) for f in simulate("campus", "campus_rig", 8, seed=3, density=0.1)]
    assert len({s.name for s in simulate("campus", "campus_rig", 1, seed=3, density=0.1).__next__().sensors}) == 3
    overrides = {"segmentation": {"fusion": {"window_frames": 3}},
                 "pseudo_camera": {"cameras": 2, "image_width_px": 320, "image_height_px": 240}}
    labelled = label_frames(((i, xyzi[:, :3], xyzi[:, 3], pose) for i, xyzi, _, pose in frames), overrides)
    assert [lf.frame_index for lf in labelled] == [f[0] for f in frames]
    space = LabelSpace()
    for lf, (_, xyzi, _, _) in zip(labelled, frames, strict=True):
        assert lf.labels.shape == (len(xyzi),)
        assert (lf.labels != 0).all()
    all_labels = np.concatenate([lf.labels for lf in labelled])
    assert space.is_ground(all_labels).any() and space.is_object(all_labels).any()


def test_the_same_frames_give_the_same_labels_twice():
    frames = [(f.index, *merged_scan(f), f.pose) for f in simulate("urban", "vlp16", 5, seed=5, density=0.2)]
    inputs = [(i, xyzi[:, :3], xyzi[:, 3], pose) for i, xyzi, _, pose in frames]
    overrides = {"segmentation": {"fusion": {"window_frames": 2}}, "pseudo_camera": {"cameras": 2}}
    first, second = label_frames(inputs, overrides), label_frames(inputs, overrides)
    assert [a.frame_index for a in first] == [b.frame_index for b in second] == [f[0] for f in frames]
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a.labels, b.labels)
