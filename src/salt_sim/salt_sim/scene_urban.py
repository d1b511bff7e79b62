"""``urban``: the easy street, classes kept apart (a crossroads with sidewalks, buildings, trees,
parked and moving cars, cyclists and walkers; the ego waits and turns left)."""

from __future__ import annotations

import numpy as np

from salt_sim import classes as C
from salt_sim import objects as O
from salt_sim import scene_kit as kit
from salt_sim.ground import Ground, add_region
from salt_sim.materials import mat
from salt_sim.primitives import PrimitiveBuilder
from salt_sim.scene import DynamicObject, Scene
from salt_sim.trajectory import Mover, Path, SpeedProfile

__all__ = ["urban"]


def urban(rng: np.random.Generator, seed: int) -> Scene:
    ground, regions, b, ids = kit.start_outdoor_scene(rng, 0.015, 0.18, "grass")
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
        kit.slab_strip(b, -extent, -cross_half, y0, y1, True, curb, C.SIDEWALK, mat("concrete"))
        kit.slab_strip(b, cross_half, extent, y0, y1, True, curb, C.SIDEWALK, mat("concrete"))
        x0, x1 = sorted((side * cross_half, side * (cross_half + walk_cross)))
        kit.slab_strip(b, x0, x1, main_half + walk_main, extent, False, curb, C.SIDEWALK, mat("concrete"))
        kit.slab_strip(b, x0, x1, -extent, -(main_half + walk_main), False, curb, C.SIDEWALK, mat("concrete"))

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
            base = min(kit.ground_z(ground, cx + dx, cy + dy) for dx in (-width / 2, width / 2)
                       for dy in (-depth / 2, depth / 2))
            size = (width, depth, height + 1.0) if along_x else (depth, width, height + 1.0)
            b.box((cx, cy, base - 1.0 + (height + 1.0) / 2), size, 0.0, C.BUILDING, 0,
                  mat(str(rng.choice(["brick", "plaster", "concrete"]))), rng.uniform(0.8, 1.2))
            if rng.random() < 0.45:
                fy = side * (setback - 0.6)
                fx0, fx1 = pos + 0.5, pos + width - 0.5
                chain = bool(rng.random() < 0.5)
                if along_x:
                    O.add_fence(b, fx0, fy, fx1, fy, kit.ground_z(ground, center_along, fy), rng.uniform(1.0, 1.8),
                                chain)
                else:
                    O.add_fence(b, fy, fx0, fy, fx1, kit.ground_z(ground, fy, center_along), rng.uniform(1.0, 1.8),
                                chain)
            pos += width + rng.uniform(1.0, 6.0)

    for side in (-1, 1):
        building_row(True, side, -extent, -16.0)
        building_row(True, side, 16.0, extent)
        building_row(False, side, 18.0, extent)
        building_row(False, side, -extent, -18.0)

    # Trees, bushes and hedges in the terrain strips; lamps and signs on the sidewalks.
    for side in (-1, 1):
        _plant_row(b, rng, ground, True, side, extent, 10.0, 0.09, (9.5, 11.0), 0.05, (9.3, 11.5))
        _plant_row(b, rng, ground, False, side, extent, 12.0, 0.08, (7.0, 8.8))
        for xs in np.arange(-extent + 10, extent, 24.0):
            ly = side * (main_half + 0.5)
            O.add_street_lamp(b, xs + rng.uniform(-2, 2), ly, kit.ground_z(ground, xs, ly) + curb, np.pi / 2 * -side,
                              rng.uniform(6.0, 8.0))
    for sx, sy, facing in ((-6.5, -6.3, 0.0), (6.5, 6.3, np.pi), (-4.6, 9.5, -np.pi / 2), (4.6, -9.5, np.pi / 2)):
        O.add_traffic_sign(b, sx, sy, kit.ground_z(ground, sx, sy) + curb, facing, 2.2)
    for _ in range(8):
        sx = float(rng.uniform(-extent + 10, extent - 10))
        if abs(sx) < 12:
            continue
        sy = float(rng.choice([-1, 1]) * (main_half + 0.35))
        O.add_traffic_sign(b, sx, sy, kit.ground_z(ground, sx, sy) + curb, 0.0 if sy < 0 else np.pi,
                           rng.uniform(2.0, 2.6))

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
                O.add_car(b, cx, cy, kit.ground_z(ground, cx, cy), 0.0 if side < 0 else np.pi, size, C.CAR,
                          ids.new("car"), rng.uniform(0.3, 1.8))
            x += length + rng.uniform(0.8, 3.0)

    # Moving objects.
    dynamic: list[DynamicObject] = []
    # Cars get intersection time slots so none crosses another's path: the first oncoming
    # car passes the crossing at t < 1.5 s, a car turns left from the cross road at t ~ 3-4 s,
    # the ego turns at t ~ 7.5-9.5 s, then the second oncoming car (t 11-14 s) and the cross
    # road car (t 15.5-18 s). ``start`` = signed distance to the crossing at t = 0.
    oncoming_speed = float(rng.uniform(9, 13))
    for y, direction, start, speed in (
            (1.75, -1, oncoming_speed * rng.uniform(0.3, 1.5), oncoming_speed),
            (-1.75, 1, rng.uniform(8, 15), rng.uniform(7, 9)),                     # ahead of the ego
            (1.75, -1, oncoming_speed * rng.uniform(11, 14), oncoming_speed)):
        path, start_s = kit.lane_along_x(y, direction, start, extent * 2)
        kit.add_moving_car(dynamic, ids, path, speed, start_s, str(rng.choice(sizes)), float(rng.uniform(0.4, 1.6)))
    cross_path = Path([(-1.75, extent * 2), (-1.75, -extent * 2)])
    cross_speed = float(rng.uniform(8, 11))
    kit.add_moving_car(dynamic, ids, cross_path, cross_speed, extent * 2 - cross_speed * rng.uniform(15.5, 18.0),
                       "sedan", 1.0)
    for side in (-1, 1):
        spans = [(-float(rng.uniform(40, 90)), -cross_half - 1.0), (cross_half + 1.0, float(rng.uniform(40, 90)))]
        spans += [(-float(rng.uniform(25, 60)), -cross_half - 1.0), (cross_half + 1.0, float(rng.uniform(25, 60)))]
        kit.sidewalk_loops(dynamic, ids, rng, True, main_half, side, spans, curb)
        # Cross-road sidewalks: one loop each, north-west and south-east of the junction.
        north = side < 0
        span = ((main_half + walk_main + 1.0, float(rng.uniform(30, 70))) if north
                else (-float(rng.uniform(30, 70)), -main_half - walk_main - 1.0))
        kit.sidewalk_loops(dynamic, ids, rng, False, cross_half, side, [span], curb)
    # Cyclists at the lane edges cross the junction at t 4.5-6.5 s (between the turning car and the ego).
    for y, direction in ((-3.2, 1), (3.2, -1)):
        speed = float(rng.uniform(4, 6))
        start = -direction * speed * rng.uniform(4.5, 6.5)          # x at t = 0
        path, start_s = kit.lane_along_x(y, direction, start, extent * 2)
        kit.add_moving_cyclist(dynamic, ids, path, speed, start_s)

    # A car coming down the cross road turns left into the main road, in front of the waiting ego
    # (slower than the car already ahead in that lane).
    turn_path = Path([(-1.75, 80.0), (-1.75, -1.75), (extent * 2, -1.75)], radius=5.0)
    kit.add_moving_car(dynamic, ids, turn_path, 6.5, 58.0, "suv", 0.7)

    # Ego: drive, brake to a stop before the stop line, wait, turn left into the cross road.
    ego_path = Path([(-21.5, -1.75), (1.75, -1.75), (1.75, extent * 2)], radius=6.0)
    profile = SpeedProfile(6.0, (("hold", 0.5, 0), ("to", 0.0, 2.4), ("hold", 1.5, 0), ("to", 5.0, 1.5),
                                 ("hold", 2.0, 0), ("to", 11.0, 1.5)))
    return Scene("urban", seed, ground, None, b.build(), dynamic, Mover(ego_path, profile), "vehicle", 1.73,
                 ids.names)


def _plant_row(b: PrimitiveBuilder, rng: np.random.Generator, ground: Ground, along_x: bool, side: int,
               extent: float, keep_clear: float, tree_chance: float, tree_band: tuple[float, float],
               bush_chance: float = 0.0, bush_band: tuple[float, float] = (0.0, 0.0)) -> None:
    """Trees (and bushes, where ``bush_chance`` > 0) every metre beside one road, ``tree_band`` /
    ``bush_band`` away from its axis on ``side``, none within ``keep_clear`` of the junction."""
    for along in np.arange(-extent + 5, extent - 5, 1.0):
        if abs(along) < keep_clear:
            continue
        if rng.random() < tree_chance:
            across = side * rng.uniform(*tree_band)
            x, y = (along, across) if along_x else (across, along)
            O.add_tree(b, rng, x, y, kit.ground_z(ground, x, y))
        elif bush_chance > 0 and rng.random() < bush_chance:
            across = side * rng.uniform(*bush_band)
            x, y = (along, across) if along_x else (across, along)
            O.add_bush(b, rng, x, y, kit.ground_z(ground, x, y), rng.uniform(0.5, 1.2))
