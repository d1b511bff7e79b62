"""salt report: a self-contained HTML page with tables and embedded pictures."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import cv2
import numpy as np
from eval_fixtures import write_bags, write_kitti

from salt_eval import cli, report
from salt_eval.pictures import BACKGROUND, bev_bounds, ceiling_height, class_bars, render_bev, segment_colours


def _embedded_pngs(page: str) -> list[np.ndarray]:
    images = []
    for data in re.findall(r'src="data:image/png;base64,([^"]+)"', page):
        images.append(cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR))
    return images


def test_report_with_ground_truth_and_run_pictures(tmp_path: Path):
    run, gt_seq = write_kitti(tmp_path)
    (run / "pictures" / "ground").mkdir(parents=True)
    cv2.imwrite(str(run / "pictures" / "ground" / "pseudo_000000.png"), np.full((20, 40, 3), 200, np.uint8))
    assert report.main([str(run), "--gt", str(gt_seq), "--frames", "2"]) == 0
    page = (run / "report.html").read_text()
    assert "http://" not in page and "https://" not in page  # nothing loaded from the network
    for text in ("PQ_th", "LSTQ", "Per class", "classes present in the ground truth",
                 "ground/pseudo_000000.png", "semantic-oracle class"):
        assert text in page, text
    images = _embedded_pngs(page)
    # bars + per-frame chart + 2 frames + accumulated + legend + the run's picture
    assert len(images) == 7 and all(img is not None and img.size for img in images)
    # 2 x 2: segments | oracle classes / ground truth | match status
    assert images[2].shape[:2] == (2 * report.PANEL + 8, 2 * report.PANEL + 8)
    assert "matched" in page and "Per frame" in page


def test_report_uses_recorded_ground_truth_and_bags(tmp_path: Path):
    gt_bag, run = write_bags(tmp_path)
    assert cli.main(["--run", str(run), "--gt", str(gt_bag)]) == 0
    out = tmp_path / "page.html"
    assert report.main([str(run), "--out", str(out)]) == 0  # gt found in eval.json
    page = out.read_text()
    assert "semantic-oracle class" in page and "No PNGs under" in page


def test_report_without_ground_truth(tmp_path: Path):
    run, _ = write_kitti(tmp_path)
    assert report.main([str(run)]) == 0
    page = (run / "report.html").read_text()
    assert "No ground truth given" in page and "no ground truth to compare with" in page
    assert len(_embedded_pngs(page)) == 4  # 3 frames + accumulated, prediction only


def test_pictures_draw_something():
    xyz = np.array([[0, 0, 0], [5, 5, 1], [np.nan, 0, 0]], np.float32)
    image = render_bev(xyz, segment_colours(np.array([1, 2, 3])), (0.0, 0.0, 10.0), size=100)
    assert image.shape == (100, 100, 3)
    assert (image[50, 50] != BACKGROUND).any() and (image[0, 0] == BACKGROUND).all()
    colours = segment_colours(np.array([0, 1, 2, 1]))
    assert (colours[1] == colours[3]).all() and (colours[1] != colours[2]).any()
    bars = class_bars([{"class": "car", "index": 1, "thing": True, "PQ": 50.0, "IoU": 70.0}],
                      report.get_class_map())
    assert bars.shape[1] == 760


def test_report_finds_the_input_bag_in_run_json(tmp_path: Path):
    gt_bag, run = write_bags(tmp_path)
    (run / "run.json").write_text(json.dumps({"bag": str(gt_bag), "frames_out": 2}))
    assert report.main([str(run)]) == 0
    page = (run / "report.html").read_text()
    assert "semantic-oracle class" in page and "PQ_th" in page


def test_ceiling_is_found_indoors_only_and_view_fits_the_points():
    rng = np.random.default_rng(0)
    floor = np.c_[rng.uniform(0, 10, (3000, 2)), np.zeros(3000)]
    walls = np.c_[rng.uniform(0, 10, (1000, 2)), rng.uniform(0, 3, 1000)]
    ceiling = np.c_[rng.uniform(0, 10, (2000, 2)), np.full(2000, 3.0)]
    cap = ceiling_height(np.r_[floor, walls, ceiling][:, 2], 0.0)
    assert cap is not None and 2.5 < cap < 3.0
    assert ceiling_height(np.r_[floor, walls][:, 2], 0.0) is None
    cx, cy, half = bev_bounds(np.r_[floor, walls].astype(np.float32), np.array([5.0, 5.0, 0.0]))
    assert 4.5 < cx < 5.5 and 4.5 < cy < 5.5 and 5.0 <= half < 6.0
