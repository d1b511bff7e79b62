"""Ground regions on the real labelled scans of ../shared/data/real-labelled/ (no score thresholds here:
the figures are benchmarks, BENCHMARKS.md; these check that real sensors' data goes through)."""

from pathlib import Path

import numpy as np
import pytest

from salt_eval.metrics import evaluate_sequence
from salt_ground.ground_regions import GroundRegionConfig, GroundRegions, beam_groups
from salt_ground.ground_split import GroundSplitConfig, estimate_sensor_height, split_ground

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-labelled"
SCANS = ["kitti-scan", "rellis3d-offroad"]


def load(name: str) -> tuple[np.ndarray, np.ndarray]:
    scan = np.fromfile(REAL / name / "velodyne" / "000000.bin", dtype=np.float32).reshape(-1, 4)
    labels = np.fromfile(REAL / name / "labels" / "000000.label", dtype=np.uint32)
    return scan, labels


@pytest.mark.parametrize("name", SCANS)
@pytest.mark.skipif(not REAL.exists(), reason="../shared/data/real-labelled is not next to this checkout")
def test_real_scan_gets_stable_ground_regions_and_effort_figures(name):
    scan, labels = load(name)
    returned = np.linalg.norm(scan[:, :3], axis=1) > 0.5  # RELLIS marks no-return points as (0, 0, 0)
    xyz, intensity = scan[returned, :3].astype(np.float64), scan[returned, 3]
    config = GroundSplitConfig(beams=64, sensor_height_m=estimate_sensor_height(xyz))
    ground = split_ground(xyz, config)
    assert 0.2 < ground.mean() < 0.9
    intensity = np.clip(intensity / np.percentile(intensity, 99), 0.0, 1.0)  # the odometry's normalisation
    beam = beam_groups(xyz[ground])
    runs = [GroundRegions(GroundRegionConfig()).add_frame(xyz[ground], intensity[ground], beam=beam)
            for _ in range(2)]
    ids = runs[0]
    np.testing.assert_array_equal(runs[0], runs[1])  # deterministic
    assert ids.min() >= 1 and ids.max() <= 996 and len(np.unique(ids)) > 5
    # the whole scan as a presegmentation: ground regions, every object point one segment
    segment = np.full(len(scan), 1000, np.uint32)
    segment[np.flatnonzero(returned)[ground]] = ids
    result = evaluate_sequence(np.zeros(len(scan), np.int64), labels, segment, "semantic-kitti",
                               pred_is_ground=segment < 1000).to_dict()
    summary, info = result["summary"], result["info"]
    assert 0.0 <= summary["points_to_fix"] <= 100.0
    assert 1 <= summary["clicks"] <= len(np.unique(ids)) + 1  # ids of >= 50 points, and the object segment
    assert info["points_to_fix_in_ground_pct"] + info["points_to_fix_in_objects_pct"] <= summary["points_to_fix"] + 1e-6
