"""The realistic street ``urban_real`` (issue 16 item 3) and the easy ``urban`` it leaves alone.

``urban_real`` must be deterministic, keep SemanticKITTI ids and unique thing instances, and
show what real streets show and ``urban`` avoids: cars against walls, fences and vegetation,
crowns over cars and roofs, poles among trees, fences in vegetation, 8-15 cm kerbs, grass
strips beside the sidewalks, road / parking / sidewalk intensities that overlap, and a sensor
whose beams are calibrated differently.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from salt_sim import classes as C
from salt_sim.cli import build_parser, main
from salt_sim.materials import mat
from salt_sim.realism import SensorRealism
from salt_sim.scenarios import SCENARIOS, build_scene
from salt_sim.scene_real import PARKING_WIDTH, ROAD_HALF
from salt_sim.sensors import MODELS, firing_pattern
from salt_sim.simulate import simulate

# sha256 of ``urban`` as the committed code makes it (before urban_real existed): the easy
# scenario must stay byte-identical (the demo bags and other tests depend on it).
URBAN_SCENE_SHA = "0aa26e92070f5930114db9b846bc4034509f2658305bbb746f8740766e9e6ec1"
URBAN_FRAMES_SHA = "0dcae3e0a29374e4c2009b6046508ae53f18e01ece32a0b424dce6bcaab0c589"


def _world(frames) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(world xyz, semantic, instance, intensity, range) of the first sensor over ``frames``."""
    parts = []
    for frame in frames:
        s = frame.sensors[0]
        T = frame.pose @ s.extrinsic
        local = np.stack([s.points[k] for k in "xyz"], axis=1).astype(np.float64)
        parts.append((local @ T[:3, :3].T + T[:3, 3], s.semantic, s.instance, s.points["intensity"],
                      np.linalg.norm(local, axis=1)))
    return tuple(np.concatenate(p) for p in zip(*parts, strict=True))


@pytest.fixture(scope="module")
def real_points():
    return _world(simulate("urban_real", "hdl64", 3, seed=0, density=0.5, start_frame=10))


@pytest.fixture(scope="module")
def easy_points():
    return _world(simulate("urban", "hdl64", 3, seed=0, density=0.5, start_frame=10))


@pytest.fixture(scope="module")
def real_scene():
    return build_scene("urban_real", 0)


# --------------------------------------------------------------------------- the scenario list, urban unchanged
def test_scenarios_and_cli_list_urban_real():
    assert SCENARIOS[:2] == ("urban", "urban_real")
    help_text = build_parser().format_help()
    assert "urban_real" in help_text and "easy" in help_text


def test_urban_is_unchanged():
    scene = build_scene("urban", 0)
    h = hashlib.sha256()
    for table in scene.static.tables.values():
        for array in (table.geometry, table.semantic, table.instance, table.material, table.scale,
                      table.mean_free_path):
            h.update(np.ascontiguousarray(array).tobytes())
    h.update(scene.ground.regions.tobytes())
    assert h.hexdigest() == URBAN_SCENE_SHA
    assert scene.realism is None
    h = hashlib.sha256()
    for frame in simulate("urban", "hdl64", 2, seed=3, density=0.1, start_frame=40):
        for s in frame.sensors:
            h.update(s.points.tobytes())
            h.update(s.labels.tobytes())
        h.update(frame.pose.tobytes())
    assert h.hexdigest() == URBAN_FRAMES_SHA


# --------------------------------------------------------------------------- determinism, ids
def test_urban_real_bags_are_deterministic(tmp_path):
    outs = []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        out = tmp_path / name / "real.mcap"
        assert main(["--scenario", "urban_real", "--lidar", "hdl64", "--frames", "2", "--seed", "5", "--density",
                     "0.1", "--out", str(out), "--quiet"]) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    serial = list(simulate("urban_real", "hdl64", 2, seed=5, density=0.05, start_frame=3))
    parallel = list(simulate("urban_real", "hdl64", 2, seed=5, density=0.05, start_frame=3, workers=2))
    for x, y in zip(serial, parallel, strict=True):
        assert x.sensors[0].points.tobytes() == y.sensors[0].points.tobytes()
    a = next(simulate("urban_real", "vlp16", 1, seed=5, density=0.2))
    b = next(simulate("urban_real", "vlp16", 1, seed=6, density=0.2))
    assert a.sensors[0].points.tobytes() != b.sensors[0].points.tobytes()
    assert build_scene("urban_real", 5).static.tables["box"].geometry.tobytes() != \
        build_scene("urban_real", 6).static.tables["box"].geometry.tobytes()


def test_urban_real_classes_and_unique_instances(real_scene, real_points):
    scene = real_scene
    present = set(scene.ground.regions[:, 5].astype(int)) | {scene.ground.default_semantic}
    for table in scene.static.tables.values():
        present |= set(table.semantic.tolist())
    present |= {o.semantic for o in scene.dynamic}
    assert {C.ROAD, C.PARKING, C.SIDEWALK, C.OTHER_GROUND, C.TERRAIN, C.LANE_MARKING, C.BUILDING, C.FENCE,
            C.VEGETATION, C.TRUNK, C.POLE, C.TRAFFIC_SIGN, C.CAR, C.MOVING_CAR, C.MOVING_PERSON,
            C.MOVING_BICYCLIST} <= present
    assert present <= set(C.NAMES)
    # Every thing has its own id: the primitives of one id form one object, ids are not reused.
    centres: dict[int, list[np.ndarray]] = {}
    for table in scene.static.tables.values():
        for row, semantic, instance in zip(table.geometry, table.semantic, table.instance, strict=True):
            assert (instance > 0) == (semantic in C.THING_CLASSES)
            if instance:
                centres.setdefault(int(instance), []).append(row[:2])
    for instance, points in centres.items():
        points = np.asarray(points)
        assert np.linalg.norm(points - points.mean(axis=0), axis=1).max() < 3.0, instance
    dynamic_ids = [o.instance for o in scene.dynamic]
    assert len(set(dynamic_ids)) == len(dynamic_ids) and not set(dynamic_ids) & set(centres)
    assert set(scene.instance_names) == set(centres) | set(dynamic_ids)
    assert sum(1 for name in scene.instance_names.values() if name == "car") > 30
    _, semantic, instance, _, _ = real_points
    things = np.isin(semantic, list(C.THING_CLASSES))
    assert np.all(instance[things] > 0) and np.all(instance[~things] == 0)


# --------------------------------------------------------------------------- touching layouts
def _footprints(table, mask) -> np.ndarray:
    """Axis-aligned (cx, cy, hx, hy, z0, z1) of boxes (any yaw) or ellipsoids."""
    g = table.geometry[mask]
    if g.shape[1] == 7:     # box: cx cy cz hx hy hz yaw
        c, s = np.abs(np.cos(g[:, 6])), np.abs(np.sin(g[:, 6]))
        hx, hy = c * g[:, 3] + s * g[:, 4], s * g[:, 3] + c * g[:, 4]
        return np.stack([g[:, 0], g[:, 1], hx, hy, g[:, 2] - g[:, 5], g[:, 2] + g[:, 5]], axis=1)
    return np.stack([g[:, 0], g[:, 1], g[:, 3], g[:, 4], g[:, 2] - g[:, 5], g[:, 2] + g[:, 5]], axis=1)


def _gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len a, len b) horizontal gap between axis-aligned footprints (0 where they overlap)."""
    dx = np.maximum(np.abs(a[:, None, 0] - b[None, :, 0]) - a[:, None, 2] - b[None, :, 2], 0.0)
    dy = np.maximum(np.abs(a[:, None, 1] - b[None, :, 1]) - a[:, None, 3] - b[None, :, 3], 0.0)
    return np.hypot(dx, dy)


def _car_points_near(points, radius: float = 0.3) -> int:
    xyz, semantic = points[0], points[1]
    car = xyz[np.isin(semantic, [C.CAR, C.MOVING_CAR])]
    other = xyz[np.isin(semantic, [C.BUILDING, C.FENCE, C.VEGETATION])]
    distance, _ = cKDTree(other).query(car, distance_upper_bound=radius)
    return int(np.isfinite(distance).sum())


def test_cars_touch_walls_fences_and_vegetation(real_scene, real_points, easy_points):
    boxes = real_scene.static.tables["box"]
    cars = _footprints(boxes, (boxes.semantic == C.CAR) & (boxes.material == mat("car_paint")))
    touching = {}
    for cls in (C.BUILDING, C.FENCE, C.VEGETATION):
        touching[cls] = int((_gaps(cars, _footprints(boxes, boxes.semantic == cls)).min(axis=1) <= 0.3).sum())
    assert min(touching.values()) >= 3 and sum(touching.values()) >= 10, touching
    # Seen by the sensor: car points within 0.3 m of wall / fence / vegetation points.
    near_real, near_easy = _car_points_near(real_points), _car_points_near(easy_points)
    assert near_real >= 20 and near_easy < near_real / 2, (near_real, near_easy)


def test_crowns_over_cars_and_roofs_poles_among_trees_fences_in_vegetation(real_scene):
    boxes, ellipsoids = real_scene.static.tables["box"], real_scene.static.tables["ellipsoid"]
    cylinders = real_scene.static.tables["cylinder"]
    crowns = _footprints(ellipsoids, ellipsoids.semantic == C.VEGETATION)
    cars = _footprints(boxes, boxes.semantic == C.CAR)
    buildings = _footprints(boxes, boxes.semantic == C.BUILDING)
    # Crowns above a car (horizontally over it, higher than its roof).
    over = (_gaps(crowns, cars) == 0) & (crowns[:, None, 4] > cars[None, :, 5])
    assert over.any(axis=0).sum() >= 5
    # Crowns reaching over roofs: over the footprint and above the roof top.
    over_roof = (_gaps(crowns, buildings) == 0) & (crowns[:, None, 5] > buildings[None, :, 5])
    assert over_roof.any(axis=0).sum() >= 3
    # Crowns reaching over the sidewalk and the road (beyond the kerb line).
    assert (np.abs(crowns[:, 1]) - crowns[:, 3] < 4.0).sum() >= 10
    # Poles (lamps, sign posts) among the trees.
    trunks = cylinders.geometry[cylinders.semantic == C.TRUNK][:, :2]
    poles = cylinders.geometry[cylinders.semantic == C.POLE][:, :2]
    nearest = cKDTree(trunks).query(poles)[0]
    assert (nearest < 2.1).sum() >= 8
    # Fences running through vegetation, climbers and hedges against façades.
    fences = _footprints(boxes, boxes.semantic == C.FENCE)
    vegetation = np.concatenate([_footprints(boxes, boxes.semantic == C.VEGETATION), crowns])
    assert (_gaps(fences, vegetation).min(axis=1) == 0).sum() >= 5
    hedges = _footprints(boxes, boxes.semantic == C.VEGETATION)
    assert (_gaps(hedges, buildings).min(axis=1) <= 0.05).sum() >= 5


# --------------------------------------------------------------------------- kerbs, terrain strips
def test_kerbs_between_road_and_sidewalk_are_8_to_15_cm(real_scene, real_points):
    slabs = real_scene.static.tables["slab"]
    offsets = slabs.geometry[slabs.semantic == C.SIDEWALK][:, 5]
    assert offsets.min() >= 0.08 and offsets.max() <= 0.15
    # Measured in the points: 1 m cells of sidewalk against the road / parking-lane cells within
    # 2 m (the street's, not the parking courts behind the sidewalk, which are at sidewalk level).
    xyz, semantic, _, _, ranges = real_points
    height = xyz[:, 2] - real_scene.ground.height(xyz[:, 0], xyz[:, 1])
    street = np.abs(xyz[:, 1]) < ROAD_HALF + PARKING_WIDTH
    cells = np.floor(xyz[:, :2]).astype(np.int64)
    walk_cells: dict[tuple[int, int], list[float]] = {}
    low_cells: dict[tuple[int, int], list[float]] = {}
    for i in np.flatnonzero((ranges < 25) & ((semantic == C.SIDEWALK) | (street & np.isin(semantic, [C.ROAD,
                                                                                                       C.PARKING])))):
        key = (int(cells[i, 0]), int(cells[i, 1]))
        (walk_cells if semantic[i] == C.SIDEWALK else low_cells).setdefault(key, []).append(height[i])
    steps: dict[int, list[float]] = {-1: [], 1: []}
    for (ci, cj), values in walk_cells.items():
        lows = [v for di in range(-2, 3) for dj in range(-2, 3) for v in low_cells.get((ci + di, cj + dj), [])]
        if len(values) >= 3 and len(lows) >= 3:
            steps[1 if cj >= 0 else -1].append(np.median(values) - np.median(lows))
    for side, values in steps.items():
        true_kerb = offsets[np.sign(slabs.geometry[slabs.semantic == C.SIDEWALK][:, 1]) == side][0]
        assert len(values) >= 10, side
        # within the 1-2 cm range noise and the 1 cm per-beam bias of the true 8-15 cm kerb
        assert np.median(values) == pytest.approx(true_kerb, abs=0.012), (side, np.median(values), true_kerb)
        assert 0.07 <= np.median(values) <= 0.16


def test_grass_strips_beside_the_sidewalks(real_scene, real_points):
    slabs = real_scene.static.tables["slab"]
    g = slabs.geometry
    walk = _footprints_slab(g[slabs.semantic == C.SIDEWALK])
    grass = _footprints_slab(g[slabs.semantic == C.TERRAIN])
    assert (_gaps(grass, walk).min(axis=1) < 0.01).sum() >= 10
    xyz, semantic, _, _, _ = real_points
    terrain, sidewalk = xyz[semantic == C.TERRAIN], xyz[semantic == C.SIDEWALK]
    distance, _ = cKDTree(sidewalk).query(terrain, distance_upper_bound=0.3)
    assert np.isfinite(distance).sum() >= 100


def _footprints_slab(g: np.ndarray) -> np.ndarray:
    c, s = np.abs(np.cos(g[:, 4])), np.abs(np.sin(g[:, 4]))
    hx, hy = c * g[:, 2] + s * g[:, 3], s * g[:, 2] + c * g[:, 3]
    return np.stack([g[:, 0], g[:, 1], hx, hy, g[:, 5], g[:, 5]], axis=1)


# --------------------------------------------------------------------------- intensity, sensor
def _overlap(a: np.ndarray, b: np.ndarray) -> float:
    """Overlap coefficient of two intensity histograms (1 = same distribution, 0 = disjoint)."""
    ha = np.histogram(a, bins=64, range=(0, 256))[0] / len(a)
    hb = np.histogram(b, bins=64, range=(0, 256))[0] / len(b)
    return float(np.minimum(ha, hb).sum())


def test_intensity_spread_per_material_overlaps(real_points, easy_points):
    _, semantic, _, intensity, ranges = real_points
    near = ranges < 30
    values = {c: intensity[near & (semantic == c)] for c in (C.ROAD, C.PARKING, C.SIDEWALK, C.TERRAIN)}
    for c, v in values.items():
        assert v.size > 1000, c
        assert v.std() > 0.35 * v.mean(), (c, v.mean(), v.std())          # a wide distribution, not one value
    road, sidewalk = values[C.ROAD], values[C.SIDEWALK]
    assert np.percentile(road, 75) > np.percentile(sidewalk, 25)
    assert _overlap(road, sidewalk) > 0.6 and _overlap(values[C.PARKING], road) > 0.8
    assert _overlap(values[C.TERRAIN], sidewalk) > 0.5
    _, e_semantic, _, e_intensity, e_ranges = easy_points
    e_near = e_ranges < 30
    easy = _overlap(e_intensity[e_near & (e_semantic == C.ROAD)], e_intensity[e_near & (e_semantic == C.SIDEWALK)])
    assert easy < 0.3                                                     # the easy street keeps them apart
    assert (intensity[semantic == C.ROAD] == 0).mean() > 0.02             # weak returns read 0, as in KITTI


def test_per_beam_calibration_and_range_bias():
    realism = build_scene("urban_real", 3).realism
    assert isinstance(realism, SensorRealism)
    gain, offset, bias = realism.calibration(3, "hdl64", 64)
    again = SensorRealism().calibration(3, "hdl64", 64)
    assert all(np.array_equal(x, y) for x, y in zip((gain, offset, bias), again, strict=True))
    assert not np.array_equal(gain, SensorRealism().calibration(4, "hdl64", 64)[0])
    assert 0.12 < np.std(np.log(gain)) < 0.35 and np.ptp(gain) > 0.4
    assert 0.003 < np.std(bias) < 0.02                                    # ~1 cm per-beam range bias
    assert MODELS["hdl64"].range_noise <= 0.02                              # plus 1-2 cm noise per return
    # The same surface (same raw value) reads differently on different beams.
    pattern = firing_pattern(MODELS["hdl64"], 0, density=0.05)
    index = np.arange(pattern.directions.shape[0])
    beams, n_beams = realism.beams(MODELS["hdl64"], pattern, index)
    assert n_beams == 64 and np.array_equal(beams, pattern.ring.astype(np.intp))
    value = realism.intensity(np.full(index.size, 60.0, np.float32), 3, "hdl64", beams, n_beams,
                              np.random.default_rng(0))
    per_beam = np.array([np.median(value[beams == k]) for k in range(64)])
    assert np.ptp(per_beam) > 25 and value.min() >= 0 and value.max() <= 255
    livox = firing_pattern(MODELS["mid360"], 0, density=0.01)
    assert realism.beams(MODELS["mid360"], livox, np.arange(10))[1] == 4
