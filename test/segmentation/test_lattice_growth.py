"""Label growth on the voxel grid (fixed neighbour offsets) against the k-d tree growth it replaces in
Algorithm 2: the same rule, so the same voxels grow and take the same labels up to the order of
equidistant neighbours."""

import numpy as np
import pytest

from salt_segmentation.superframe_fusion import grow_labels
from salt_segmentation.voxel_graph import ball_offsets, grow_lattice_labels, voxel_keys

VOXEL = 0.2


def centres_of(keys: np.ndarray) -> np.ndarray:
    return (np.asarray(keys, dtype=np.float64) + 0.5) * VOXEL


def test_ball_offsets_nearest_first():
    offsets = ball_offsets(2.5)
    d2 = (offsets**2).sum(axis=1)
    assert len(offsets) == 80 and d2.min() == 1 and d2.max() == 6  # |d|^2 <= 6.25 on the grid
    assert (np.diff(d2) >= 0).all()
    assert len({tuple(o) for o in offsets}) == len(offsets)


def test_chain_fills_over_iterations_but_not_across_a_gap():
    keys = np.array([[x, 0, 0] for x in range(6)] + [[15, 0, 0]])
    labels = np.array([9, 0, 0, 0, 0, 0, 0], np.uint32)
    grown = grow_lattice_labels(labels, keys, radius_voxels=1.25, neighbours=4, iterations=10)
    assert grown.tolist() == [9, 9, 9, 9, 9, 9, 0]
    assert grow_lattice_labels(labels, keys, 1.25, 4, iterations=2).tolist() == [9, 9, 9, 0, 0, 0, 0]
    assert np.array_equal(grown, grow_labels(labels, centres_of(keys), 1.25 * VOXEL, 4, 10))


def test_majority_beats_nearest_and_ties_go_to_the_nearest():
    keys = np.array([[1, 0, 0], [-2, 0, 0], [-2, 1, 0], [0, 0, 0]])
    assert grow_lattice_labels(np.array([5, 6, 6, 0], np.uint32), keys, 2.5)[3] == 6  # 6 twice, 5 once
    keys = np.array([[1, 0, 0], [-2, 0, 0], [0, 0, 0]])
    assert grow_lattice_labels(np.array([5, 6, 0], np.uint32), keys, 2.5)[2] == 5  # one each: the nearest


def test_only_voxels_near_the_last_round_grow():
    # a labelled voxel far from everything else does not make a second round look at all voxels
    keys = np.array([[0, 0, 0], [1, 0, 0], [50, 0, 0], [52, 0, 0]])
    labels = np.array([3, 0, 4, 0], np.uint32)
    assert grow_lattice_labels(labels, keys, 2.5, iterations=1).tolist() == [3, 3, 4, 4]
    assert grow_lattice_labels(np.zeros(4, np.uint32), keys, 2.5).tolist() == [0, 0, 0, 0]
    assert grow_lattice_labels(labels, keys, 0.5).tolist() == labels.tolist()  # radius below one voxel


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_agrees_with_the_kdtree_growth_on_a_scene(seed):
    rng = np.random.default_rng(seed)
    # touching blocks of voxels, one object each; 40 % of each block's voxels labelled (the parts seen)
    parts, owner = [], []
    for block in range(8):
        lo = rng.integers(-15, 15, 3)
        size = rng.integers(3, 12, 3)
        grid = np.stack(np.meshgrid(*[np.arange(a, a + s) for a, s in zip(lo, size, strict=True)],
                                    indexing="ij"), axis=-1).reshape(-1, 3)
        parts.append(grid)
        owner.append(np.full(len(grid), block % 4 + 1))
    keys, first = np.unique(np.concatenate(parts), axis=0, return_index=True)
    seen = rng.random(len(keys)) < 0.4
    labels = np.where(seen, np.concatenate(owner)[first], 0).astype(np.uint32)
    centres = centres_of(keys)
    assert np.array_equal(voxel_keys(centres, VOXEL), keys)
    ours = grow_lattice_labels(labels, keys, 0.5 / VOXEL, 8, 4)
    reference = grow_labels(labels, centres, 0.5, 8, 4)
    assert np.array_equal(ours != 0, reference != 0)  # the same voxels grow
    hidden = labels == 0
    # equidistant ties may go either way (where two objects meet)
    assert np.mean(ours[hidden] == reference[hidden]) > 0.97
    assert np.array_equal(ours[~hidden], labels[~hidden])
