"""The camera path on the real RELLIS-3D frame of ../shared/data/real-labelled/rellis3d-offroad/ (scan, labels,
its undistorted camera image and KITTI-format calib). No score thresholds of the whole pipeline here (the
figures are benchmarks: benchmarks/bench_camera_real.py); these check that the association lands the points
on the right things and that the refinement of a LiDAR-only labelling does not make it worse."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from salt_camera import CameraModel, CameraView, associate, label_with_cameras, point_segments, segment_image
from salt_common.wire import FIRST_OBJECT_ID, OBJECT_ID_BASE, UNSEGMENTED_OBJECT_ID
from salt_eval.metrics import evaluate_sequence
from salt_ground.ground_regions import GroundRegionConfig, GroundRegions, beam_groups
from salt_ground.ground_split import GroundSplitConfig, estimate_sensor_height, split_ground

RELLIS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-labelled" / "rellis3d-offroad"
pytestmark = pytest.mark.skipif(not (RELLIS / "image_2").is_dir(),
                                reason=f"{RELLIS} (the real data, ../shared next to this checkout) is absent")
PERSON = 30


@pytest.fixture(scope="module")
def frame():
    scan = np.fromfile(RELLIS / "velodyne" / "000000.bin", dtype=np.float32).reshape(-1, 4)
    gt = np.fromfile(RELLIS / "labels" / "000000.label", dtype=np.uint32)
    image = cv2.imread(str(RELLIS / "image_2" / "000000.png"), cv2.IMREAD_COLOR)
    model, T = CameraModel.from_kitti_calib(RELLIS / "calib" / "000000.txt")
    return scan, gt, image, model, T


def test_points_land_on_their_things_in_the_image(frame):
    scan, gt, image, model, T = frame
    assert (model.width, model.height) == (image.shape[1], image.shape[0]) == (1920, 1200)
    result = associate(scan[:, :3], T, model)
    semantic = gt & 0xFFFF
    assert 5000 < result.n_visible < 10000  # a 37-degree camera sees ~12 % of the returns
    # the person walking ahead: all the LiDAR's person points in view are seen, in the left third
    person = result.visible & (semantic == PERSON)
    assert person.sum() > 100
    assert np.median(result.pixel_rc[person, 1]) < model.width / 3
    # the image's segments follow its content: most of the person's points in one or two image segments, and
    # the points of an image segment mostly of one class (puddles apart from grass apart from bushes)
    segments = segment_image(image, bgr=True)
    seg = point_segments(result, segments)
    _, counts = np.unique(seg[person], return_counts=True)
    assert np.sort(counts)[-2:].sum() > 0.7 * person.sum()
    seen = result.visible & (semantic > 0)
    pairs = np.unique(seg[seen].astype(np.int64) * 1000 + semantic[seen], return_counts=True)
    majority = {}
    for key, count in zip(*pairs, strict=True):
        majority[key // 1000] = max(majority.get(key // 1000, 0), count)
    purity = sum(majority.values()) / seen.sum()
    one_segment = np.bincount(semantic[seen]).max() / seen.sum()  # all in one segment
    print(f"image segments {segments.max() + 1}, class purity of the seen points {purity:.3f} "
          f"(one segment: {one_segment:.3f})")
    assert purity > 0.7 and purity > one_segment + 0.25  # 0.80 vs 0.40 on 2026-12-18


def test_refining_a_lidar_only_labelling_does_not_add_points_to_fix(frame):
    scan, gt, image, model, T = frame
    returned = np.linalg.norm(scan[:, :3], axis=1) > 0.5  # RELLIS marks no-return points as (0, 0, 0)
    xyz = scan[returned, :3].astype(np.float64)
    intensity = np.clip(scan[returned, 3] / np.percentile(scan[returned, 3], 99), 0.0, 1.0)
    ground = split_ground(xyz, GroundSplitConfig(beams=64, sensor_height_m=estimate_sensor_height(xyz)))
    labels = np.full(len(xyz), UNSEGMENTED_OBJECT_ID, np.uint32)  # the objects: not segmented at all
    labels[ground] = GroundRegions(GroundRegionConfig()).add_frame(xyz[ground], intensity[ground],
                                                                  beam=beam_groups(xyz[ground]))
    view = CameraView(image=image, model=model, T_cam_from_lidar=T, bgr=True)
    result = label_with_cameras(xyz, labels, [view], is_ground=ground)
    out = result.labels
    assert result.stats.object_segments_added > 0 and result.stats.ground_points_moved > 0
    assert ((out < OBJECT_ID_BASE) == ground).all()  # ground stays ground, objects stay objects
    new = np.setdiff1d(np.unique(out), np.unique(labels))
    assert (new >= FIRST_OBJECT_ID).all()  # new ids never collide with the LiDAR path's
    np.testing.assert_array_equal(out[result.point_segment < 0], labels[result.point_segment < 0])

    def to_fix(pred):
        summary = evaluate_sequence(np.zeros(len(pred), np.int64), gt[returned], pred, class_map="semantic-kitti",
                                    pred_is_ground=pred < OBJECT_ID_BASE).to_dict()["summary"]
        return summary["points_to_fix"]

    assert to_fix(out) < to_fix(labels)
