"""Ground regions: borders at intensity, roughness and kerb changes; stable ids; beams; bounded ids."""

import numpy as np
import pytest

from salt_ground.ground_regions import (
    GroundRegionConfig,
    GroundRegions,
    beam_groups,
    beam_normalised,
    cell_features,
)


def patch(rng, x0, x1, y0, y1, n, intensity, spread=0.03, z=0.0, rough=0.002):
    """Uniform ground points on a rectangle: intensity ~ N(intensity, spread), height z + N(0, rough)."""
    xyz = np.stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), z + rng.normal(0.0, rough, n)], 1)
    return xyz, np.clip(rng.normal(intensity, spread, n), 0.0, 1.0)


def scene(rng, parts):
    """Concatenate patches; truth = index of the patch."""
    xyz, intensity, truth = [], [], []
    for index, part in enumerate(parts):
        p, i = patch(rng, *part[:5], **part[5] if len(part) > 5 else {})
        xyz.append(p)
        intensity.append(i)
        truth.append(np.full(len(p), index))
    return np.concatenate(xyz), np.concatenate(intensity), np.concatenate(truth)


def purity(ids: np.ndarray, truth: np.ndarray) -> float:
    """Share of points whose region's majority truth is their own."""
    pairs, counts = np.unique(np.stack([ids, truth], 1), axis=0, return_counts=True)
    best = {}
    for (region, label), count in zip(pairs.tolist(), counts.tolist(), strict=True):
        if count > best.get(region, (0, None))[0]:
            best[region] = (count, label)
    majority = np.array([best[r][1] for r in ids.tolist()])
    return float((majority == truth).mean())


@pytest.mark.parametrize("cue", ["intensity", "roughness", "kerb"])
def test_each_cue_alone_cuts_two_touching_surfaces(cue):
    """Two 10 x 20 m surfaces side by side that differ in one cue only end in different regions, and each
    stays (mostly) one region: road | sidewalk by reflectivity, paving | grass by roughness, road | raised
    sidewalk by a 12 cm kerb."""
    rng = np.random.default_rng(1)
    left = {"intensity": 0.2, "spread": 0.03, "z": 0.0, "rough": 0.002}
    right = dict(left)
    if cue == "intensity":
        right["intensity"] = 0.45
    elif cue == "roughness":
        right["rough"] = 0.04
    else:
        right["z"] = 0.12
    xyz, intensity, truth = scene(rng, [(0, 10, 0, 20, 20000, left), (10, 20, 0, 20, 20000, right)])
    ids = GroundRegions().add_frame(xyz, intensity)
    assert ids.dtype == np.uint32 and ids.min() >= 1
    assert purity(ids, truth) > 0.97
    for side in (0, 1):
        _, counts = np.unique(ids[truth == side], return_counts=True)
        assert counts.max() > 0.8 * (truth == side).sum()  # not shattered


def test_a_uniform_surface_is_one_region():
    rng = np.random.default_rng(2)
    xyz, intensity = patch(rng, 0, 30, 0, 30, 40000, 0.3)
    ids = GroundRegions().add_frame(xyz, intensity)
    _, counts = np.unique(ids, return_counts=True)
    assert counts.max() > 0.95 * len(ids)


def test_gentle_slope_is_not_a_kerb():
    """A 4 % slope (a road's camber or a hill) stays one region; only steps beyond step_slope count."""
    rng = np.random.default_rng(3)
    xyz, intensity = patch(rng, 0, 30, 0, 10, 30000, 0.3)
    xyz[:, 2] = 0.04 * xyz[:, 0]
    ids = GroundRegions().add_frame(xyz, intensity)
    _, counts = np.unique(ids, return_counts=True)
    assert counts.max() > 0.95 * len(ids)


def street(rng, x0, walk_intensity=0.5):
    """A 16 m stretch of road (dark) beside a raised sidewalk starting at x0; truth 0 road, 1 sidewalk."""
    return scene(rng, [(x0, x0 + 16, 0, 6, 12000, {"intensity": 0.15}),
                       (x0, x0 + 16, 6, 9, 6000, {"intensity": walk_intensity, "z": 0.12})])


def test_ids_stay_with_their_surfaces_over_frames():
    """A robot drives along a road beside a sidewalk: the road and the sidewalk keep one id each as they
    grow, the two never share one, and ids_of answers what the cells remember."""
    rng = np.random.default_rng(4)
    regions = GroundRegions()
    road_ids, walk_ids = set(), set()
    for step in range(6):
        xyz, intensity, truth = street(rng, 4.0 * step)
        ids = regions.add_frame(xyz, intensity)
        road_ids |= set(np.unique(ids[truth == 0]).tolist())
        walk_ids |= set(np.unique(ids[truth == 1]).tolist())
        np.testing.assert_array_equal(regions.ids_of(xyz), ids)
    assert len(road_ids) == 1 and len(walk_ids) == 1 and not road_ids & walk_ids


def test_a_leak_in_one_frame_heals():
    """One frame sees the sidewalk as dark and flat as the road (rain, a bad scan) and gives both one
    region: the cells hold their ids, so the next frames give the sidewalk its own id back and the
    road never takes the sidewalk's cells for good."""
    rng = np.random.default_rng(5)
    regions = GroundRegions()
    history = []
    for step in range(8):
        leak = step == 3
        xyz, intensity, truth = scene(rng, [(0, 16, 0, 6, 12000, {"intensity": 0.15}),
                                            (0, 16, 6, 9, 6000, {"intensity": 0.15 if leak else 0.5,
                                                                 "z": 0.0 if leak else 0.12})])
        ids = regions.add_frame(xyz, intensity)
        history.append((ids, truth))
    first_road = np.unique(history[0][0][history[0][1] == 0])
    first_walk = np.unique(history[0][0][history[0][1] == 1])
    assert len(first_road) == 1 and len(first_walk) == 1
    for ids, truth in history[4:]:
        np.testing.assert_array_equal(np.unique(ids[truth == 0]), first_road)
        np.testing.assert_array_equal(np.unique(ids[truth == 1]), first_walk)


def test_ids_run_out_and_the_stalest_are_given_again():
    rng = np.random.default_rng(6)
    regions = GroundRegions(GroundRegionConfig(max_regions=3, min_region_points=100))
    for k in range(5):  # five separate patches, far apart, one per frame
        xyz, intensity = patch(rng, 100 * k, 100 * k + 5, 0, 5, 2000, 0.3)
        ids = regions.add_frame(xyz, intensity)
        assert ids.min() >= 1 and ids.max() <= 3
    assert regions.ids_reused == 2 and regions.regions == 3
    # more new regions in one frame than ids at all: they share the ids, every point still gets one
    parts = [patch(rng, 1000 + 100 * k, 1005 + 100 * k, 0, 5, 2000, 0.3) for k in range(5)]
    ids = regions.add_frame(np.concatenate([p for p, _ in parts]), np.concatenate([i for _, i in parts]))
    assert ids.min() >= 1 and ids.max() <= 3


def test_beam_normalisation_removes_per_laser_gains():
    """Two lasers see the same asphalt with gains 1.0 and 1.6: after normalisation they agree."""
    rng = np.random.default_rng(7)
    intensity = rng.normal(0.2, 0.01, 2000)
    beam = np.repeat([0, 1], 1000)
    raw = intensity * np.where(beam == 1, 1.6, 1.0)
    out = beam_normalised(raw, beam)
    assert abs(np.median(out[beam == 0]) - np.median(out[beam == 1])) < 0.01


def test_beam_groups_use_rings_or_elevation():
    xyz = np.array([[10.0, 0, -1.0], [10.0, 0, -1.0], [10.0, 0, -2.0]])
    np.testing.assert_array_equal(beam_groups(xyz, np.array([0, 1, 0]), np.array([3, 3, 5])),
                                  [3, 65536 + 3, 5])
    by_elevation = beam_groups(xyz, None, np.zeros(3, np.uint16))  # one ring value: no ring field
    assert by_elevation[0] == by_elevation[1] != by_elevation[2]


def test_cell_features_measure_roughness_and_height():
    rng = np.random.default_rng(8)
    xyz, intensity, truth = scene(rng, [(0, 5, 0, 5, 5000, {"intensity": 0.3, "rough": 0.001}),
                                        (5, 10, 0, 5, 5000, {"intensity": 0.3, "rough": 0.03, "z": 0.5})])
    cells, point_cell, counts, features = cell_features(xyz, intensity, GroundRegionConfig())
    assert counts.sum() == len(xyz) and len(cells) == len(features)
    inner_left = (cells[:, 0] * 0.2 < 4) & (cells[:, 0] * 0.2 > 1)
    inner_right = (cells[:, 0] * 0.2 > 6) & (cells[:, 0] * 0.2 < 9)
    assert np.median(features[inner_right, 1]) > np.median(features[inner_left, 1]) + 1.0  # log roughness
    assert abs(np.median(features[inner_right, 2]) - 0.5) < 0.02


@pytest.mark.parametrize("bad", [{"intensity_window_cells": 4}, {"roughness_window_cells": 1},
                                 {"max_regions": 1}, {"step_scale_m": 0.0}, {"shared_id_share": 0.0}])
def test_bad_config_is_refused_by_name(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        GroundRegions(GroundRegionConfig(**bad))


def test_empty_and_tiny_frames():
    regions = GroundRegions()
    assert regions.add_frame(np.zeros((0, 3)), np.zeros(0)).shape == (0,)
    ids = regions.add_frame(np.array([[0.0, 0.0, 0.0]]), np.array([0.5]))
    assert ids.shape == (1,) and ids[0] >= 1


def test_every_field_but_the_shared_cell_size_is_a_documented_parameter():
    from dataclasses import fields

    from salt_common.config import param_specs

    specs = param_specs(GroundRegionConfig)
    assert {s.name for s in specs} == {f.name for f in fields(GroundRegionConfig)} - {"cell_size_m"}
    assert all(s.description for s in specs)


def test_ray_edges_link_the_first_cell_in_each_direction():
    from salt_ground.ground_regions import ray_edges

    # a 3 x 3 block, and a cell 6 cells east of the block's centre row beyond a gap
    cells = np.array([[i, j] for i in range(3) for j in range(3)] + [[1, 8]])
    a, b, length = ray_edges(cells, 8, 10)
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    centre, east_edge, far = 4, 5, 9
    assert {(centre, k) for k in (0, 1, 2, 3, 5, 6, 7, 8)} <= pairs  # the 8-neighbourhood
    assert (east_edge, far) in pairs and (centre, far) not in pairs  # the first hit only, across the gap
    assert length[(a == east_edge) & (b == far)][0] == 6.0
    assert not ray_edges(cells, 8, 2)[1].tolist().count(far)  # beyond max_steps: no edge
