"""refine_labels() on synthetic scans: splits, new segments for the unsegmented part, ground borders, ids."""

import numpy as np

from salt_camera.refine import RefineConfig, RefineStats, ground_subsets, refine_labels
from salt_common.wire import FIRST_OBJECT_ID, OBJECT_ID_BASE, UNCLUSTERED_GROUND_ID, UNSEGMENTED_OBJECT_ID


def blob(centre, n, spread, seed):
    return np.random.default_rng(seed).normal(centre, spread, (n, 3))


def test_an_object_segment_across_two_image_segments_at_different_depths_is_split():
    person = blob((6.0, 0.0, 1.0), 150, (0.15, 0.2, 0.4), 0)  # in front of
    bush = blob((9.0, 0.3, 1.0), 300, (0.4, 0.8, 0.5), 1)  # a bush; the LiDAR clustering joined them
    points = np.vstack([person, bush])
    labels = np.full(len(points), 1005, np.uint32)
    segs = np.r_[np.full(150, 3), np.full(300, 4)].astype(np.int32)
    segs[::7] = -1  # some points not seen by the camera: they follow the nearest part
    stats = RefineStats()
    out = refine_labels(points, labels, np.zeros(len(points), bool), segs, depth_m=points[:, 0], stats=stats)
    assert stats.objects_split == 1 and stats.object_segments_added == 1
    assert len(np.unique(out[:150])) == 1 and len(np.unique(out[150:])) == 1
    assert out[0] != out[150]
    assert out[150] == 1005  # the larger part keeps the id
    assert out[0] > 1005  # a new id above every id in use


def test_image_segments_at_one_depth_do_not_split_a_car():
    car = blob((12.0, 0.0, 0.8), 400, (1.0, 0.4, 0.3), 2)
    labels = np.full(len(car), 1010, np.uint32)
    segs = (np.arange(len(car)) % 4).astype(np.int32)  # windows, body, wheels, lights: same depth
    out = refine_labels(car, labels, np.zeros(len(car), bool), segs, depth_m=car[:, 0])
    np.testing.assert_array_equal(out, labels)


def test_the_unsegmented_part_gets_segments_from_the_image():
    points = np.vstack([blob((5, 2, 1), 60, 0.2, 3), blob((5, -2, 1), 40, 0.2, 4), blob((5, 0, 1), 10, 0.2, 5)])
    labels = np.full(len(points), UNSEGMENTED_OBJECT_ID, np.uint32)
    labels[:5] = 1003  # an existing segment
    segs = np.r_[np.full(60, 1), np.full(40, 2), np.full(10, 3)].astype(np.int32)
    segs[-3:] = -1
    out = refine_labels(points, labels, np.zeros(len(points), bool), segs)
    assert (out[:5] == 1003).all()
    new = np.unique(out[5:60])
    assert len(new) == 1 and new[0] > 1003
    assert len(np.unique(out[60:100])) == 1 and out[60] not in (new[0], 1003, UNSEGMENTED_OBJECT_ID)
    assert (out[100:] == UNSEGMENTED_OBJECT_ID).all()  # too few (10 < min_new_segment_points) or not seen
    assert (out[out != UNSEGMENTED_OBJECT_ID] >= FIRST_OBJECT_ID).all()


def test_ground_region_borders_follow_the_image_segments():
    rng = np.random.default_rng(6)
    xy = rng.uniform(0, 8, (2000, 2))
    points = np.c_[xy, np.zeros(2000)]
    puddle = xy[:, 0] < 3.0  # the image's puddle edge
    labels = np.where(xy[:, 0] < 3.3, 5, 7).astype(np.uint32)  # the LiDAR regions' border is 0.3 m off
    labels[:50] = UNCLUSTERED_GROUND_ID
    segs = np.where(puddle, 0, 1).astype(np.int32)
    segs[1900:] = -1
    out = refine_labels(points, labels, np.ones(2000, bool), segs, RefineConfig(tile_m=2.0))
    seen = segs >= 0
    moved = seen & (out != labels)
    assert moved.sum() > 50
    assert (out[seen & ~puddle & (xy[:, 0] < 3.3)] == 7).mean() > 0.8  # the strip 3..3.3 m joins region 7
    assert (out[seen & puddle] == 5).mean() > 0.95
    assert (out < OBJECT_ID_BASE).all() and (out > 0).all()  # ground stays ground
    np.testing.assert_array_equal(out[~seen], labels[~seen])  # unseen points keep their ids


def test_nothing_seen_changes_nothing():
    points = blob((5, 0, 0), 100, 1.0, 7)
    labels = np.r_[np.full(50, 3), np.full(50, 1001)].astype(np.uint32)
    out = refine_labels(points, labels, labels < OBJECT_ID_BASE, np.full(100, -1, np.int32))
    np.testing.assert_array_equal(out, labels)
    assert out.dtype == np.uint32


def test_split_ground_makes_new_regions_from_free_ground_ids():
    rng = np.random.default_rng(8)
    xy = rng.uniform(0, 1.9, (600, 2))  # one tile
    points = np.c_[xy, np.zeros(600)]
    labels = np.full(600, 5, np.uint32)
    labels[:10] = 6  # another region in use
    segs = np.where(xy[:, 0] < 0.6, 1, 0).astype(np.int32)  # a puddle of its own in the image
    stats = RefineStats()
    config = RefineConfig(split_ground=True, ground_split_min_points=80, ground_split_max_share=0.5)
    out = refine_labels(points, labels, np.ones(600, bool), segs, config, stats=stats)
    assert stats.ground_regions_added == 1
    new = np.unique(out[segs == 1])
    assert len(new) == 1 and new[0] not in (5, 6) and 0 < new[0] < OBJECT_ID_BASE
    assert (out[(segs == 0) & (labels == 5)] == 5).all()


def test_an_unsegmented_image_group_at_two_depths_gets_two_segments():
    points = np.vstack([blob((5, 0, 1), 40, 0.1, 9), blob((15, 0, 1), 40, 0.1, 10)])
    labels = np.full(80, UNSEGMENTED_OBJECT_ID, np.uint32)
    out = refine_labels(points, labels, np.zeros(80, bool), np.zeros(80, np.int32), depth_m=points[:, 0])
    assert len(np.unique(out[:40])) == 1 and len(np.unique(out[40:])) == 1 and out[0] != out[40]
    assert (out >= FIRST_OBJECT_ID).all()


def test_ground_subsets_are_image_segment_by_tile():
    points = np.array([[0.5, 0.5, 0], [1.5, 0.5, 0], [2.5, 0.5, 0], [0.5, 0.5, 0], [0.2, 0.2, 0]])
    subsets = ground_subsets(points, np.array([1, 1, 1, 1, 0], bool), np.array([3, 3, 3, 4, 3]), tile_m=2.0)
    assert subsets[0] == subsets[1] != subsets[2]  # same segment, same tile / the next tile
    assert subsets[3] not in (subsets[0], subsets[2])  # another image segment
    assert subsets[4] == -1  # not ground


GRASS, PUDDLE, BARK = (45.0, 110.0, 150.0), (65.0, 120.0, 128.0), (35.0, 122.0, 132.0)  # CIE Lab (a, b +128)


def test_colour_weighted_ground_vote_follows_the_region_of_the_subsets_colour():
    rng = np.random.default_rng(11)
    points = np.c_[rng.uniform(0.1, 1.9, (500, 2)), np.zeros(500)]  # one 2 m tile
    # image segment 0: grass of region 5; 2: puddle of region 7; 1: a puddle part that the LiDAR regions
    # split 60 (region 5) / 40 (region 7)
    segs = np.r_[np.zeros(200), np.full(200, 2), np.ones(100)].astype(np.int32)
    labels = np.r_[np.full(200, 5), np.full(200, 7), np.full(60, 5), np.full(40, 7)].astype(np.uint32)
    colour = np.array([GRASS, PUDDLE, PUDDLE])[segs] + rng.normal(0, 1.0, (500, 3))
    ground = np.ones(500, bool)
    plain = refine_labels(points, labels, ground, segs, RefineConfig(ground_colour_sigma=0.0), point_colour=colour)
    assert (plain[400:] == 5).all()  # the majority: the puddle part joins the grass region
    stats = RefineStats()
    weighted = refine_labels(points, labels, ground, segs, RefineConfig(ground_colour_sigma=10.0), stats=stats,
                             point_colour=colour)
    assert (weighted[400:] == 7).all() and stats.ground_points_moved == 60  # it goes with the puddle's colour
    np.testing.assert_array_equal(weighted[:400], labels[:400])
    # without the points' colours the knob does nothing
    np.testing.assert_array_equal(refine_labels(points, labels, ground, segs, RefineConfig(ground_colour_sigma=10.0)),
                                  plain)


def test_ground_points_at_an_objects_base_of_its_colour_join_it():
    rng = np.random.default_rng(12)
    bush = np.c_[rng.normal(5.0, 0.2, (150, 2)), rng.uniform(0.3, 1.2, 150)]
    base = np.c_[rng.normal(5.0, 0.2, (60, 2)), np.full(60, 0.1)]  # the ground fit took the bush's base
    lawn = np.c_[rng.uniform(0.0, 10.0, (400, 2)), np.zeros(400)]
    lawn = lawn[np.linalg.norm(lawn[:, :2] - 5.0, axis=1) > 1.5]
    points = np.vstack([bush, base, lawn])
    n_bush, n_base = len(bush), len(base)
    labels = np.r_[np.full(n_bush, 1005), np.full(n_base + len(lawn), 7)].astype(np.uint32)
    ground = labels < OBJECT_ID_BASE
    segs = np.r_[np.full(n_bush + n_base, 3), np.full(len(lawn), 4)].astype(np.int32)
    colour = np.r_[np.tile(BARK, (n_bush, 1)), np.tile(BARK, (n_base, 1)), np.tile(GRASS, (len(lawn), 1))]
    colour[n_bush:n_bush + 20] = GRASS  # grass under the bush, in its image segment: stays ground
    colour += rng.normal(0, 1.0, colour.shape)
    config = RefineConfig(refine_ground=False, ground_to_objects_m=0.5)
    stats = RefineStats()
    out = refine_labels(points, labels, ground, segs, config, stats=stats, point_colour=colour)
    assert (out[n_bush + 20:n_bush + n_base] == 1005).all()  # the bark-coloured base joins the bush
    assert (out[n_bush:n_bush + 20] == 7).all() and (out[n_bush + n_base:] == 7).all()
    assert stats.ground_points_to_objects == n_base - 20
    # off by default
    np.testing.assert_array_equal(refine_labels(points, labels, ground, segs, RefineConfig(refine_ground=False),
                                                point_colour=colour), labels)
