"""Annotator-effort figures of salt_eval (clicks, points to fix, things split), hand-computed cases."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from eval_fixtures import write_kitti
from eval_scene import Scene, row

from salt_eval import cli, report
from salt_eval.classes import get_class_map
from salt_eval.metrics import evaluate_sequence
from salt_eval.result import format_result

CAR, ROAD, BUILDING, UNLABELED = 10, 40, 50, 0  # raw SemanticKITTI ids (car = thing, road/building = stuff)


def test_segment_spanning_two_classes_70_30():
    """Segment 1 = 70 road + 30 building: oracle road, so the 30 building points are to fix.

    points to fix = 30 / 100 = 30 %; per class: road 0 / 70 = 0 %, building 30 / 30 = 100 %;
    clicks = 1 (segment 1 has 100 >= 50 points); no thing instance, so nothing split.
    """
    result = Scene().add(0, ROAD, 0, 1, 70).add(0, BUILDING, 0, 1, 30).evaluate()
    assert result.summary["clicks"] == 1
    assert result.summary["points_to_fix"] == pytest.approx(30.0)
    assert result.summary["things_split"] == 0
    assert result.info["points_to_fix"] == 30
    assert result.info["gt_thing_instances"] == 0 and result.info["things_split_pct"] is None
    assert row(result, "road")["to_fix_pct"] == pytest.approx(0.0)
    assert row(result, "building")["to_fix_pct"] == pytest.approx(100.0)


def test_things_split_50_50_but_not_85_15():
    """Car 1: 50 points id 1001 + 50 points id 1002 -> two parts of 50 % >= 20 %: split.
    Car 2: 85 points id 1003 + 15 points id 1004 -> 15 % < 20 %: one part, not split.
    Road: 200 points id 1.

    things split = 1 of 2 instances (50 %); every segment's oracle class is its points' class, so
    nothing to fix; clicks = ids 1 (200), 1001 (50), 1002 (50), 1003 (85) = 4 (1004 has 15 < 50).
    """
    scene = (Scene().add(0, CAR, 1, 1001, 50).add(0, CAR, 1, 1002, 50)
             .add(0, CAR, 2, 1003, 85).add(0, CAR, 2, 1004, 15).add(0, ROAD, 0, 1, 200))
    result = scene.evaluate()
    assert result.summary["things_split"] == 1
    assert result.info["gt_thing_instances"] == 2
    assert result.info["things_split_pct"] == pytest.approx(50.0)
    assert result.summary["clicks"] == 4
    assert result.summary["points_to_fix"] == pytest.approx(0.0)
    # at split_min_share = 0.15, car 2's 15 % part counts (the bound is inclusive): both split
    assert scene.evaluate(split_min_share=0.15).summary["things_split"] == 2
    assert scene.evaluate(split_min_share=0.15).info["split_min_share"] == 0.15


def test_split_is_over_the_whole_sequence_and_ignores_the_unlabelled_part():
    """Car 1: 60 points id 1001 in frame 0, 60 points id 1002 in frame 1 (an id switch): the
    instance (class, id) is one over the sequence, split 50/50 -> split.
    Car 2: 60 points id 1003 + 60 points unlabelled (id 0): one predicted id, not split (the 60
    unlabelled points are points to fix instead: 60 of the 320 evaluated = 18.75 %).
    Car 3 in frames 0 and 1 all id 1004 (40 + 40): not split.
    """
    scene = (Scene().add(0, CAR, 1, 1001, 60).add(1, CAR, 1, 1002, 60)
             .add(0, CAR, 2, 1003, 60).add(0, CAR, 2, 0, 60)
             .add(0, CAR, 3, 1004, 40).add(1, CAR, 3, 1004, 40))
    result = scene.evaluate()
    assert result.summary["things_split"] == 1
    assert result.info["gt_thing_instances"] == 3
    assert result.info["things_split_pct"] == pytest.approx(100 / 3, abs=1e-3)
    assert result.summary["points_to_fix"] == pytest.approx(100 * 60 / 320)
    assert result.info["points_to_fix_unlabelled_pct"] == pytest.approx(100 * 60 / 320)


def test_clicks_need_50_points_class_0_included():
    """id 5: 49 road points -> not a click; id 6: 50 road points -> a click; id 7: 30 road + 20
    class-0 (unlabeled ground truth) points = 50 -> a click (every labelled point of the id counts);
    id 8: 10 class-0 points only -> not a click; id 0 (unlabelled, 100 points) is never a click.
    clicks = 2. Evaluated points = 49 + 50 + 30 + 100 = 229; to fix = the 100 unlabelled ones.
    """
    scene = (Scene().add(0, ROAD, 0, 5, 49).add(0, ROAD, 0, 6, 50).add(0, ROAD, 0, 7, 30)
             .add(0, UNLABELED, 0, 7, 20).add(0, UNLABELED, 0, 8, 10).add(0, ROAD, 0, 0, 100))
    result = scene.evaluate()
    assert result.summary["clicks"] == 2
    assert result.info["click_min_points"] == 50
    assert result.summary["points_to_fix"] == pytest.approx(100 * 100 / 229, abs=1e-3)
    assert scene.evaluate(click_min_points=49).summary["clicks"] == 3  # id 5 too
    assert scene.evaluate(click_min_points=10).summary["clicks"] == 4  # and id 8


def test_unlabelled_points_count_as_to_fix():
    """Road: 60 points id 1 and 40 points unlabelled (id 0): 40 / 100 = 40 % to fix, all unlabelled."""
    result = Scene().add(0, ROAD, 0, 1, 60).add(0, ROAD, 0, 0, 40).evaluate()
    assert result.summary["points_to_fix"] == pytest.approx(40.0)
    assert result.info["points_to_fix_unlabelled_pct"] == pytest.approx(40.0)
    assert row(result, "road")["to_fix_pct"] == pytest.approx(40.0)
    assert "points_to_fix_in_ground_pct" not in result.info  # no pred_is_ground given


def test_points_to_fix_by_class_and_by_ground_or_objects():
    """Ground id 1: 60 road + 20 building (oracle road: the 20 building points are to fix, in ground).
    Object id 1001: 80 car + 20 road (oracle car: the 20 road points are to fix, in objects).
    20 road points unlabelled (to fix, unlabelled, although id 0 < 1000 says "ground").
    Evaluated 200, to fix 60 = 30 %: 10 % in ground + 10 % in objects + 10 % unlabelled.
    Per class: road 40 of 100 = 40 %, building 20 of 20 = 100 %, car 0 of 80 = 0 %.
    """
    scene = (Scene().add(0, ROAD, 0, 1, 60).add(0, BUILDING, 0, 1, 20)
             .add(0, CAR, 1, 1001, 80).add(0, ROAD, 0, 1001, 20).add(0, ROAD, 0, 0, 20))
    frame, gt, pred = scene.arrays()
    result = evaluate_sequence(frame, gt, pred, pred_is_ground=pred < cli.OBJECT_ID_BASE)
    assert result.summary["points_to_fix"] == pytest.approx(30.0)
    assert result.info["points_to_fix"] == 60
    assert result.info["points_to_fix_in_ground_pct"] == pytest.approx(10.0)
    assert result.info["points_to_fix_in_objects_pct"] == pytest.approx(10.0)
    assert result.info["points_to_fix_unlabelled_pct"] == pytest.approx(10.0)
    assert row(result, "road")["to_fix_pct"] == pytest.approx(40.0)
    assert row(result, "building")["to_fix_pct"] == pytest.approx(100.0)
    assert row(result, "car")["to_fix_pct"] == pytest.approx(0.0)
    assert result.summary["clicks"] == 2 and result.summary["things_split"] == 0
    with pytest.raises(ValueError, match="pred_is_ground"):
        evaluate_sequence(frame, gt, pred, pred_is_ground=np.zeros(3, bool))


def test_ignored_points_are_not_in_the_points_to_fix():
    """Class-0 points never count: 50 road id 1 + 50 class-0 id 1 + 50 class-0 id 0 -> 0 % to fix."""
    result = (Scene().add(0, ROAD, 0, 1, 50).add(0, UNLABELED, 0, 1, 50).add(0, UNLABELED, 0, 0, 50)
              .evaluate())
    assert result.summary["points_to_fix"] == pytest.approx(0.0)
    assert result.info["evaluated_points"] == 50


def test_figures_in_to_dict_format_result_and_old_results():
    scene = (Scene().add(0, ROAD, 0, 1, 70).add(0, BUILDING, 0, 1, 30)
             .add(0, CAR, 1, 1001, 50).add(0, CAR, 1, 1002, 50))
    frame, gt, pred = scene.arrays()
    result = evaluate_sequence(frame, gt, pred, pred_is_ground=pred < cli.OBJECT_ID_BASE)
    data = json.loads(json.dumps(result.to_dict()))  # JSON-serialisable
    assert (data["summary"]["clicks"], data["summary"]["things_split"]) == (3, 1)
    assert data["summary"]["points_to_fix"] == pytest.approx(15.0)  # 30 of 200
    for key in ("PQ", "RQ", "SQ", "PQ_th", "PQ_st", "mIoU", "LSTQ", "S_assoc", "S_cls"):
        assert key in data["summary"]  # existing keys kept
    assert data["info"]["points_to_fix_in_ground_pct"] == pytest.approx(15.0)
    assert all("to_fix_pct" in r for r in data["per_class"])
    table = format_result(data)
    for text in ("annotator effort", "clicks", "to fix %", "in ground", "split", "Annotator effort: clicks"):
        assert text in table, text
    lines = table.splitlines()
    values = lines[next(i for i, line in enumerate(lines) if line.split()[:2] == ["clicks", "to"]) + 1].split()
    # clicks, to fix %, in ground, in objects, unlabelled, split, split %, instances
    assert values == ["3", "15.0", "15.0", "0.0", "0.0", "1", "100.0", "1"]
    html_table = report.tables_html(data, get_class_map())
    assert "<th>clicks</th>" in html_table and "<th>to fix %</th>" in html_table and "<th>split</th>" in html_table
    # an eval.json written before the effort figures still formats, without the effort line
    for row_ in data["per_class"]:
        del row_["to_fix_pct"]
    for key in ("clicks", "points_to_fix", "things_split"):
        del data["summary"][key]
    assert "annotator effort" not in format_result(data)
    assert "<th>clicks</th>" not in report.tables_html(data, get_class_map())


def test_cli_passes_ground_segments(tmp_path: Path, capsys):
    """Fixture run: per frame a car (60 points, id 7) on road (ids 1 and 2, 70 points each), 3 frames.
    All ids < 1000, so all segments are ground; nothing to fix; 3 clicks; the car is one instance
    with one id, not split."""
    run, gt_seq = write_kitti(tmp_path)
    assert cli.main(["--run", str(run), "--gt", str(gt_seq)]) == 0
    data = json.loads((run / "eval.json").read_text())
    assert data["summary"]["clicks"] == 3
    assert data["summary"]["points_to_fix"] == pytest.approx(0.0)
    assert data["summary"]["things_split"] == 0 and data["info"]["gt_thing_instances"] == 1
    assert data["info"]["points_to_fix_in_ground_pct"] == pytest.approx(0.0)
    assert data["info"]["ground_segment_ids"] == f"1..{cli.OBJECT_ID_BASE - 1}"
    assert "annotator effort" in capsys.readouterr().out
