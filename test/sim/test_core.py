"""Simulator core: determinism, patterns, occlusion, materials, motion, instance ids."""

from __future__ import annotations

import numpy as np
import pytest

from salt_sim import classes as C
from salt_sim.ground import Ground, add_region
from salt_sim.materials import mat
from salt_sim.primitives import PrimitiveBuilder
from salt_sim.raycast import cast_rays
from salt_sim.scenarios import build_scene
from salt_sim.sensors import MODELS, directions_from_angles, firing_pattern, make_rig
from salt_sim.simulate import simulate


def _xyz(points: np.ndarray) -> np.ndarray:
    return np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)


def test_same_seed_same_frames_other_seed_other_frames():
    a = list(simulate("indoor", "vlp16", 2, seed=3, density=0.2))
    b = list(simulate("indoor", "vlp16", 2, seed=3, density=0.2))
    c = list(simulate("indoor", "vlp16", 2, seed=4, density=0.2))
    for fa, fb in zip(a, b, strict=True):
        assert fa.stamp_ns == fb.stamp_ns
        np.testing.assert_array_equal(fa.pose, fb.pose)
        for sa, sb in zip(fa.sensors, fb.sensors, strict=True):
            assert sa.points.tobytes() == sb.points.tobytes()
            assert sa.labels.tobytes() == sb.labels.tobytes()
    assert a[0].sensors[0].points.tobytes() != c[0].sensors[0].points.tobytes()


@pytest.mark.parametrize("model, rings, lo, hi", [("hdl64", 64, -24.33, 2.0), ("vlp32", 32, -25.0, 15.0),
                                                  ("vlp16", 16, -15.0, 15.0)])
def test_spinning_patterns(model, rings, lo, hi):
    pattern = firing_pattern(MODELS[model], 0, density=0.25)
    elevation = np.degrees(np.arcsin(pattern.directions[:, 2]))
    assert np.unique(pattern.ring).size == rings
    assert elevation.min() == pytest.approx(lo, abs=1e-6)
    assert elevation.max() == pytest.approx(hi, abs=1e-6)
    # ring 0 is the lowest beam, rings increase with elevation
    per_ring = [elevation[pattern.ring == r].mean() for r in range(rings)]
    assert np.all(np.diff(per_ring) > 0)
    azimuth = np.arctan2(pattern.directions[:, 1], pattern.directions[:, 0])
    assert np.ptp(np.unwrap(azimuth[pattern.ring == 0])) > 2 * np.pi * 0.99   # a full turn
    assert np.all(np.diff(pattern.time) >= 0) and pattern.time.max() < 0.1


def test_livox_patterns_fov_and_non_repetitive():
    mid = firing_pattern(MODELS["mid360"], 0)
    el = np.degrees(np.arcsin(mid.directions[:, 2]))
    az = np.degrees(np.arctan2(mid.directions[:, 1], mid.directions[:, 0]))
    assert mid.ring is None and mid.directions.shape[0] == 20000
    assert el.min() >= -7.0 - 1e-6 and el.max() <= 52.0 + 1e-6 and np.ptp(el) > 55
    assert np.histogram(az, bins=36, range=(-180, 180))[0].min() > 0      # 360 deg coverage
    hap = firing_pattern(MODELS["hap"], 0)
    el = np.degrees(np.arcsin(hap.directions[:, 2]))
    az = np.degrees(np.arctan2(hap.directions[:, 1], hap.directions[:, 0]))
    assert np.abs(az).max() <= 60.0 + 1e-6 and np.ptp(az) > 118
    assert el.min() >= -12.5 - 1e-6 and el.max() <= 12.5 + 1e-6 and np.ptp(el) > 24
    # Non-repetitive: each new frame fills directions the previous frames missed.
    for model in ("mid360", "hap"):
        cells = [set(map(tuple, np.floor(np.degrees(np.stack(
            [np.arctan2(p.directions[:, 1], p.directions[:, 0]), np.arcsin(p.directions[:, 2])], 1)) / 0.1)
            .astype(int))) for p in (firing_pattern(MODELS[model], i) for i in range(4))]
        union_1, union_4 = len(cells[0]), len(set().union(*cells))
        assert union_4 > 1.5 * union_1, model


def test_occlusion_box_behind_wall_gets_no_points():
    ground = Ground()
    b = PrimitiveBuilder()
    b.box((10.0, 0.0, 1.5), (0.3, 6.0, 3.0), 0.0, C.BUILDING, 0, mat("brick"))
    b.box((14.0, 0.0, 0.8), (1.0, 1.0, 1.6), 0.0, C.CAR, 7, mat("car_paint"))
    az, el = np.meshgrid(np.radians(np.linspace(-20, 20, 200)), np.radians(np.linspace(-8, 8, 40)))
    dirs = directions_from_angles(az.ravel(), el.ravel())
    origin = np.array([0.0, 0.0, 1.0])
    hits = cast_rays(origin, dirs, b.build(), ground, None, 100.0, np.random.default_rng(0))
    assert (hits.semantic == C.BUILDING).sum() > 1000
    assert not np.any(hits.semantic == C.CAR)
    # Without the wall the same box is seen, at the right range.
    b2 = PrimitiveBuilder()
    b2.box((14.0, 0.0, 0.8), (1.0, 1.0, 1.6), 0.0, C.CAR, 7, mat("car_paint"))
    hits2 = cast_rays(origin, dirs, b2.build(), ground, None, 100.0, np.random.default_rng(0))
    seen = hits2.semantic == C.CAR
    assert seen.sum() > 50 and np.all(hits2.instance[seen] == 7)
    points = origin + hits2.t[seen, None] * dirs[seen]
    assert np.all(np.abs(points[:, 0] - 13.5) < 1.01)
    # Nearest hit wins for every ray: the visible face is at x = 13.5.
    front = np.abs(dirs[seen, 1]) < 0.01
    assert np.allclose(points[front, 0], 13.5, atol=1e-4)


def test_ground_cylinder_ellipsoid_and_slab_geometry():
    ground = Ground()
    b = PrimitiveBuilder()
    b.cylinder(5.0, 0.0, 0.0, 3.0, 0.5, C.POLE, 0, mat("metal"))
    b.ellipsoid((0.0, 5.0, 1.0), (0.5, 0.5, 0.5), C.PERSON, 3, mat("skin_cloth"))
    b.slab(0.0, -5.0, 4.0, 2.0, 0.0, 0.15, C.SIDEWALK, mat("concrete"))
    origin = np.array([0.0, 0.0, 1.0])
    dirs = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, -0.8, -0.15], [0.6, 0.0, -0.8], [0, -0.8, -0.19]])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    hits = cast_rays(origin, dirs, b.build(), ground, None, 100.0, np.random.default_rng(0))
    assert hits.t[0] == pytest.approx(4.5, abs=1e-4) and hits.semantic[0] == C.POLE
    assert hits.t[1] == pytest.approx(4.5, abs=1e-4) and hits.instance[1] == 3
    p2 = origin + hits.t[2] * dirs[2]
    assert hits.semantic[2] == C.SIDEWALK and p2[2] == pytest.approx(0.15, abs=1e-3)
    p4 = origin + hits.t[4] * dirs[4]                       # the curb face
    assert hits.semantic[4] == C.SIDEWALK
    assert p4[1] == pytest.approx(-4.0, abs=1e-4) and p4[2] == pytest.approx(0.05, abs=1e-4)
    np.testing.assert_allclose(hits.normal[4], [0.0, 1.0, 0.0], atol=1e-6)
    assert hits.semantic[3] == ground.default_semantic
    assert (origin + hits.t[3] * dirs[3])[2] == pytest.approx(0, abs=1e-3)


def test_materials_have_distinct_intensity_distributions():
    regions: list[tuple] = []
    add_region(regions, 10.0, -3.0, 20.0, 6.0, 0.0, C.ROAD, mat("asphalt"))
    add_region(regions, 10.0, 3.0, 20.0, 6.0, 0.0, C.LANE_MARKING, mat("paint"))
    add_region(regions, 30.0, 0.0, 20.0, 12.0, 0.0, C.TERRAIN, mat("grass"))
    ground = Ground(regions=np.asarray(regions))
    from salt_sim.materials import intensity
    az, el = np.meshgrid(np.radians(np.linspace(-40, 40, 400)), np.radians(np.linspace(-20, -2, 60)))
    dirs = directions_from_angles(az.ravel(), el.ravel())
    origin = np.array([0.0, 0.0, 1.8])
    hits = cast_rays(origin, dirs, PrimitiveBuilder().build(), ground, None, 100.0, np.random.default_rng(0))
    ok = np.isfinite(hits.t)
    pts = origin + hits.t[ok, None] * dirs[ok]
    cos_i = np.abs(np.einsum("ij,ij->i", hits.normal[ok], dirs[ok]))
    value = intensity(pts, hits.material[ok], hits.scale[ok], hits.t[ok], cos_i, np.random.default_rng(1), 0)
    sem = hits.semantic[ok]
    near = hits.t[ok] < 12
    asphalt, paint = value[(sem == C.ROAD) & near], value[(sem == C.LANE_MARKING) & near]
    grass = value[sem == C.TERRAIN]
    assert asphalt.size > 100 and paint.size > 100 and grass.size > 100
    assert paint.mean() > asphalt.mean() + 30 and paint.mean() > 3 * asphalt.mean()
    assert grass.std() > 2 * asphalt.std()
    # Falloff with range and with incidence angle for one material.
    far_paint = value[(sem == C.LANE_MARKING) & (hits.t[ok] > 15)]
    assert far_paint.mean() < paint.mean()


def test_ground_is_not_flat_and_curbs_exist():
    scene = build_scene("urban", 0)
    x = np.linspace(-100, 100, 201)
    h = scene.ground.height(x, np.zeros_like(x))
    assert np.ptp(h) > 0.3
    frame = next(simulate("urban", "hdl64", 1, seed=0, density=0.25))
    s = frame.sensors[0]
    world = _xyz(s.points) @ (frame.pose @ s.extrinsic)[:3, :3].T + (frame.pose @ s.extrinsic)[:3, 3]
    road = world[s.semantic == C.PARKING]
    walk = world[s.semantic == C.SIDEWALK]
    ground_road = road[:, 2] - scene.ground.height(road[:, 0], road[:, 1])
    ground_walk = walk[:, 2] - scene.ground.height(walk[:, 0], walk[:, 1])
    assert abs(np.median(ground_road)) < 0.03
    assert np.median(ground_walk) == pytest.approx(0.15, abs=0.03)


def test_moving_car_keeps_its_instance_id():
    scene = build_scene("urban", 0)
    car_ids = {o.instance for o in scene.dynamic if o.semantic == C.MOVING_CAR}
    frames = list(simulate("urban", "hdl64", 4, seed=0, density=0.25))
    seen: dict[int, list[np.ndarray]] = {}
    for frame in frames:
        s = frame.sensors[0]
        T = frame.pose @ s.extrinsic
        world = _xyz(s.points) @ T[:3, :3].T + T[:3, 3]
        moving = s.semantic == C.MOVING_CAR
        assert set(np.unique(s.instance[moving])) <= car_ids
        for inst in np.unique(s.instance[moving]):
            seen.setdefault(int(inst), []).append(world[moving & (s.instance == inst)].mean(axis=0))
    tracked = [i for i, c in seen.items() if len(c) == len(frames)]
    assert tracked, "a moving car visible in every frame"
    for inst in tracked:
        obj = next(o for o in scene.dynamic if o.instance == inst)
        for index, centroid in enumerate(seen[inst]):
            x, y, _ = obj.mover.planar(index * 0.1 + 0.05)
            assert np.hypot(centroid[0] - x, centroid[1] - y) < 3.0     # the points are on that very car
        x0, y0, _ = obj.mover.planar(0.0)
        x3, y3, _ = obj.mover.planar(0.3)
        assert np.hypot(x3 - x0, y3 - y0) > 1.0                              # and it moved
    # Stuff classes carry instance 0, things an id > 0.
    s = frames[0].sensors[0]
    assert np.all(s.instance[np.isin(s.semantic, [C.ROAD, C.BUILDING, C.VEGETATION])] == 0)
    assert np.all(s.instance[np.isin(s.semantic, list(C.THING_CLASSES))] > 0)


def test_clouds_are_dense_and_in_range():
    frame = next(simulate("campus", "campus_rig", 1, seed=0, density=0.2))
    names = [s.name for s in frame.sensors]
    assert names == sorted(names) == ["hap", "mid360", "vlp32"]
    for s in frame.sensors:
        xyz = _xyz(s.points)
        r = np.linalg.norm(xyz, axis=1)
        model = MODELS[s.name]
        assert np.isfinite(xyz).all() and len(s.points) > 500
        assert r.max() <= model.max_range + 0.2 and r.min() >= model.min_range - 0.2
        assert s.semantic.shape == s.instance.shape == (len(s.points),)
        assert ("ring" in s.points.dtype.names) == model.has_ring
        assert s.points["time"].min() >= 0 and s.points["time"].max() < 0.1
        assert s.points["intensity"].min() >= 0 and s.points["intensity"].max() <= 255
    hap = next(s for s in frame.sensors if s.name == "hap")
    az = np.degrees(np.arctan2(hap.points["y"], hap.points["x"]))
    assert np.abs(az).max() < 61


def test_speed_profiles_stop_and_turn():
    urban = build_scene("urban", 0)
    t = np.arange(0.0, 12.0, 0.1)
    v = urban.ego.profile.speed(t)
    assert v.min() == 0.0 and 5.0 <= v.max() <= 15.0
    headings = urban.ego.planar(t)[2]
    assert np.ptp(headings) == pytest.approx(np.pi / 2, abs=0.05)          # a left turn
    indoor = build_scene("indoor", 0)
    vi = indoor.ego.profile.speed(t)
    assert vi.max() == pytest.approx(1.0, abs=0.15) and vi.min() < 0.05
    assert indoor.platform == "wheelchair"
    campus = build_scene("campus", 0)
    vc = campus.ego.profile.speed(t)
    assert vc.min() == 0.0 and 5.0 <= vc.max() <= 15.0


def test_rigs():
    rig = make_rig("campus_rig", 1.75)
    assert [m.name for m in rig] == ["hap", "mid360", "vlp32"]
    assert len({tuple(m.extrinsic[:3, 3]) for m in rig}) == 3
    assert [m.name for m in make_rig("vlp16,mid360", 1.0)] == ["mid360", "vlp16"]
    with pytest.raises(ValueError):
        make_rig("nope", 1.0)
    with pytest.raises(ValueError):
        make_rig("vlp16,vlp16", 1.0)


def test_scenario_classes():
    expected = {
        "urban": {C.ROAD, C.LANE_MARKING, C.SIDEWALK, C.PARKING, C.TERRAIN, C.BUILDING, C.FENCE, C.VEGETATION,
                  C.TRUNK, C.POLE, C.TRAFFIC_SIGN, C.CAR, C.MOVING_CAR, C.MOVING_PERSON, C.MOVING_BICYCLIST},
        "indoor": {C.FLOOR, C.CEILING, C.WALL, C.COLUMN, C.TABLE, C.SOFA, C.CHAIR, C.MANMADE, C.MOVING_PERSON},
        "campus": {C.ROAD, C.VEGETATION, C.TRUNK, C.BUILDING, C.BICYCLE, C.TERRAIN, C.MOVING_PERSON, C.CAR,
                   C.MOVING_CAR, C.MOVING_BICYCLIST},
    }
    for scenario, classes in expected.items():
        scene = build_scene(scenario, 0)
        present = set(scene.ground.regions[:, 5].astype(int)) | {scene.ground.default_semantic}
        for table in scene.static.tables.values():
            present |= set(table.semantic.tolist())
        present |= {o.semantic for o in scene.dynamic}
        if scene.ceiling is not None:
            present.add(scene.ceiling.semantic)
        assert classes <= present, (scenario, classes - present)


def test_imu_matches_the_ego_motion():
    frames = list(simulate("urban", "vlp16", 12, seed=0, density=0.05, start_frame=70))   # during the left turn
    samples = [s for f in frames for s in f.imu]
    assert len(samples) == 120
    stamps = np.array([s.stamp_ns for s in samples])
    assert np.all(np.diff(stamps) == 10_000_000)
    yaw_rate = np.array([s.angular_velocity[2] for s in samples])
    heading = [np.arctan2(f.pose[1, 0], f.pose[0, 0]) for f in frames]
    integrated = float(np.sum(yaw_rate[:-10]) * 0.01)
    assert integrated == pytest.approx(np.unwrap(heading)[-1] - heading[0], abs=0.03)
    accel = np.array([s.linear_acceleration for s in samples])
    assert np.all(np.abs(np.linalg.norm(accel, axis=1) - 9.81) < 6.0)
    assert np.median(accel[:, 2]) == pytest.approx(9.8, abs=0.3)
    # Centripetal acceleration points left (+y in base_link) in a left turn.
    assert np.median(accel[:, 1]) > 0.5


def test_motion_distortion_points_are_in_the_sensor_frame_at_their_firing_time():
    scene = build_scene("urban", 0)
    start = 110                                            # ego at ~6.5 m/s after the turn
    frame = next(simulate("urban", "hdl64", 1, seed=0, density=0.3, start_frame=start))
    s = frame.sensors[0]
    poles = scene.static.tables["cylinder"]
    is_pole = poles.semantic == C.POLE
    centers, radii = poles.geometry[is_pole][:, :2], poles.geometry[is_pole][:, 4]
    mask = s.semantic == C.POLE
    xyz, times = _xyz(s.points[mask]), s.points["time"][mask].astype(np.float64)
    t0 = start * 0.1
    errors = {}
    for name, per_point in (("firing time", True), ("frame stamp", False)):
        world = np.empty_like(xyz)
        for t in np.unique(times):
            sel = times == t
            pose = scene.ego_pose(round(t0 + t, 6) if per_point else t0) @ s.extrinsic
            world[sel] = xyz[sel] @ pose[:3, :3].T + pose[:3, 3]
        d = np.linalg.norm(world[:, None, :2] - centers[None], axis=2)
        nearest = np.argmin(d, axis=1)
        errors[name] = np.abs(d[np.arange(len(d)), nearest] - radii[nearest])
    assert mask.sum() > 30
    assert np.median(errors["firing time"]) < 0.05
    assert np.median(errors["frame stamp"]) > 2 * np.median(errors["firing time"])


def test_parallel_workers_give_the_same_frames():
    serial = list(simulate("campus", "vlp16,hap", 3, seed=2, density=0.1, start_frame=4))
    parallel = list(simulate("campus", "vlp16,hap", 3, seed=2, density=0.1, start_frame=4, workers=2))
    single = next(simulate("campus", "vlp16,hap", 1, seed=2, density=0.1, start_frame=6))
    assert [f.index for f in parallel] == [0, 1, 2]
    for a, b in zip(serial, parallel, strict=True):
        assert a.stamp_ns == b.stamp_ns and np.array_equal(a.pose, b.pose)
        for sa, sb in zip(a.sensors, b.sensors, strict=True):
            assert sa.points.tobytes() == sb.points.tobytes() and sa.labels.tobytes() == sb.labels.tobytes()
        assert [s.linear_acceleration.tobytes() for s in a.imu] == [s.linear_acceleration.tobytes() for s in b.imu]
    # A frame does not depend on the frames made before it.
    for sa, sb in zip(serial[2].sensors, single.sensors, strict=True):
        assert sa.points.tobytes() == sb.points.tobytes()
