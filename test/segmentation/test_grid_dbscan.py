"""The grid DBSCAN against scikit-learn's: same core points, noise and cluster numbering; border
points join a cluster that has a core point within eps."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from sklearn.cluster import DBSCAN

from salt_segmentation.grid_dbscan import NOISE, dbscan


def _blobs(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-20, 20, size=(12, 3))
    points = np.concatenate([c + rng.normal(0, rng.uniform(0.2, 0.8), size=(rng.integers(50, 400), 3))
                             for c in centres] + [rng.uniform(-25, 25, size=(300, 3))])
    return points, rng.integers(1, 4, size=len(points)).astype(np.float64)


@pytest.mark.parametrize(("seed", "eps", "min_samples", "weighted"), [
    (0, 0.6, 10, False), (1, 0.6, 30, True), (2, 1.2, 50, True), (3, 0.35, 4, False)])
def test_matches_scikit_learn(seed, eps, min_samples, weighted):
    points, weights = _blobs(seed)
    w = weights if weighted else None
    ours = dbscan(points, eps, min_samples, w)
    model = DBSCAN(eps=eps, min_samples=min_samples).fit(points, sample_weight=w)
    theirs = model.labels_
    core = np.zeros(len(points), bool)
    core[model.core_sample_indices_] = True
    assert ours.max() == theirs.max() and ours.max() >= 1
    np.testing.assert_array_equal(ours[core], theirs[core])
    np.testing.assert_array_equal(ours == NOISE, theirs == NOISE)
    tree = cKDTree(points)
    for i in np.flatnonzero(~core & (ours != NOISE)):
        reach = [j for j in tree.query_ball_point(points[i], eps) if core[j]]
        assert ours[i] in set(ours[reach])


def test_distance_equal_to_eps_is_a_neighbour_and_edge_cases():
    line = np.array([[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0], [3.0, 0, 0]])
    np.testing.assert_array_equal(dbscan(line, 0.5, 3), [0, 0, 0, NOISE])
    assert dbscan(np.zeros((0, 3)), 0.5, 3).shape == (0,)
    # weights count: one heavy point is a cluster on its own
    np.testing.assert_array_equal(dbscan(line, 0.5, 3, np.array([1, 1, 1, 5.0])), [0, 0, 0, 1])
    with pytest.raises(ValueError, match="eps"):
        dbscan(line, 0.0, 3)
    with pytest.raises(ValueError, match="finite"):
        dbscan(np.array([[np.nan, 0, 0]]), 0.5, 1)
    with pytest.raises(ValueError, match="weights"):
        dbscan(line, 0.5, 1, np.ones(2))
