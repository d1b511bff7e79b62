"""Procedural scenes (urban, urban_real, indoor, campus) generated from a seed.

``urban`` is the easy street (classes kept apart); ``urban_real`` (scene_real.py) is the
realistic one, where classes touch as on real streets and the sensor is imperfect.

A ``Scene`` holds the ground, an optional ceiling, the static primitives, the moving
objects (each with a fixed instance id for the whole sequence) and the ego path.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from salt_sim import classes as C
from salt_sim import objects as O
from salt_sim.ground import Ground, add_region
from salt_sim.materials import mat
from salt_sim.primitives import PrimitiveBuilder, Primitives
from salt_sim.raycast import Ceiling
from salt_sim.realism import SensorRealism
from salt_sim.trajectory import Mover, Path, SpeedProfile, ground_aligned_poses

SCENARIOS = ("urban", "urban_real", "indoor", "campus")
_SCENARIO_CODE = {"urban": 1, "indoor": 2, "campus": 3, "urban_real": 4}


@dataclass
class DynamicObject:
    """A moving object: ``draw(builder, x, y, z, heading, t)`` adds its primitives."""

    kind: str
    semantic: int
    instance: int
    mover: Mover
    draw: Callable[[PrimitiveBuilder, float, float, float, float, float], None]


@dataclass
class Scene:
    name: str
    seed: int
    ground: Ground
    ceiling: Ceiling | None
    static: Primitives
    dynamic: list[DynamicObject]
    ego: Mover
    platform: str                 # "vehicle" or "wheelchair"
    mount_height: float           # default LiDAR height above base_link
    instance_names: dict[int, str] = field(default_factory=dict)
    realism: SensorRealism | None = None   # imperfect sensor (urban_real); None = ideal
    _cache: dict = field(default_factory=dict, repr=False)
    _ego_cache: dict = field(default_factory=dict, repr=False)
    _state_cache: dict = field(default_factory=dict, repr=False)

    def clear_caches(self) -> None:
        self._cache.clear()
        self._ego_cache.clear()
        self._state_cache.clear()

    def prepare(self, times: np.ndarray) -> None:
        """Precompute ego poses and moving-object states at ``times`` (one vectorised call
        per object instead of one per object and time)."""
        times = np.asarray(times, dtype=np.float64)
        keys = [round(float(t), 9) for t in times]
        todo = [i for i, k in enumerate(keys) if k not in self._ego_cache]
        if not todo:
            return
        if len(self._ego_cache) > 256:
            self._ego_cache.clear()
            self._state_cache.clear()
        t = times[todo]
        x, y, heading = self.ego.planar(t)
        for i, pose in zip(todo, ground_aligned_poses(self.ground, x, y, heading), strict=True):
            self._ego_cache[keys[i]] = pose
        if self.dynamic:
            states = [obj.mover.planar(t) for obj in self.dynamic]
            xs = np.array([st[0] for st in states]).reshape(len(self.dynamic), -1)
            ys = np.array([st[1] for st in states]).reshape(len(self.dynamic), -1)
            hs = np.array([st[2] for st in states]).reshape(len(self.dynamic), -1)
            zs = self.ground.height(xs.ravel(), ys.ravel()).reshape(xs.shape)
            zs = zs + np.array([obj.mover.z_offset for obj in self.dynamic])[:, None]
            for column, i in enumerate(todo):
                self._state_cache[keys[i]] = (xs[:, column], ys[:, column], zs[:, column], hs[:, column])

    def primitives_at(self, t: float, near: np.ndarray | None = None, radius: float = np.inf) -> Primitives:
        """Static primitives plus the moving objects at time ``t`` (those within ``radius`` of ``near``)."""
        if not self.dynamic:
            return self.static
        key = (round(float(t), 9), None if near is None else tuple(np.round(near[:2], 1)), radius)
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        self.prepare(np.array([t]))
        xs, ys, zs, hs = self._state_cache[round(float(t), 9)]
        builder = PrimitiveBuilder()
        for obj, x, y, z, heading in zip(self.dynamic, xs, ys, zs, hs, strict=True):
            if near is not None and np.hypot(x - near[0], y - near[1]) > radius:
                continue
            obj.draw(builder, float(x), float(y), float(z), float(heading), t)
        result = Primitives.concat([self.static, builder.build()])
        if len(self._cache) > 64:
            self._cache.clear()
        self._cache[key] = result
        return result

    def ego_pose(self, t: float) -> np.ndarray:
        key = round(float(t), 9)
        pose = self._ego_cache.get(key)
        if pose is None:
            self.prepare(np.array([t]))
            pose = self._ego_cache[key]
        return pose.copy()


def build_scene(name: str, seed: int) -> Scene:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")
    rng = np.random.default_rng([int(seed), _SCENARIO_CODE[name]])
    if name == "urban_real":
        from salt_sim.scene_real import urban_real
        return urban_real(rng, seed)
    return {"urban": _urban, "indoor": _indoor, "campus": _campus}[name](rng, seed)


class _Ids:
    """Instance ids: 1, 2, ... in creation order, so the same seed gives the same ids."""

    def __init__(self) -> None:
        self.next = 1
        self.names: dict[int, str] = {}

    def new(self, kind: str) -> int:
        value = self.next
        self.next += 1
        self.names[value] = kind
        return value


def _z(ground: Ground, x: float, y: float) -> float:
    return float(ground.height(np.array([x]), np.array([y]))[0])


def _random_ground(rng: np.random.Generator, slope: float, bump: float) -> tuple[tuple[float, float], np.ndarray]:
    slope_xy = (float(rng.uniform(-slope, slope)), float(rng.uniform(-slope, slope)))
    bumps = []
    for amp, wavelength in ((bump, 60.0), (bump * 0.6, 35.0)):
        k = 2 * np.pi / (wavelength * rng.uniform(0.8, 1.25))
        bumps.append((amp, k, k * rng.uniform(0.6, 1.4), rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi)))
    return slope_xy, np.asarray(bumps)


def _slab_strip(b: PrimitiveBuilder, x0: float, x1: float, y0: float, y1: float, along_x: bool,
                offset: float, semantic: int, material: int, piece: float = 8.0) -> None:
    """Raised strip cut into pieces (keeps the culling windows small)."""
    lo, hi = (x0, x1) if along_x else (y0, y1)
    n = max(1, int(np.ceil((hi - lo) / piece)))
    edges = np.linspace(lo, hi, n + 1)
    for a, c in zip(edges[:-1], edges[1:], strict=True):
        if along_x:
            b.slab((a + c) / 2, (y0 + y1) / 2, c - a, y1 - y0, 0.0, offset, semantic, material)
        else:
            b.slab((x0 + x1) / 2, (a + c) / 2, c - a, x1 - x0, np.pi / 2, offset, semantic, material)


def _person_drawer(height: float, semantic: int, instance: int, speed: float) -> Callable:
    cadence = 2 * np.pi * 0.9 * speed / 1.3

    def draw(b: PrimitiveBuilder, x: float, y: float, z: float, heading: float, t: float) -> None:
        O.add_person(b, x, y, z, heading, height, cadence * t, semantic, instance)
    return draw


def _car_drawer(size: str, semantic: int, instance: int, paint: float) -> Callable:
    def draw(b: PrimitiveBuilder, x: float, y: float, z: float, heading: float, t: float) -> None:
        O.add_car(b, x, y, z, heading, size, semantic, instance, paint)
    return draw


def _cyclist_drawer(semantic: int, instance: int) -> Callable:
    def draw(b: PrimitiveBuilder, x: float, y: float, z: float, heading: float, t: float) -> None:
        O.add_cyclist(b, x, y, z, heading, 2 * np.pi * 1.2 * t, semantic, instance)
    return draw


def _constant(speed: float) -> SpeedProfile:
    return SpeedProfile(speed)


def _add_walker(dynamic: list[DynamicObject], ids: _Ids, rng: np.random.Generator, path: Path,
                start_s: float, z_offset: float = 0.0, speed: float | None = None,
                profile: SpeedProfile | None = None) -> None:
    speed = float(rng.uniform(1.0, 1.6)) if speed is None else speed
    inst = ids.new("person")
    mover = Mover(path, profile or _constant(speed), start_s, z_offset)
    dynamic.append(DynamicObject("person", C.MOVING_PERSON, inst, mover,
                                 _person_drawer(float(rng.uniform(1.55, 1.92)), C.MOVING_PERSON, inst, speed)))


def _sidewalk_loops(dynamic: list[DynamicObject], ids: _Ids, rng: np.random.Generator, along_x: bool,
                    inner: float, side: int, spans: list[tuple[float, float]], z_offset: float) -> None:
    """Walkers on one sidewalk: each walks its own loop (out on one lane, back on the next).
    Spans sharing lanes (0 and 1, 2 and 3) must not overlap, so nobody walks through anybody
    and nobody leaves the sidewalk."""
    for k, (a, c) in enumerate(spans):
        pair = (k // 2) % 2           # spans 0, 1 use lanes 0, 1; spans 2, 3 lanes 2, 3 (0.6 m apart)
        lane_a = side * (inner + 0.4 + 1.2 * pair)
        lane_b = side * (inner + 1.0 + 1.2 * pair)
        if along_x:
            corners = [(a, lane_a), (c, lane_a), (c, lane_b), (a, lane_b)]
        else:
            corners = [(lane_a, a), (lane_a, c), (lane_b, c), (lane_b, a)]
        path = Path(corners, radius=0.2, loop=True)
        _add_walker(dynamic, ids, rng, path, float(rng.uniform(0.0, path.length)), z_offset)


# --------------------------------------------------------------------------- urban
def _urban(rng: np.random.Generator, seed: int) -> Scene:
    slope, bumps = _random_ground(rng, 0.015, 0.18)
    regions: list[tuple] = []
    ground = Ground(slope, bumps, C.TERRAIN, mat("grass"), np.zeros((0, 9)))
    b = PrimitiveBuilder()
    ids = _Ids()
    extent = 140.0
    main_half, cross_half, walk_main, walk_cross = 5.8, 4.0, 3.0, 2.5
    curb = 0.15

    # Terrain: dirt patches in the grass.
    for _ in range(30):
        sx, sy = rng.uniform(-extent, extent), rng.choice([-1, 1]) * rng.uniform(9.0, 11.5)
        add_region(regions, sx, sy, rng.uniform(2, 8), rng.uniform(1, 2.4), 0.0, C.TERRAIN, mat("dirt"))
    for _ in range(20):
        sy, sx = rng.uniform(-extent, extent), rng.choice([-1, 1]) * rng.uniform(7.0, 9.0)
        add_region(regions, sx, sy, rng.uniform(2, 8), rng.uniform(1, 2.0), np.pi / 2, C.TERRAIN, mat("dirt"))
    # Asphalt: main road (x axis) and cross road (y axis) meeting at the origin.
    add_region(regions, 0.0, 0.0, 2 * extent, 2 * main_half, 0.0, C.ROAD, mat("asphalt"))
    add_region(regions, 0.0, 0.0, 2 * extent, 2 * cross_half, np.pi / 2, C.ROAD, mat("asphalt"))
    for side in (-1, 1):
        for xs in (-1, 1):
            add_region(regions, xs * (12.0 + extent) / 2, side * (3.5 + main_half) / 2, extent - 12.0,
                       main_half - 3.5, 0.0, C.PARKING, mat("asphalt"))
    # Lane markings: dashed centre lines, solid edge lines, stop lines, zebra crossings.
    for xs in (-1, 1):
        cx = xs * (9.0 + extent) / 2
        add_region(regions, cx, 0.0, extent - 9.0, 0.15, 0.0, C.LANE_MARKING, mat("paint"), 6.0, 3.0)
        for side in (-1, 1):
            add_region(regions, cx, side * 3.5, extent - 9.0, 0.12, 0.0, C.LANE_MARKING, mat("paint"))
            add_region(regions, side * 2.0, xs * (9.0 + extent) / 2, extent - 9.0, 0.12, np.pi / 2,
                       C.LANE_MARKING, mat("paint"))
        add_region(regions, 0.0, xs * (9.0 + extent) / 2, extent - 9.0, 0.15, np.pi / 2, C.LANE_MARKING,
                   mat("paint"), 6.0, 3.0)
        add_region(regions, xs * 7.2, 0.0, 2 * main_half - 0.4, 2.4, np.pi / 2, C.LANE_MARKING, mat("paint"), 1.0, 0.5)
        add_region(regions, 0.0, xs * (main_half + 1.4), 2 * cross_half - 0.4, 2.4, 0.0, C.LANE_MARKING,
                   mat("paint"), 1.0, 0.5)
    add_region(regions, -8.8, -1.75, 0.4, 3.5, 0.0, C.LANE_MARKING, mat("paint"))
    add_region(regions, 8.8, 1.75, 0.4, 3.5, 0.0, C.LANE_MARKING, mat("paint"))
    ground.regions = np.asarray(regions, dtype=np.float64)

    # Sidewalks with curbs.
    for side in (-1, 1):
        y0, y1 = sorted((side * main_half, side * (main_half + walk_main)))
        _slab_strip(b, -extent, -cross_half, y0, y1, True, curb, C.SIDEWALK, mat("concrete"))
        _slab_strip(b, cross_half, extent, y0, y1, True, curb, C.SIDEWALK, mat("concrete"))
        x0, x1 = sorted((side * cross_half, side * (cross_half + walk_cross)))
        _slab_strip(b, x0, x1, main_half + walk_main, extent, False, curb, C.SIDEWALK, mat("concrete"))
        _slab_strip(b, x0, x1, -extent, -(main_half + walk_main), False, curb, C.SIDEWALK, mat("concrete"))

    # Buildings along both roads, fences in front of some.
    def building_row(along_x: bool, side: int, lo: float, hi: float) -> None:
        pos = lo + rng.uniform(0, 4)
        while pos < hi - 6:
            width = rng.uniform(8, 22)
            width = min(width, hi - pos)
            depth = rng.uniform(10, 18)
            height = rng.uniform(6, 22)
            setback = (12.5 if along_x else 9.5) + rng.uniform(0, 3)
            center_along = pos + width / 2
            center_across = side * (setback + depth / 2)
            cx, cy = (center_along, center_across) if along_x else (center_across, center_along)
            base = min(_z(ground, cx + dx, cy + dy) for dx in (-width / 2, width / 2) for dy in (-depth / 2, depth / 2))
            size = (width, depth, height + 1.0) if along_x else (depth, width, height + 1.0)
            b.box((cx, cy, base - 1.0 + (height + 1.0) / 2), size, 0.0, C.BUILDING, 0,
                  mat(str(rng.choice(["brick", "plaster", "concrete"]))), rng.uniform(0.8, 1.2))
            if rng.random() < 0.45:
                fy = side * (setback - 0.6)
                fx0, fx1 = pos + 0.5, pos + width - 0.5
                chain = bool(rng.random() < 0.5)
                if along_x:
                    O.add_fence(b, fx0, fy, fx1, fy, _z(ground, center_along, fy), rng.uniform(1.0, 1.8), chain)
                else:
                    O.add_fence(b, fy, fx0, fy, fx1, _z(ground, fy, center_along), rng.uniform(1.0, 1.8), chain)
            pos += width + rng.uniform(1.0, 6.0)

    for side in (-1, 1):
        building_row(True, side, -extent, -16.0)
        building_row(True, side, 16.0, extent)
        building_row(False, side, 18.0, extent)
        building_row(False, side, -extent, -18.0)

    # Trees, bushes and hedges in the terrain strips; lamps and signs on the sidewalks.
    for side in (-1, 1):
        for xs in np.arange(-extent + 5, extent - 5, 1.0):
            if abs(xs) < 10:
                continue
            if rng.random() < 0.09:
                ty = side * rng.uniform(9.5, 11.0)
                O.add_tree(b, rng, xs, ty, _z(ground, xs, ty))
            elif rng.random() < 0.05:
                by = side * rng.uniform(9.3, 11.5)
                O.add_bush(b, rng, xs, by, _z(ground, xs, by), rng.uniform(0.5, 1.2))
        for ys in np.arange(-extent + 5, extent - 5, 1.0):
            if abs(ys) < 12:
                continue
            if rng.random() < 0.08:
                tx = side * rng.uniform(7.0, 8.8)
                O.add_tree(b, rng, tx, ys, _z(ground, tx, ys))
        for xs in np.arange(-extent + 10, extent, 24.0):
            ly = side * (main_half + 0.5)
            O.add_street_lamp(b, xs + rng.uniform(-2, 2), ly, _z(ground, xs, ly) + curb, np.pi / 2 * -side,
                              rng.uniform(6.0, 8.0))
    for sx, sy, facing in ((-6.5, -6.3, 0.0), (6.5, 6.3, np.pi), (-4.6, 9.5, -np.pi / 2), (4.6, -9.5, np.pi / 2)):
        O.add_traffic_sign(b, sx, sy, _z(ground, sx, sy) + curb, facing, 2.2)
    for _ in range(8):
        sx = float(rng.uniform(-extent + 10, extent - 10))
        if abs(sx) < 12:
            continue
        sy = float(rng.choice([-1, 1]) * (main_half + 0.35))
        O.add_traffic_sign(b, sx, sy, _z(ground, sx, sy) + curb, 0.0 if sy < 0 else np.pi, rng.uniform(2.0, 2.6))

    # Parked cars in the parking lanes.
    sizes = list(O.CAR_SIZES)
    for side in (-1, 1):
        x = -extent + rng.uniform(2, 6)
        while x < extent - 6:
            size = str(rng.choice(sizes, p=[0.25, 0.4, 0.25, 0.1]))
            length = O.CAR_SIZES[size][0]
            cx = x + length / 2
            if abs(cx) > 14 and rng.random() < 0.75:
                cy = side * (main_half - 1.15)
                O.add_car(b, cx, cy, _z(ground, cx, cy), 0.0 if side < 0 else np.pi, size, C.CAR, ids.new("car"),
                          rng.uniform(0.3, 1.8))
            x += length + rng.uniform(0.8, 3.0)

    # Moving objects.
    dynamic: list[DynamicObject] = []
    # Cars get intersection time slots so none crosses another's path: the first oncoming
    # car passes the crossing at t < 1.5 s, a car turns left from the cross road at t ~ 3-4 s,
    # the ego turns at t ~ 7.5-9.5 s, then the second oncoming car (t 11-14 s) and the cross
    # road car (t 15.5-18 s). ``start`` = signed distance to the crossing at t = 0.
    oncoming_speed = float(rng.uniform(9, 13))
    for y, heading_sign, start, speed in (
            (1.75, -1, oncoming_speed * rng.uniform(0.3, 1.5), oncoming_speed),
            (-1.75, 1, rng.uniform(8, 15), rng.uniform(7, 9)),                     # ahead of the ego
            (1.75, -1, oncoming_speed * rng.uniform(11, 14), oncoming_speed)):
        path = Path([(heading_sign * -extent * 2, y), (heading_sign * extent * 2, y)])
        s0 = start + extent * 2 if heading_sign > 0 else extent * 2 - start
        inst = ids.new("car")
        size = str(rng.choice(sizes))
        dynamic.append(DynamicObject("car", C.MOVING_CAR, inst, Mover(path, _constant(speed), s0),
                                     _car_drawer(size, C.MOVING_CAR, inst, float(rng.uniform(0.4, 1.6)))))
    cross_path = Path([(-1.75, extent * 2), (-1.75, -extent * 2)])
    cross_speed = float(rng.uniform(8, 11))
    inst = ids.new("car")
    dynamic.append(DynamicObject("car", C.MOVING_CAR, inst,
                                 Mover(cross_path, _constant(cross_speed),
                                       extent * 2 - cross_speed * rng.uniform(15.5, 18.0)),
                                 _car_drawer("sedan", C.MOVING_CAR, inst, 1.0)))
    for side in (-1, 1):
        spans = [(-float(rng.uniform(40, 90)), -cross_half - 1.0), (cross_half + 1.0, float(rng.uniform(40, 90)))]
        spans += [(-float(rng.uniform(25, 60)), -cross_half - 1.0), (cross_half + 1.0, float(rng.uniform(25, 60)))]
        _sidewalk_loops(dynamic, ids, rng, True, main_half, side, spans, curb)
        # Cross-road sidewalks: one loop each, north-west and south-east of the junction.
        north = side < 0
        span = ((main_half + walk_main + 1.0, float(rng.uniform(30, 70))) if north
                else (-float(rng.uniform(30, 70)), -main_half - walk_main - 1.0))
        _sidewalk_loops(dynamic, ids, rng, False, cross_half, side, [span], curb)
    # Cyclists at the lane edges cross the junction at t 4.5-6.5 s (between the turning car and the ego).
    for y, direction in ((-3.2, 1), (3.2, -1)):
        speed = float(rng.uniform(4, 6))
        start = -direction * speed * rng.uniform(4.5, 6.5)          # x at t = 0
        path = Path([(-direction * extent * 2, y), (direction * extent * 2, y)])
        inst = ids.new("cyclist")
        dynamic.append(DynamicObject("cyclist", C.MOVING_BICYCLIST, inst,
                                     Mover(path, _constant(speed), extent * 2 + direction * start),
                                     _cyclist_drawer(C.MOVING_BICYCLIST, inst)))

    # A car coming down the cross road turns left into the main road, in front of the waiting ego
    # (slower than the car already ahead in that lane).
    turn_path = Path([(-1.75, 80.0), (-1.75, -1.75), (extent * 2, -1.75)], radius=5.0)
    inst = ids.new("car")
    dynamic.append(DynamicObject("car", C.MOVING_CAR, inst, Mover(turn_path, _constant(6.5), 58.0),
                                 _car_drawer("suv", C.MOVING_CAR, inst, 0.7)))

    # Ego: drive, brake to a stop before the stop line, wait, turn left into the cross road.
    ego_path = Path([(-21.5, -1.75), (1.75, -1.75), (1.75, extent * 2)], radius=6.0)
    profile = SpeedProfile(6.0, (("hold", 0.5, 0), ("to", 0.0, 2.4), ("hold", 1.5, 0), ("to", 5.0, 1.5),
                                 ("hold", 2.0, 0), ("to", 11.0, 1.5)))
    return Scene("urban", seed, ground, None, b.build(), dynamic, Mover(ego_path, profile), "vehicle", 1.73,
                 ids.names)


# --------------------------------------------------------------------------- indoor
def _indoor(rng: np.random.Generator, seed: int) -> Scene:
    ground = Ground((0.0, 0.0), np.array([[0.004, 2.1, 1.7, 0.3, 1.1]]), C.FLOOR, mat("tiles"), np.zeros((0, 9)))
    regions: list[tuple] = []
    add_region(regions, -10.0, 7.0, 20.0, 6.0, 0.0, C.FLOOR, mat("fabric"))     # carpet in the north room
    add_region(regions, 6.0, -1.0, 8.0, 5.0, 0.0, C.FLOOR, mat("wood"))          # parquet in the lounge
    ground.regions = np.asarray(regions, dtype=np.float64)
    height = 3.0
    ceiling = Ceiling(height, C.CEILING, mat("ceiling_panel"))
    b = PrimitiveBuilder()
    ids = _Ids()
    wall_mat = mat("plaster")
    x0, x1, y0, y1, thick = -20.0, 20.0, -10.0, 10.0, 0.3
    for cx, cy, sx, sy in ((0, y0, x1 - x0 + thick, thick), (0, y1, x1 - x0 + thick, thick),
                           (x0, 0, thick, y1 - y0 + thick), (x1, 0, thick, y1 - y0 + thick)):
        b.box((cx, cy, height / 2), (sx, sy, height + 0.2), 0.0, C.WALL, 0, wall_mat)
    # Partition at y = 4 with two doorways (x in [-4, 0] and [12, 20]).
    for a, c in ((-20.0, -4.0), (0.0, 12.0)):
        b.box(((a + c) / 2, 4.0, height / 2), (c - a, 0.15, height + 0.2), 0.0, C.WALL, 0, wall_mat)
    b.box((-10.0, -9.5, 1.0), (6.0, 0.15, 2.0), 0.0, C.WALL, 0, mat("brick"))    # low wall segment
    occupied: list[tuple[float, float, float]] = []
    for cx in (-12.0, -4.5, 4.0, 11.0):
        for cy in (-7.5, 0.8):
            if rng.random() < 0.5:
                b.box((cx, cy, height / 2), (0.5, 0.5, height + 0.2), 0.0, C.COLUMN, 0, mat("concrete"))
            else:
                b.cylinder(cx, cy, -0.1, height + 0.1, 0.28, C.COLUMN, 0, mat("concrete"))
            occupied.append((cx, cy, 0.6))

    def free(x: float, y: float, r: float) -> bool:
        return all(np.hypot(x - ox, y - oy) > r + orad for ox, oy, orad in occupied)

    def place(zone: tuple[float, float, float, float], radius: float, tries: int = 60) -> tuple[float, float] | None:
        for _ in range(tries):
            x, y = rng.uniform(zone[0], zone[1]), rng.uniform(zone[2], zone[3])
            if free(x, y, radius):
                occupied.append((x, y, radius))
                return float(x), float(y)
        return None

    # Table groups with chairs, sofas, manmade objects; kept away from the wheelchair path.
    zones = [(-18.0, -6.0, -2.0, 2.5), (-18.0, -7.0, 5.3, 9.0), (2.0, 12.0, -2.2, 2.2), (-17.5, 13.0, -9.4, -8.6)]
    for zone in zones[:3]:
        for _ in range(int(rng.integers(2, 4))):
            spot = place(zone, 1.6)
            if spot is None:
                continue
            yaw = float(rng.choice([0.0, np.pi / 2]))
            O.add_table(b, spot[0], spot[1], yaw, ids.new("table"))
            for k in range(int(rng.integers(2, 5))):
                side = (-1, 1)[k % 2]
                along = (k // 2 - 0.5) * 0.7
                cx = spot[0] + np.cos(yaw) * along - np.sin(yaw) * side * 0.75
                cy = spot[1] + np.sin(yaw) * along + np.cos(yaw) * side * 0.75
                O.add_chair(b, cx, cy, yaw + (np.pi / 2 if side > 0 else -np.pi / 2), ids.new("chair"))
    for zone in (zones[2], zones[1]):
        for _ in range(int(rng.integers(1, 3))):
            spot = place(zone, 1.3)
            if spot is not None:
                O.add_sofa(b, spot[0], spot[1], float(rng.uniform(-np.pi, np.pi)), ids.new("sofa"),
                           float(rng.uniform(1.6, 2.4)))
    for _ in range(6):
        spot = place(zones[3], 0.8)
        if spot is not None:
            if rng.random() < 0.5:
                b.box((spot[0], spot[1], 0.9), (1.0, 0.45, 1.8), float(rng.choice([0.0, np.pi / 2])), C.MANMADE, 0,
                      mat("wood"))
            else:
                b.cylinder(spot[0], spot[1], 0.0, 0.65, 0.22, C.MANMADE, 0, mat("metal"))
    for x in (-15.0, -5.0, 5.0, 15.0):                                        # shelves along the north wall
        b.box((x, 9.55, 1.0), (3.0, 0.5, 2.0), 0.0, C.MANMADE, 0, mat("wood"))
    for x in np.arange(-16.0, 17.0, 4.0):                                      # ceiling lamps
        for y in (-5.0, 7.0):
            b.box((x, y, height - 0.05), (1.2, 0.3, 0.1), 0.0, C.MANMADE, 0, mat("metal"), 1.5)

    dynamic: list[DynamicObject] = []
    # Walking loops clear of the wheelchair path, the furniture zones and each other.
    walk_paths = [Path([(-18.0, -6.0), (12.0, -6.0), (12.0, -7.0), (-18.0, -7.0)], radius=0.4, loop=True),
                  Path([(0.5, 5.0), (11.0, 5.0), (11.0, 6.2), (0.5, 6.2)], radius=0.4, loop=True),
                  Path([(17.4, -8.5), (17.4, 8.5), (16.2, 8.5), (16.2, -8.5)], radius=0.4, loop=True)]
    # Walkers sharing a loop share its speed and keep half a loop apart.
    for i, path in enumerate(walk_paths):
        speed = float(rng.uniform(0.9, 1.4))
        first = float(rng.uniform(0, path.length))
        for k in range(2 if i < 2 else 1):
            _add_walker(dynamic, ids, rng, path, first + k * path.length / 2, speed=speed)

    # Wheelchair loop: a left turn after ~2 s, a stop at ~9 s, through the doorway later.
    ego_path = Path([(12.0, -5.0), (15.0, -5.0), (15.0, 7.0), (-2.0, 7.0), (-2.0, -5.0)], radius=1.5, loop=True)
    profile = SpeedProfile(0.6, (("to", 1.0, 0.5), ("hold", 6.0, 0), ("to", 0.0, 0.6), ("hold", 1.5, 0),
                                 ("to", 1.0, 0.5), ("hold", 20.0, 0), ("to", 0.6, 0.4), ("hold", 3.0, 0),
                                 ("to", 1.1, 0.4)))
    return Scene("indoor", seed, ground, ceiling, b.build(), dynamic, Mover(ego_path, profile, 0.0), "wheelchair",
                 1.1, ids.names)


# --------------------------------------------------------------------------- campus
def _campus(rng: np.random.Generator, seed: int) -> Scene:
    slope, bumps = _random_ground(rng, 0.01, 0.12)
    ground = Ground(slope, bumps, C.TERRAIN, mat("grass"), np.zeros((0, 9)))
    regions: list[tuple] = []
    b = PrimitiveBuilder()
    ids = _Ids()
    extent = 100.0
    half, walk, curb = 3.5, 2.5, 0.12
    branch_x = 22.0
    add_region(regions, 0.0, 0.0, 2 * extent, 2 * half, 0.0, C.ROAD, mat("asphalt"))
    add_region(regions, branch_x, extent / 2, extent, 2 * half, np.pi / 2, C.ROAD, mat("asphalt"))
    add_region(regions, -30.0, -half - 6.0, 30.0, 12.0, 0.0, C.PARKING, mat("asphalt"))   # parking bay
    add_region(regions, -30.0, -half - 6.0, 30.0, 12.0, 0.0, C.LANE_MARKING, mat("paint"), 2.6, 0.12)
    add_region(regions, -extent / 2 - 10, 0.0, extent - 20, 0.12, 0.0, C.LANE_MARKING, mat("paint"), 4.0, 2.0)
    for _ in range(25):
        add_region(regions, rng.uniform(-extent, extent), rng.choice([-1, 1]) * rng.uniform(8, 25),
                   rng.uniform(2, 7), rng.uniform(1, 3), rng.uniform(0, np.pi), C.TERRAIN, mat("dirt"))
    ground.regions = np.asarray(regions, dtype=np.float64)

    # Sidewalks (paving) along the main road, broken by the parking entrance and the branch.
    for y0, y1, spans in ((half, half + walk, ((-extent, branch_x - half), (branch_x + half, extent))),
                          (-half - walk, -half, ((-extent, -45.0), (-15.0, extent)))):
        for a, c in spans:
            _slab_strip(b, a, c, y0, y1, True, curb, C.SIDEWALK, mat("paving"))
    for x0, x1 in ((branch_x - half - walk, branch_x - half), (branch_x + half, branch_x + half + walk)):
        _slab_strip(b, x0, x1, half + walk, extent, False, curb, C.SIDEWALK, mat("paving"))

    # Buildings (walls), low walls, flower beds, bushes, trees, parked bicycles.
    for cx, cy, sx, sy in ((-50.0, 22.0, 40.0, 14.0), (-5.0, 20.0, 28.0, 12.0), (50.0, 24.0, 30.0, 18.0),
                           (0.0, -30.0, 50.0, 14.0), (55.0, -22.0, 35.0, 12.0)):
        sx, sy = sx * rng.uniform(0.85, 1.1), sy * rng.uniform(0.85, 1.1)
        base = min(_z(ground, cx + dx, cy + dy) for dx in (-sx / 2, sx / 2) for dy in (-sy / 2, sy / 2))
        h = rng.uniform(8.0, 18.0)
        b.box((cx, cy, base - 1 + (h + 1) / 2), (sx, sy, h + 1), 0.0, C.BUILDING, 0,
              mat(str(rng.choice(["brick", "concrete", "plaster"]))))
    for x0, x1, y in ((-70.0, -35.0, -11.0), (35.0, 70.0, 11.5)):
        zc = _z(ground, (x0 + x1) / 2, y)
        b.box(((x0 + x1) / 2, y, zc + 0.4), (x1 - x0, 0.35, 1.3), 0.0, C.BUILDING, 0, mat("brick"))
    for _ in range(10):
        cx = float(rng.uniform(-extent + 10, extent - 10))
        if abs(cx - branch_x) < 8 or -48 < cx < -12:
            continue
        side = rng.choice([-1, 1])
        cy = float(side * rng.uniform(half + walk + 2.2, half + walk + 4.0))
        length, width = rng.uniform(4, 9), rng.uniform(1.5, 2.5)
        b.slab(cx, cy, length, width, 0.0, 0.35, C.TERRAIN, mat("dirt"))
        ztop = _z(ground, cx, cy) + 0.35
        for _ in range(int(length * 2)):
            fx = cx + rng.uniform(-length / 2 + 0.2, length / 2 - 0.2)
            fy = cy + rng.uniform(-width / 2 + 0.2, width / 2 - 0.2)
            r = rng.uniform(0.12, 0.3)
            b.ellipsoid((fx, fy, ztop + r * 0.6), (r, r, r * 0.8), C.TERRAIN, 0, mat("foliage"), 1.3,
                        mean_free_path=0.12)
    for x in np.arange(-extent + 4, extent - 4, 1.0):
        for side in (-1, 1):
            y = side * rng.uniform(half + walk + 0.8, half + walk + 1.6)
            if abs(x - branch_x) < 6 or (side < 0 and -47 < x < -13):
                continue
            if rng.random() < 0.12:
                O.add_bush(b, rng, x, y, _z(ground, x, y), rng.uniform(0.5, 1.0))
            elif rng.random() < 0.05:
                ty = side * rng.uniform(half + walk + 5.0, half + walk + 7.0)
                O.add_tree(b, rng, x, ty, _z(ground, x, ty))
    for y in np.arange(half + walk + 3.0, extent - 4, 1.0):
        for side in (-1, 1):
            if rng.random() < 0.06:
                tx = branch_x + side * rng.uniform(half + walk + 1.5, half + walk + 4.0)
                O.add_tree(b, rng, tx, y, _z(ground, tx, y))
    racks = ((-8.0, half + walk + 1.0, 8), (40.0, half + walk + 1.0, 6), (8.0, -half - walk - 1.0, 7))
    for rack_x, rack_y, count in racks:
        for k in range(count):
            if rng.random() < 0.8:
                bx = rack_x + k * 0.75
                O.add_bicycle(b, bx, rack_y, _z(ground, bx, rack_y), np.pi / 2 + rng.normal(0, 0.08), C.BICYCLE,
                              ids.new("bicycle"))
    for xs in np.arange(-extent + 8, extent, 22.0):
        ly = half + 0.4
        O.add_street_lamp(b, xs, ly, _z(ground, xs, ly) + curb, -np.pi / 2, 6.0)
    O.add_traffic_sign(b, branch_x - half - 0.5, half + 0.6, _z(ground, branch_x - 4, 4) + curb, 0.0, 2.2)

    sizes = list(O.CAR_SIZES)
    for row_y in (-half - 2.5, -half - 9.5):
        for k in range(11):
            if rng.random() < 0.7:
                cx, cy = -43.0 + k * 2.6, row_y
                O.add_car(b, cx, cy, _z(ground, cx, cy), np.pi / 2 + (np.pi if row_y < -8 else 0.0),
                          str(rng.choice(sizes[:3])), C.CAR, ids.new("car"), rng.uniform(0.3, 1.8))

    dynamic: list[DynamicObject] = []
    # Time slots keep paths apart: the group crosses the road at x ~ 6-8 (t ~ 2-9 s), the
    # oncoming car and cyclist pass it afterwards but pass the branch before the ego turns
    # into it (t ~ 9-12 s); the other car and cyclist start ahead of the ego. ``start`` = x at t = 0.
    oncoming = float(rng.uniform(6, 9))
    for y, direction, start, speed in ((1.75, -1, 7.0 + oncoming * rng.uniform(9.0, 10.0), oncoming),
                                       (-1.75, 1, rng.uniform(10, 20), rng.uniform(5, 7))):
        path = Path([(-direction * extent * 2, y), (direction * extent * 2, y)])
        inst = ids.new("car")
        dynamic.append(DynamicObject("car", C.MOVING_CAR, inst,
                                     Mover(path, _constant(speed), extent * 2 + direction * start),
                                     _car_drawer(str(rng.choice(sizes)), C.MOVING_CAR, inst, 1.0)))
    for y, direction in ((-3.1, 1), (3.1, -1)):
        speed = float(rng.uniform(3.5, 5.5))
        start = rng.uniform(12, 25) if direction > 0 else 7.0 + speed * rng.uniform(9.5, 11.0)
        path = Path([(-direction * extent * 2, y), (direction * extent * 2, y)])
        inst = ids.new("cyclist")
        dynamic.append(DynamicObject("cyclist", C.MOVING_BICYCLIST, inst,
                                     Mover(path, _constant(speed), extent * 2 + direction * start),
                                     _cyclist_drawer(C.MOVING_BICYCLIST, inst)))
    _sidewalk_loops(dynamic, ids, rng, True, half, 1, [(-60.0, 15.0), (28.0, 90.0), (-30.0, 10.0), (40.0, 80.0)],
                    curb)
    _sidewalk_loops(dynamic, ids, rng, True, half, -1, [(-12.0, 90.0), (-95.0, -48.0), (0.0, 50.0)], curb)
    # A group crossing the road in front of the ego vehicle (it stops for them); they stop
    # on the far side, on the grass.
    for k in range(3):
        speed = float(rng.uniform(1.0, 1.6))
        start_s = 3.0 + 0.6 * k + float(rng.uniform(-0.3, 0.3))
        walk_for = (15.0 - 0.5 * k - start_s) / speed
        path = Path([(6.0 + 0.8 * k, -8.0), (6.0 + 0.8 * k, 8.0)])
        _add_walker(dynamic, ids, rng, path, start_s, speed=speed,
                    profile=SpeedProfile(speed, (("hold", walk_for, 0.0), ("to", 0.0, 1.5))))

    # Ego: stop for the crossing group (t ~ 2.6-3.6 s), pull away, turn left into the branch (t ~ 9-12 s).
    ego_path = Path([(-8.0, -1.75), (branch_x + 1.75, -1.75), (branch_x + 1.75, extent * 2)], radius=8.0)
    profile = SpeedProfile(5.0, (("hold", 0.6, 0), ("to", 0.0, 2.5), ("hold", 1.0, 0), ("to", 4.0, 1.5),
                                 ("hold", 5.5, 0), ("to", 7.0, 1.0)))
    return Scene("campus", seed, ground, None, b.build(), dynamic, Mover(ego_path, profile), "vehicle", 1.75,
                 ids.names)
