"""Streaming ground clustering: stable ids, growing grid, material separation, refits."""

import numpy as np
import pytest
from ground_synthetic import street_ground

from salt_ground.ground_cluster import (
    GroundClusterConfig,
    GroundClusterer,
    transform_points,
)


def drive(clusterer: GroundClusterer, positions: list[tuple[float, float]], seed: int = 0):
    frames = []
    for k, centre in enumerate(positions):
        xyz, intensity, material = street_ground(centre, seed=seed + k)
        frames.append((xyz, material, clusterer.add_frame(xyz, intensity)))
    return frames


def test_same_patch_gets_same_id_in_every_frame():
    clusterer = GroundClusterer(GroundClusterConfig(refit_every_frames=2))
    frames = drive(clusterer, [(0.0, 0.0), (3.0, 0.0), (6.0, 1.0), (9.0, 1.0)])
    assert clusterer.refits == 2
    cell = 0.2
    first_xyz, _, first_ids = frames[0]
    for xyz, _, ids in frames[1:]:
        assert ids.dtype == np.uint32 and ids.min() >= 1 and ids.max() <= 20
        # points of this frame that fall in cells the first frame saw carry the first frame's id
        first_cells = {tuple(c): i for c, i in zip(np.floor(first_xyz[:, :2] / cell).astype(int).tolist(),
                                                   first_ids.tolist(), strict=True)}
        cells = np.floor(xyz[:, :2] / cell).astype(int).tolist()
        shared = [(first_cells[tuple(c)], i) for c, i in zip(cells, ids.tolist(), strict=True)
                  if tuple(c) in first_cells]
        assert len(shared) > 1000
        expected, got = np.array(shared).T
        np.testing.assert_array_equal(got, expected)
    # ids_of answers the same as add_frame did, without changing the grid
    cells_before = clusterer.n_cells
    np.testing.assert_array_equal(clusterer.ids_of(first_xyz), first_ids)
    assert clusterer.n_cells == cells_before


def test_grid_grows_as_the_robot_moves():
    clusterer = GroundClusterer()
    drive(clusterer, [(0.0, 0.0)])
    tiles, cells = clusterer.n_tiles, clusterer.n_cells
    drive(clusterer, [(60.0, -40.0)], seed=5)
    assert clusterer.n_tiles > tiles and clusterer.n_cells > cells
    assert np.all(clusterer.ids_of(np.array([[500.0, 500.0, 0.0]])) == 0)  # never seen


def test_materials_are_separated():
    clusterer = GroundClusterer()
    frames = drive(clusterer, [(6.0, 4.0), (12.0, 4.0)])
    ids = np.concatenate([f[2] for f in frames])
    material = np.concatenate([f[1] for f in frames])
    # purity: share of points whose cluster's majority material is their own
    table = np.zeros((ids.max() + 1, 3), int)
    np.add.at(table, (ids, material), 1)
    purity = table.max(axis=1).sum() / len(ids)
    assert purity >= 0.9, purity


def test_empty_and_tiny_frames():
    clusterer = GroundClusterer(GroundClusterConfig(min_fit_cells=200))
    assert clusterer.add_frame(np.zeros((0, 3)), np.zeros(0)).shape == (0,)
    few = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    assert np.all(clusterer.add_frame(few, np.array([0.1, 0.9])) == 0)  # not fitted yet
    xyz, intensity, _ = street_ground((0.0, 0.0))
    clusterer.add_frame(xyz, intensity)
    assert clusterer.centres is not None
    assert np.all(clusterer.ids_of(few) > 0)  # cells seen before the fit got an id at the fit


def test_transform_points_and_config_validation():
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 3.0]
    np.testing.assert_allclose(transform_points(pose, np.zeros((1, 3))), [[1.0, 2.0, 3.0]])
    for bad in ({"window_cells": 4}, {"clusters": 1}, {"fuzziness": 1.0}, {"cell_size_m": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            GroundClusterer(GroundClusterConfig(**bad))


def test_nearest_centre_is_the_fcm_hard_assignment():
    clusterer = GroundClusterer()
    xyz, intensity, _ = street_ground((0.0, 0.0))
    clusterer.add_frame(xyz, intensity)
    rng = np.random.default_rng(3)
    # distinct centres: three materials leave many fitted centres at the same place (ties)
    clusterer.centres = rng.random((clusterer.config.clusters, clusterer.config.bins))
    feats = rng.random((2000, clusterer.config.bins)).astype(np.float32)
    feats /= np.linalg.norm(feats, axis=1, keepdims=True)
    memberships = clusterer.memberships(feats)  # scikit-fuzzy cmeans_predict
    assert memberships.shape == (clusterer.config.clusters, 2000)
    np.testing.assert_array_equal(clusterer._predict(feats), np.argmax(memberships, axis=0) + 1)
