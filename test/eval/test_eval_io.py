"""Round trips: tiny SemanticKITTI folders and tiny bags written here, read back by salt_eval.io."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from eval_fixtures import N_FRAMES, frame_arrays, write_bags, write_kitti

from salt_common import semantic_kitti
from salt_eval import cli
from salt_eval.io import EvalInputError, is_bag, load, load_bags, load_kitti


@pytest.mark.parametrize("nan_in_gt", [False, True])
def test_kitti_round_trip(tmp_path: Path, nan_in_gt: bool):
    run, gt_seq = write_kitti(tmp_path, nan_in_gt)
    data = load_kitti(run, gt_seq, with_points=True)
    assert data.frame_names == ["000000", "000001", "000002"]
    assert data.frame.shape == data.gt_label.shape == data.pred_segment.shape == (N_FRAMES * 200,)
    _, gt0, pred0 = frame_arrays(0)
    np.testing.assert_array_equal(data.gt_label[:200], gt0)
    np.testing.assert_array_equal(data.pred_segment[:200], pred0)
    # points of frame 1 moved by the pose (x + 2)
    xyz1 = frame_arrays(1)[0]
    np.testing.assert_allclose(data.xyz[data.frame_slice(1)], xyz1 + [2.0, 0, 0], atol=1e-5)
    np.testing.assert_allclose(data.origins[2], [4.0, 0, 0])


def test_kitti_misaligned_frame_is_an_error(tmp_path: Path):
    run, gt_seq = write_kitti(tmp_path)
    semantic_kitti.write_labels(gt_seq, 1, np.zeros(10, np.uint32))
    (gt_seq / "velodyne" / "000001.bin").unlink()
    with pytest.raises(EvalInputError, match="frame 000001"):
        load_kitti(run, gt_seq)


def test_cli_on_kitti_folders(tmp_path: Path, capsys):
    run, gt_seq = write_kitti(tmp_path)
    assert cli.main(["--run", str(run), "--gt", str(gt_seq)]) == 0
    out = capsys.readouterr().out
    assert "PQ" in out and "LSTQ" in out and "classes present in the ground truth" in out
    result = json.loads((run / "eval.json").read_text())
    assert result["summary"]["PQ"] == pytest.approx(100.0)
    assert result["summary"]["LSTQ"] == pytest.approx(100.0)
    assert result["info"]["frames"] == N_FRAMES
    assert cli.main(["--run", str(tmp_path / "nope"), "--gt", str(gt_seq)]) == 1


def test_bag_round_trip(tmp_path: Path):
    gt_bag, run = write_bags(tmp_path)
    data = load_bags(run, gt_bag, with_points=True, missing="skip")
    assert data.frame_names == ["000000", "000001"]
    assert any("not labelled by the run; skipped" in w for w in data.warnings)
    xyz1, gt1, pred1 = frame_arrays(1)
    np.testing.assert_array_equal(data.gt_label[data.frame_slice(1)], gt1)
    np.testing.assert_array_equal(data.pred_segment[data.frame_slice(1)], pred1)
    # sensor 1.5 m above base_link, base_link at x = 1 in world for frame 1
    np.testing.assert_allclose(data.xyz[data.frame_slice(1)], xyz1 + [1.0, 0, 1.5], atol=1e-5)
    assert load(run, gt_bag, missing="skip").frame.size == 400


@pytest.mark.parametrize("gt_name", ["sim_folder", "sim.db3"])
def test_bag_folder_and_sqlite_ground_truth(tmp_path: Path, gt_name: str):
    gt_bag, run = write_bags(tmp_path, gt_name)
    assert is_bag(gt_bag)
    data = load(run, gt_bag, with_points=True, missing="skip")
    assert data.frame_names == ["000000", "000001"] and data.frame.size == 400


def test_bag_clouds_the_run_missed_count_as_unlabelled(tmp_path: Path):
    gt_bag, run = write_bags(tmp_path)
    data = load_bags(run, gt_bag, with_points=True)
    assert data.frame_names == ["000000", "000001", "gt-000002"]
    assert any("counted as unlabelled (200 points)" in w for w in data.warnings)
    assert (data.pred_segment[data.frame_slice(2)] == 0).all()
    np.testing.assert_array_equal(data.gt_label[data.frame_slice(2)], frame_arrays(2)[1])


def test_kitti_frames_the_run_missed(tmp_path: Path):
    run, gt_seq = write_kitti(tmp_path)
    (run / "semantic_kitti" / "sequences" / "00" / "presegments" / "000001.label").unlink()
    assert load_kitti(run, gt_seq, missing="skip").frame_names == ["000000", "000002"]
    data = load_kitti(run, gt_seq, with_points=True)
    assert data.frame_names == ["000000", "000001", "000002"]
    assert (data.pred_segment[data.frame_slice(1)] == 0).all()
    assert np.isnan(data.xyz[data.frame_slice(1)]).all()


def test_cli_on_bags(tmp_path: Path):
    gt_bag, run = write_bags(tmp_path)
    out = tmp_path / "scores.json"
    assert cli.main(["--run", str(run), "--gt", str(gt_bag), "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    # frame 2 was not labelled: its car (60 points) and road are FNs, 1/3 of the points unlabelled
    car = next(r for r in result["per_class"] if r["class"] == "car")
    assert (car["TP"], car["FN"]) == (2, 1)
    assert result["info"]["unlabelled_pred_points"] == 200
    assert result["warnings"]
    assert cli.main(["--run", str(run), "--gt", str(gt_bag), "--json", str(out), "--missing", "skip"]) == 0
    assert json.loads(out.read_text())["summary"]["PQ"] == pytest.approx(100.0)
