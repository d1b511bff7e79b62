"""One id space for ground and objects; every point of a frame gets a label."""

import numpy as np
import pytest

from salt_common.wire import FIRST_OBJECT_ID, NO_VOXEL, UNCLUSTERED_GROUND_ID, UNSEGMENTED_OBJECT_ID
from salt_segmentation.label_space import (
    IdAllocator,
    LabelSpace,
    fill_from_nearest,
    frame_point_labels,
)


def test_allocator_never_repeats_and_starts_above_ground_ids():
    alloc = IdAllocator()
    a = alloc.allocate(5)
    b = alloc.allocate(3)
    assert a.tolist() == list(range(FIRST_OBJECT_ID, FIRST_OBJECT_ID + 5))
    assert set(a.tolist()).isdisjoint(b.tolist())
    assert alloc.allocate_one() == FIRST_OBJECT_ID + 8
    assert LabelSpace().allocator().next_id == FIRST_OBJECT_ID > UNSEGMENTED_OBJECT_ID  # fallbacks are reserved
    assert alloc.allocate(0).size == 0
    with pytest.raises(OverflowError):
        IdAllocator(0xFFFFFFFE).allocate(2)


def test_ground_ids_must_stay_below_object_ids():
    space = LabelSpace(1000)
    assert space.validate_ground(np.array([0, 1, 999])).dtype == np.uint32
    with pytest.raises(ValueError, match="ground ids"):
        space.validate_ground(np.array([1000]))
    labels = np.array([0, 5, 999, 1000, 4000])
    assert space.is_ground(labels).tolist() == [False, True, True, False, False]
    assert space.is_object(labels).tolist() == [False, False, False, True, True]


def test_every_point_gets_a_label():
    rng = np.random.default_rng(0)
    n = 500
    xyz = rng.uniform(-10, 10, (n, 3))
    is_ground = xyz[:, 2] < -5
    point_voxel = np.where(is_ground, NO_VOXEL, rng.integers(0, 40, n)).astype(np.uint32)
    voxel_labels = np.where(np.arange(40) % 3 == 0, 0, 1000 + np.arange(40) // 4).astype(np.uint32)  # some unlabelled
    ground = np.where(is_ground & (xyz[:, 0] > 0), 3, 0).astype(np.uint32)  # half the ground unclustered
    labels = frame_point_labels(point_voxel, voxel_labels, ground, xyz)
    assert (labels != 0).all()
    # labelled voxels and ground clusters pass through unchanged
    known = ~is_ground & (voxel_labels[np.where(is_ground, 0, point_voxel)] != 0)
    assert (labels[known] == voxel_labels[point_voxel[known]]).all()
    assert (labels[is_ground & (xyz[:, 0] > 0)] == 3).all()
    # unclustered ground takes ground labels, unlabelled object points object labels
    assert LabelSpace().is_ground(labels[is_ground]).all()
    assert LabelSpace().is_object(labels[~is_ground]).all()


def test_every_point_gets_a_label_without_coordinates_or_anything_labelled():
    point_voxel = np.array([0, 1, NO_VOXEL, NO_VOXEL], np.uint32)
    labels = frame_point_labels(point_voxel, np.zeros(2, np.uint32), np.zeros(4, np.uint32))
    assert labels.tolist() == [UNSEGMENTED_OBJECT_ID] * 2 + [UNCLUSTERED_GROUND_ID] * 2
    assert frame_point_labels(np.zeros(0, np.uint32), np.zeros(0, np.uint32), np.zeros(0, np.uint32)).size == 0


def test_bad_mapping_is_reported():
    with pytest.raises(ValueError, match="voxel labels"):
        frame_point_labels(np.array([5], np.uint32), np.zeros(2, np.uint32), np.zeros(1, np.uint32))
    with pytest.raises(ValueError, match="entries"):
        frame_point_labels(np.array([0], np.uint32), np.zeros(2, np.uint32), np.zeros(3, np.uint32))


def test_fill_from_nearest_within_a_subset():
    xyz = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [10, 0, 0]])
    labels = np.array([7, 0, 0, 9], np.uint32)
    assert fill_from_nearest(xyz, labels).tolist() == [7, 7, 7, 9]
    subset = np.array([False, True, True, True])
    assert fill_from_nearest(xyz, labels, subset).tolist() == [7, 9, 9, 9]


def test_fill_frame_voxels_uses_the_nearest_labelled_voxel_of_the_frame():
    from salt_segmentation.label_space import fill_frame_voxels

    centres = np.array([[0.0, 0, 0], [0.2, 0, 0], [5.0, 0, 0], [5.2, 0, 0], [0.4, 0, 0]])
    voxel_labels = np.array([7, 0, 9, 0, 0], dtype=np.uint32)
    point_voxel = np.array([0, 1, 1, 2, 3, NO_VOXEL], dtype=np.uint32)  # voxel 4 has no point of this frame
    filled = fill_frame_voxels(point_voxel, voxel_labels, centres)
    np.testing.assert_array_equal(filled, [7, 7, 9, 9, 0])
    # inconsistent sizes are left to frame_point_labels to report
    np.testing.assert_array_equal(fill_frame_voxels(point_voxel, voxel_labels, centres[:2]), voxel_labels)
