"""Ground split: Patchwork++ wrapper, estimator reuse, indoor ceiling split, cloud field."""

from pathlib import Path

import numpy as np
import pytest
from ground_synthetic import room_scan

from salt_common.pointcloud import structured
from salt_common.wire import POINT_CEILING, POINT_GROUND, POINT_OBJECT
from salt_ground.cloud_fields import with_uint8_field
from salt_ground.ground_split import (
    GroundSplitConfig,
    GroundSplitter,
    classify_ground,
    patchwork_preset,
    split_ground,
    splitter_for,
)

KITTI = Path("/work/shared/data/kitti-00-real/velodyne/000003.bin")
STREET = GroundSplitConfig(sensor_height_m=1.73)  # a sensor frame 1.73 m above the street (KITTI)


def precision_recall(predicted: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    hits = np.count_nonzero(predicted & truth)
    return hits / max(np.count_nonzero(predicted), 1), hits / max(np.count_nonzero(truth), 1)


def street_scan(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """64-beam-like scan of a flat street 1.73 m below the sensor with two boxes and a wall."""
    rng = np.random.default_rng(seed)
    elevation = np.deg2rad(np.linspace(-24.8, 2.0, 64))
    azimuth = np.deg2rad(np.arange(0, 360, 0.4))
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    rays = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    t_ground = np.where(rays[:, 2] < 0, -1.73 / np.minimum(rays[:, 2], -1e-9), np.inf)
    t_wall = np.where(rays[:, 1] > 0, 12.0 / np.maximum(rays[:, 1], 1e-9), np.inf)  # wall at y = 12
    hit_wall = t_wall < t_ground
    t = np.minimum(t_ground, t_wall)
    keep = t < 70.0
    xyz = rays[keep] * t[keep, None]
    truth = ~hit_wall[keep]
    box = rng.uniform([5, -6, -1.7], [8, -3, 0.3], (3000, 3))  # a car-sized blob of points
    xyz = np.concatenate([xyz, box])
    truth = np.concatenate([truth, np.zeros(len(box), bool)])
    return (xyz + rng.normal(0, 0.01, xyz.shape)).astype(np.float32), truth


def test_street_ground_precision_recall():
    xyz, truth = street_scan()
    precision, recall = precision_recall(split_ground(xyz, STREET), truth)
    assert precision >= 0.97 and recall >= 0.9, (precision, recall)


def test_splitter_is_shared_per_config_and_scans_are_independent(capfd):
    config = STREET
    assert splitter_for(config) is splitter_for(GroundSplitConfig(sensor_height_m=1.73))
    assert splitter_for(config) is not splitter_for(GroundSplitConfig(sensor_height_m=1.5))
    xyz, truth = street_scan()
    splitter = GroundSplitter(config)
    first = splitter.ground_mask(xyz)
    for seed in range(1, 4):
        splitter.ground_mask(street_scan(seed)[0])
    # by default a scan starts from the configured thresholds: the same scan, the same answer
    np.testing.assert_array_equal(splitter.ground_mask(xyz), first)
    adaptive = GroundSplitter(GroundSplitConfig(sensor_height_m=1.73, adaptive=True))
    assert adaptive._estimator("ground") is adaptive._estimator("ground")
    assert splitter._estimator("ground") is not splitter._estimator("ground")
    assert "INITIALIZATION" not in capfd.readouterr().out  # Patchwork++'s constructor print is muted


def test_tiny_scan_is_all_objects():
    assert not split_ground(np.zeros((5, 3), np.float32), GroundSplitConfig()).any()
    assert classify_ground(np.zeros((0, 3), np.float32), GroundSplitConfig(indoor=True)).shape == (0,)


def test_outdoor_has_no_ceiling():
    xyz, _ = street_scan()
    labels = classify_ground(xyz, STREET)
    assert labels.dtype == np.uint8 and set(np.unique(labels)) <= {POINT_OBJECT, POINT_GROUND}
    # the flat band (default 0.1 m) is an indoor fact: outdoors it is off, as 0 would be
    assert STREET.flat_band_m > 0.0
    unbanded = GroundSplitConfig(sensor_height_m=1.73, flat_band_m=0.0)
    np.testing.assert_array_equal(labels, classify_ground(xyz, unbanded))


def test_ceiling_split_on_synthetic_room():
    xyz, truth = room_scan(floor_z=-1.0, ceiling_z=1.6)
    config = GroundSplitConfig(beams=16, sensor_height_m=1.0, indoor=True, ceiling_height_m=1.6, flat_band_m=0.0)
    labels = classify_ground(xyz, config)
    for label, min_precision in ((POINT_GROUND, 0.9), (POINT_CEILING, 0.8)):
        precision, recall = precision_recall(labels == label, truth == label)
        assert precision >= min_precision and recall >= 0.95, (label, precision, recall)
    # walls stay objects: most wall points are neither floor nor ceiling
    walls = truth == POINT_OBJECT
    assert np.mean(labels[walls] == POINT_OBJECT) >= 0.85


def test_base_frame_on_the_ground_is_shifted_for_patchwork():
    # the same room seen from a base frame on the floor (sensor 1 m above it): same labels
    xyz, truth = room_scan(floor_z=-1.0, ceiling_z=1.6)
    in_sensor = classify_ground(xyz, GroundSplitConfig(beams=16, sensor_height_m=1.0, indoor=True,
                                                        ceiling_height_m=1.6, flat_band_m=0.0))
    on_floor = xyz + np.array([0.0, 0.0, 1.0], np.float32)
    in_base = GroundSplitter(GroundSplitConfig(beams=16, sensor_height_m=0.0, indoor=True,
                                               ceiling_height_m=2.6, flat_band_m=0.0)).classify(on_floor)
    assert np.mean(in_base == in_sensor) > 0.99
    precision, recall = precision_recall(in_base == POINT_GROUND, truth == POINT_GROUND)
    assert precision >= 0.9 and recall >= 0.95


def test_flat_band_puts_low_furniture_back_to_objects():
    xyz, truth = room_scan(floor_z=-1.0, ceiling_z=1.6)
    # a sofa-like horizontal plate 0.4 m above the floor, 6 m away: a flat, upright patch
    grid = np.stack(np.meshgrid(np.arange(5.0, 7.0, 0.05), np.arange(-1.0, 1.0, 0.05)), -1).reshape(-1, 2)
    plate = np.column_stack([grid, np.full(len(grid), -0.6)]).astype(np.float32)
    cloud = np.concatenate([xyz, plate])
    config = GroundSplitConfig(beams=16, sensor_height_m=1.0, indoor=True, ceiling_height_m=1.6, flat_band_m=0.1)
    labels = GroundSplitter(config).classify(cloud)
    assert np.all(labels[len(xyz):] == POINT_OBJECT)
    precision, recall = precision_recall(labels[: len(xyz)] == POINT_GROUND, truth == POINT_GROUND)
    assert precision >= 0.9 and recall >= 0.95


def test_beams_pick_the_preset_and_validation():
    sparse, dense = GroundSplitConfig(beams=16).preset, GroundSplitConfig().preset
    assert sparse.num_min_pts < dense.num_min_pts
    assert sum(sparse.num_sectors_each_zone) < sum(dense.num_sectors_each_zone)
    assert (sparse.max_range_m, GroundSplitConfig(beams=32).preset.max_range_m, dense.max_range_m) == (50.0, 70.0, 80.0)
    assert GroundSplitConfig(beams=16, max_range_m=30.0).preset.max_range_m == 30.0  # 0 = the preset's range
    assert patchwork_preset(128) == patchwork_preset(64) == dense
    with pytest.raises(ValueError, match="max_range_m"):
        GroundSplitConfig(min_range_m=5.0, max_range_m=2.0).validate()
    with pytest.raises(ValueError, match="beams=0: 0 is below the minimum 1"):
        GroundSplitConfig(beams=0).validate()
    with pytest.raises(ValueError, match="no parameter 'bogus'"):
        split_ground(np.zeros((20, 3)), GroundSplitConfig(extra={"bogus": 1.0}))


@pytest.mark.skipif(not KITTI.exists(), reason="real KITTI scan not in this checkout's shared data")
def test_real_kitti_scan_ground_is_low_and_flat():
    scan = np.fromfile(KITTI, dtype=np.float32).reshape(-1, 4)
    mask = split_ground(scan[:, :3], STREET)
    assert 0.5 < mask.mean() < 0.65
    height = np.abs(scan[mask, 2] + 1.73)  # KITTI's Velodyne is 1.73 m above the road
    assert np.median(height) < 0.2 and np.percentile(height, 90) < 0.4  # kerbs and slopes: not all flat


def test_uint8_field_appended_and_overwritten():
    points = structured(x=np.arange(4, dtype=np.float32), y=np.zeros(4, np.float32),
                        z=np.ones(4, np.float32), ring=np.arange(4, dtype=np.uint16))
    labels = np.array([0, 1, 2, 1], np.uint8)
    out = with_uint8_field(points, "ground", labels)
    assert out.added and out.point_step == points.dtype.itemsize + 1 and out.offset == points.dtype.itemsize
    dtype = np.dtype({"names": list(points.dtype.names) + ["ground"],
                      "formats": [points.dtype[n] for n in points.dtype.names] + [np.uint8],
                      "offsets": [points.dtype.fields[n][1] for n in points.dtype.names] + [out.offset],
                      "itemsize": out.point_step})
    back = out.data.reshape(-1).view(dtype)
    np.testing.assert_array_equal(back["ground"], labels)
    np.testing.assert_array_equal(back["x"], points["x"])
    np.testing.assert_array_equal(back["ring"], points["ring"])
    again = with_uint8_field(back, "ground", labels[::-1].copy())
    assert not again.added and again.point_step == out.point_step
    np.testing.assert_array_equal(again.data.reshape(-1).view(dtype)["ground"], labels[::-1])
    with pytest.raises(ValueError, match="3 values for 4 points"):
        with_uint8_field(points, "ground", labels[:3])
