"""Hand-computed cases for salt_eval.metrics (zero-shot PQ with oracle, mIoU, LSTQ)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from eval_scene import Scene, row

from salt_eval.association import association_quality
from salt_eval.classes import get_class_map
from salt_eval.counting import pair_counts
from salt_eval.metrics import evaluate_sequence
from salt_eval.panoptic import panoptic_counts
from salt_eval.semantic import semantic_oracle

CAR, PERSON, ROAD, BUILDING, VEGETATION, MOVING_CAR = 10, 30, 40, 50, 70, 252


def test_kirillov_worked_example():
    """Kirillov et al. 2019, Fig. 2/3: for 'person', TP = 2, FN = 1, FP = 1.

    Our numbers: g1 (100 pts) matched by p1 with IoU 0.8, g2 (100) by p2 with IoU 0.6,
    g3 (120) overlapped by p3 (60 pts) with IoU exactly 0.5 -> not a match, so g3 is a
    FN and p3 a FP. SQ = (0.8 + 0.6) / 2 = 0.7, RQ = 2 / (2 + 0.5 + 0.5) = 2/3,
    PQ = 1.4 / 3. mIoU: 200 of the 320 person points predicted person -> 0.625.
    """
    scene = (Scene()
             .add(0, PERSON, 1, 1, 80).add(0, PERSON, 1, 0, 20)
             .add(0, PERSON, 2, 2, 60).add(0, PERSON, 2, 0, 40)
             .add(0, PERSON, 3, 3, 60).add(0, PERSON, 3, 0, 60))
    result = scene.evaluate()
    person = row(result, "person")
    assert (person["TP"], person["FP"], person["FN"]) == (2, 1, 1)
    assert person["SQ"] == pytest.approx(70.0)
    assert person["RQ"] == pytest.approx(200 / 3)
    assert person["PQ"] == pytest.approx(140 / 3)
    s = result.summary
    assert s["PQ"] == pytest.approx(140 / 3) and s["PQ_th"] == pytest.approx(140 / 3)
    assert s["PQ_st"] is None  # no stuff class in the ground truth
    assert s["mIoU"] == pytest.approx(62.5)


def _perfect_scene() -> Scene:
    scene = Scene()
    for f in range(3):
        scene.add(f, CAR, 1, 101, 120).add(f, CAR, 2, 102, 80).add(f, PERSON, 1, 201, 60)
        scene.add(f, ROAD, 0, 1, 500).add(f, BUILDING, 0, 2, 300).add(f, VEGETATION, 0, 3, 200)
    return scene


def test_ground_truth_as_prediction_is_100_everywhere():
    result = _perfect_scene().evaluate()
    for name in ("PQ", "RQ", "SQ", "PQ_th", "PQ_st", "mIoU", "LSTQ", "S_assoc", "S_cls"):
        assert result.summary[name] == pytest.approx(100.0), name
    for r in result.per_class:
        assert r["PQ"] == pytest.approx(100.0) and r["IoU"] == pytest.approx(100.0)


def test_stuff_split_into_many_segments_is_merged():
    scene = Scene()
    for f in range(2):
        # road split into 4 presegments, a car kept whole
        for k in range(4):
            scene.add(f, ROAD, 0, 10 + k, 100)
        scene.add(f, CAR, 1, 1, 100)
    result = scene.evaluate()
    assert result.summary["PQ_st"] == pytest.approx(100.0)
    assert result.summary["PQ"] == pytest.approx(100.0)


def test_one_object_split_in_two():
    """A car of 200 points predicted as 120 + 80: TP IoU 0.6, FP 1 -> PQ_car = 0.6 * 2/3."""
    scene = Scene().add(0, CAR, 1, 1, 120).add(0, CAR, 1, 2, 80).add(0, ROAD, 0, 9, 400)
    result = scene.evaluate()
    car = row(result, "car")
    assert (car["TP"], car["FP"], car["FN"]) == (1, 1, 0)
    assert car["SQ"] == pytest.approx(60.0)
    assert car["RQ"] == pytest.approx(200 / 3)
    assert car["PQ"] == pytest.approx(40.0)
    assert result.summary["PQ"] == pytest.approx((40.0 + 100.0) / 2)
    assert result.summary["mIoU"] == pytest.approx(100.0)  # semantics are still right
    # S_assoc of the car: (120*0.6 + 80*0.4) / 200 = 0.52
    assert result.summary["S_assoc"] == pytest.approx(52.0)


def test_two_objects_merged():
    """Two cars 150 + 50 in one segment: IoU 0.75 with the big one (TP), small one FN."""
    scene = Scene().add(0, CAR, 1, 1, 150).add(0, CAR, 2, 1, 50).add(0, ROAD, 0, 9, 400)
    car = row(scene.evaluate(), "car")
    assert (car["TP"], car["FP"], car["FN"]) == (1, 0, 1)
    assert car["SQ"] == pytest.approx(75.0)
    assert car["PQ"] == pytest.approx(75.0 * 2 / 3)
    # Equal halves: IoU 0.5 with each, not > 0.5 -> no TP, 2 FN, 1 FP, PQ 0.
    scene = Scene().add(0, CAR, 1, 1, 100).add(0, CAR, 2, 1, 100)
    car = row(scene.evaluate(), "car")
    assert (car["TP"], car["FP"], car["FN"], car["PQ"]) == (0, 1, 2, 0.0)


def test_id_switch_across_frames_lowers_lstq_not_pq():
    scene = Scene()
    for f in range(4):
        pred_id = 1 if f < 2 else 2  # the tracker switches the car's id halfway
        scene.add(f, CAR, 7, pred_id, 100).add(f, ROAD, 0, 9, 300)
    result = scene.evaluate()
    assert result.summary["PQ"] == pytest.approx(100.0)
    assert result.summary["S_cls"] == pytest.approx(100.0)
    # Each half: TPA 200, IoU 200/400 -> (200*0.5 + 200*0.5) / 400 = 0.5
    assert result.summary["S_assoc"] == pytest.approx(50.0)
    assert result.summary["LSTQ"] == pytest.approx(100.0 * math.sqrt(0.5))


def test_small_segments_are_neither_fp_nor_fn():
    scene = (Scene().add(0, CAR, 1, 1, 100)        # matched
             .add(0, CAR, 2, 0, 30)                # small unmatched GT: not FN
             .add(0, CAR, 3, 0, 50))               # 50 points unmatched GT: FN
    # A small predicted car segment: 30 car points split off car 4 (90 points).
    scene.add(0, CAR, 4, 5, 60).add(0, CAR, 4, 6, 30)
    car = row(scene.evaluate(), "car")
    assert (car["TP"], car["FP"], car["FN"]) == (2, 0, 1)
    scene_min = scene.evaluate(min_points=20)
    assert (row(scene_min, "car")["FP"], row(scene_min, "car")["FN"]) == (1, 2)


def test_class_zero_is_ignored():
    """Unlabeled points inside a predicted car segment do not shrink its IoU, and absent
    classes do not enter the means."""
    scene = Scene().add(0, CAR, 1, 1, 100).add(0, 0, 0, 1, 500).add(0, 0, 0, 0, 1000)
    result = scene.evaluate()
    assert result.summary["PQ"] == pytest.approx(100.0)
    assert result.summary["mIoU"] == pytest.approx(100.0)
    assert result.info["classes_present_in_gt"] == ["car"]
    assert result.info["ignored_points"] == 1500


def test_oracle_votes_over_the_whole_sequence_and_moving_ids_map_to_static():
    # Segment 1: car in frame 0 (100 pts), road in frame 1 (60 pts) -> car everywhere.
    scene = Scene().add(0, MOVING_CAR, 1, 1, 100).add(1, ROAD, 0, 1, 60).add(1, ROAD, 0, 2, 200)
    frame, gt, pred = scene.arrays()
    cmap = get_class_map()
    ids, oracle = semantic_oracle(pred, cmap.map_raw(gt & 0xFFFF), cmap.n_classes)
    assert ids.tolist() == [1, 2]
    assert [cmap.names[c] for c in oracle] == ["car", "road"]
    result = evaluate_sequence(frame, gt, pred)
    road = row(result, "road")
    assert road["IoU"] == pytest.approx(100 * 200 / 260)
    # In frame 1 the car-class segment 1 covers 60 road points: an unmatched car FP.
    car = row(result, "car")
    assert (car["TP"], car["FP"], car["PQ"]) == (1, 1, pytest.approx(200 / 3))


def test_unmapped_raw_ids_are_reported():
    scene = Scene().add(0, CAR, 1, 1, 100).add(0, 12345, 0, 2, 100)
    result = scene.evaluate()
    assert result.info["unmapped_raw_ids"] == [12345]
    assert any("12345" in note for note in result.notes)
    assert "semantic oracle" in result.format_table()


def test_strict_kitti_map_ignores_other_object():
    scene = Scene().add(0, CAR, 1, 1, 100).add(0, 99, 0, 2, 100)
    assert row(scene.evaluate(), "other-object")["PQ"] == pytest.approx(100.0)
    strict = scene.evaluate(class_map="semantic-kitti")
    assert strict.info["classes_present_in_gt"] == ["car"]
    assert strict.info["unmapped_raw_ids"] == []


def test_panoptic_counts_direct_and_threshold_validation():
    is_thing = np.array([False, True, False])
    frame = np.zeros(6, int)
    gt_c = np.array([1, 1, 1, 2, 2, 2])
    gt_i = np.array([1, 1, 1, 0, 0, 0])
    counts = panoptic_counts(frame, gt_c, gt_i, gt_c, gt_i + 5, is_thing, min_points=1)
    assert counts.tp.tolist() == [0, 1, 1] and counts.fp.sum() == 0 and counts.fn.sum() == 0
    with pytest.raises(ValueError):
        panoptic_counts(frame, gt_c, gt_i, gt_c, gt_i, is_thing, iou_threshold=0.3)


def test_association_without_tracks_is_nan():
    result = association_quality(np.zeros(3, int), np.array([9, 9, 9]), np.zeros(3, int),
                                 np.ones(3, int), get_class_map().is_thing)
    assert math.isnan(result.s_assoc) and result.n_gt_tracks == 0


def test_large_sequence_runs(benchmark_points: int = 400_000):
    """Shape check on a mid-size random sequence (timing lives in benchmarks/, not here)."""
    rng = np.random.default_rng(0)
    n = benchmark_points
    frame = np.repeat(np.arange(10), n // 10)
    raw = rng.choice(np.array([0, CAR, PERSON, ROAD, BUILDING, VEGETATION]), size=n)
    inst = np.where(np.isin(raw, [CAR, PERSON]), rng.integers(1, 20, n), 0)
    gt = (raw | (inst << 16)).astype(np.uint32)
    pred = rng.integers(0, 5000, n).astype(np.uint32)
    result = evaluate_sequence(frame, gt, pred)
    assert result.info["points"] == n
    assert 0.0 <= result.summary["PQ"] <= 100.0


def test_metrics_do_not_depend_on_the_values_of_predicted_ids():
    """Large, sparse uint32 ids take the sort-based paths of compact/pair_counts; same scores."""
    scene = Scene()
    for f in range(3):
        scene.add(f, CAR, 1, 1, 120).add(f, CAR, 1, 2, 40).add(f, CAR, 2, 3, 90)
        scene.add(f, ROAD, 0, 4, 300).add(f, BUILDING, 0, 5 + f, 100).add(f, 0, 0, 6, 50)
    frame, gt, pred = scene.arrays()
    big = np.array([0, 0xFFFFFFF0, 7, 0x80000000, 123456789, 0xDEADBEEF, 42, 0xFFFFFFFF, 99],
                   dtype=np.uint32)
    small = evaluate_sequence(frame, gt, pred)
    large = evaluate_sequence(frame, gt, big[pred])
    assert small.summary == large.summary
    assert small.per_class == large.per_class


def test_pair_counts_blocks_and_sort_agree_with_numpy():
    rng = np.random.default_rng(3)
    for n_b, high in ((7, 50), (5, 4_000_000), (3, 2**40)):
        a = rng.integers(0, high, 20_000)
        b = rng.integers(0, n_b, 20_000)
        pa, pb, counts = pair_counts(a, b, n_b)
        keys, expected = np.unique(a * n_b + b, return_counts=True)
        np.testing.assert_array_equal(pa * n_b + pb, keys)
        np.testing.assert_array_equal(counts, expected)


def test_ids_reused_per_frame_are_flagged():
    """Id 1 is a car in frame 0 and road in frames 1-2: the sequence oracle calls it road."""
    scene = (Scene().add(0, CAR, 1, 1, 200).add(0, ROAD, 0, 2, 100)
             .add(1, ROAD, 0, 1, 200).add(2, ROAD, 0, 1, 200))
    result = scene.evaluate()
    assert result.info["oracle_frame_disagreement_pct"] == pytest.approx(100 * 200 / 700, abs=1e-3)
    assert any("not consistent over the sequence" in note for note in result.notes)
    assert row(result, "car")["TP"] == 0
    assert _perfect_scene().evaluate().info["oracle_frame_disagreement_pct"] == 0.0


def test_details_per_frame_counts_and_point_status():
    scene = (Scene().add(0, CAR, 1, 1, 120).add(0, CAR, 1, 2, 80).add(0, 0, 0, 1, 10)
             .add(1, CAR, 1, 1, 200))
    frame, gt, pred = scene.arrays()
    cmap = get_class_map()
    gt_class = cmap.map_raw(gt & 0xFFFF)
    counts = panoptic_counts(frame, gt_class, gt >> 16, gt_class, pred, cmap.is_thing, details=True)
    car = cmap.index("car")
    assert counts.per_frame["tp"][:, car].tolist() == [1, 1]
    assert counts.per_frame["fp"][:, car].tolist() == [1, 0]
    assert counts.per_frame["iou_sum"][:, car].tolist() == pytest.approx([0.6, 1.0])
    status = counts.point_status
    assert (status[:120] == 1).all() and (status[120:200] == 0).all()
    assert (status[200:210] == -1).all() and (status[210:] == 1).all()
