"""Same-label voxel components (numba merge walk + union-find) against scipy's connected_components
on the explicit neighbour graph: identical ids, numbering included."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from salt_segmentation.voxel_graph import half_offsets, label_components, pack_keys


def _reference(keys: np.ndarray, labels: np.ndarray, radius: int) -> np.ndarray:
    tree = cKDTree(keys.astype(np.float64))
    pairs = tree.query_pairs(r=radius * np.sqrt(3) + 1e-9, p=2.0, output_type="ndarray")
    close = (np.abs(keys[pairs[:, 0]] - keys[pairs[:, 1]]).max(axis=1) <= radius)
    same = labels[pairs[:, 0]] == labels[pairs[:, 1]]
    pairs = pairs[close & same]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(keys), len(keys)))
    return connected_components(graph, directed=False)[1]


@pytest.mark.parametrize(("seed", "radius"), [(0, 1), (1, 2), (2, 1)])
def test_matches_scipy_components_exactly(seed, radius):
    rng = np.random.default_rng(seed)
    keys = np.unique(rng.integers(-25, 25, size=(6000, 3)), axis=0)
    rng.shuffle(keys)
    labels = rng.integers(1, 4, size=len(keys))
    ours = label_components(keys, labels, half_offsets(radius))
    np.testing.assert_array_equal(ours, _reference(keys, labels, radius))


def test_negative_and_far_keys_pack_linearly():
    keys = np.array([[-5, 7, -300000], [-5, 8, -300001], [1 << 19, -(1 << 19), 3]])
    packed = pack_keys(keys)
    offset = pack_keys(np.array([[0, 1, -1]])) - pack_keys(np.zeros((1, 3), np.int64))
    assert packed[1] - packed[0] == offset[0]
    np.testing.assert_array_equal(label_components(keys, np.ones(3), half_offsets(1)), [0, 0, 1])
    assert label_components(np.zeros((0, 3), np.int64), np.zeros(0), half_offsets(1)).shape == (0,)


def test_vote_labels_mode_with_ties_to_the_smaller_id():
    from salt_segmentation.voxel_graph import vote_labels

    voxel = np.array([0, 0, 0, 2, 2, 3, 3, 3, 3])
    ids = np.array([7, 5, 7, 9, 4, 6, 8, 8, 6])
    np.testing.assert_array_equal(vote_labels(voxel, ids, 5), [7, 0, 4, 6, 0])
    assert vote_labels(np.zeros(0, np.int64), np.zeros(0, np.int64), 3).tolist() == [0, 0, 0]


def test_vote_labels_matches_a_numpy_mode_small_and_large_buckets():
    from salt_segmentation.voxel_graph import vote_labels

    rng = np.random.default_rng(5)
    voxel = np.concatenate([rng.integers(0, 50, 2000), np.full(300, 50)])  # voxel 50: one bucket of 300 votes
    ids = rng.integers(1, 6, voxel.size)
    ids[voxel == 50] = rng.integers(1, 40, 300)  # more distinct ids than the short list holds: the sort path
    expected = []
    for v in range(52):
        mine = ids[voxel == v]
        if mine.size == 0:
            expected.append(0)
            continue
        values, counts = np.unique(mine, return_counts=True)
        expected.append(int(values[np.argmax(counts)]))  # first maximum: the smaller id on a tie
    np.testing.assert_array_equal(vote_labels(voxel, ids, 52), expected)


def test_group_extents_is_ufunc_at():
    from salt_segmentation.voxel_graph import group_extents

    rng = np.random.default_rng(4)
    group = rng.integers(0, 7, 500)
    group[group == 3] = 4  # an empty group
    values = rng.normal(size=(500, 3))
    lo, hi = group_extents(group, values, 8)
    ref_lo, ref_hi = np.full((8, 3), np.inf), np.full((8, 3), -np.inf)
    np.minimum.at(ref_lo, group, values)
    np.maximum.at(ref_hi, group, values)
    assert np.array_equal(lo, ref_lo) and np.array_equal(hi, ref_hi)
    empty_lo, empty_hi = group_extents(np.zeros(0, np.int64), np.zeros((0, 3)), 0)  # a frame with no labels
    assert empty_lo.shape == (0, 3) and empty_hi.shape == (0, 3)
    assert group_extents(np.zeros(0, np.int64), np.zeros(0), 2)[0].tolist() == [np.inf, np.inf]
    lo1, hi1 = group_extents(group, values[:, 0], 8)
    assert lo1.shape == (8,) and np.array_equal(lo1, ref_lo[:, 0]) and np.array_equal(hi1, ref_hi[:, 0])
