"""``campus``: a campus road with a branch, a parking bay, bicycle racks, a group crossing in
front of the ego vehicle."""

from __future__ import annotations

import numpy as np

from salt_sim import classes as C
from salt_sim import objects as O
from salt_sim import scene_kit as kit
from salt_sim.ground import add_region
from salt_sim.materials import mat
from salt_sim.scene import DynamicObject, Scene
from salt_sim.trajectory import Mover, Path, SpeedProfile

__all__ = ["campus"]


def campus(rng: np.random.Generator, seed: int) -> Scene:
    ground, regions, b, ids = kit.start_outdoor_scene(rng, 0.01, 0.12, "grass")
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
            kit.slab_strip(b, a, c, y0, y1, True, curb, C.SIDEWALK, mat("paving"))
    for x0, x1 in ((branch_x - half - walk, branch_x - half), (branch_x + half, branch_x + half + walk)):
        kit.slab_strip(b, x0, x1, half + walk, extent, False, curb, C.SIDEWALK, mat("paving"))

    # Buildings (walls), low walls, flower beds, bushes, trees, parked bicycles.
    for cx, cy, sx, sy in ((-50.0, 22.0, 40.0, 14.0), (-5.0, 20.0, 28.0, 12.0), (50.0, 24.0, 30.0, 18.0),
                           (0.0, -30.0, 50.0, 14.0), (55.0, -22.0, 35.0, 12.0)):
        sx, sy = sx * rng.uniform(0.85, 1.1), sy * rng.uniform(0.85, 1.1)
        base = min(kit.ground_z(ground, cx + dx, cy + dy) for dx in (-sx / 2, sx / 2) for dy in (-sy / 2, sy / 2))
        h = rng.uniform(8.0, 18.0)
        b.box((cx, cy, base - 1 + (h + 1) / 2), (sx, sy, h + 1), 0.0, C.BUILDING, 0,
              mat(str(rng.choice(["brick", "concrete", "plaster"]))))
    for x0, x1, y in ((-70.0, -35.0, -11.0), (35.0, 70.0, 11.5)):
        zc = kit.ground_z(ground, (x0 + x1) / 2, y)
        b.box(((x0 + x1) / 2, y, zc + 0.4), (x1 - x0, 0.35, 1.3), 0.0, C.BUILDING, 0, mat("brick"))
    for _ in range(10):
        cx = float(rng.uniform(-extent + 10, extent - 10))
        if abs(cx - branch_x) < 8 or -48 < cx < -12:
            continue
        side = rng.choice([-1, 1])
        cy = float(side * rng.uniform(half + walk + 2.2, half + walk + 4.0))
        length, width = rng.uniform(4, 9), rng.uniform(1.5, 2.5)
        b.slab(cx, cy, length, width, 0.0, 0.35, C.TERRAIN, mat("dirt"))
        ztop = kit.ground_z(ground, cx, cy) + 0.35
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
                O.add_bush(b, rng, x, y, kit.ground_z(ground, x, y), rng.uniform(0.5, 1.0))
            elif rng.random() < 0.05:
                ty = side * rng.uniform(half + walk + 5.0, half + walk + 7.0)
                O.add_tree(b, rng, x, ty, kit.ground_z(ground, x, ty))
    for y in np.arange(half + walk + 3.0, extent - 4, 1.0):
        for side in (-1, 1):
            if rng.random() < 0.06:
                tx = branch_x + side * rng.uniform(half + walk + 1.5, half + walk + 4.0)
                O.add_tree(b, rng, tx, y, kit.ground_z(ground, tx, y))
    racks = ((-8.0, half + walk + 1.0, 8), (40.0, half + walk + 1.0, 6), (8.0, -half - walk - 1.0, 7))
    for rack_x, rack_y, count in racks:
        for k in range(count):
            if rng.random() < 0.8:
                bx = rack_x + k * 0.75
                O.add_bicycle(b, bx, rack_y, kit.ground_z(ground, bx, rack_y), np.pi / 2 + rng.normal(0, 0.08),
                              C.BICYCLE, ids.new("bicycle"))
    for xs in np.arange(-extent + 8, extent, 22.0):
        ly = half + 0.4
        O.add_street_lamp(b, xs, ly, kit.ground_z(ground, xs, ly) + curb, -np.pi / 2, 6.0)
    O.add_traffic_sign(b, branch_x - half - 0.5, half + 0.6, kit.ground_z(ground, branch_x - 4, 4) + curb, 0.0, 2.2)

    sizes = list(O.CAR_SIZES)
    for row_y in (-half - 2.5, -half - 9.5):
        for k in range(11):
            if rng.random() < 0.7:
                cx, cy = -43.0 + k * 2.6, row_y
                O.add_car(b, cx, cy, kit.ground_z(ground, cx, cy), np.pi / 2 + (np.pi if row_y < -8 else 0.0),
                          str(rng.choice(sizes[:3])), C.CAR, ids.new("car"), rng.uniform(0.3, 1.8))

    dynamic: list[DynamicObject] = []
    # Time slots keep paths apart: the group crosses the road at x ~ 6-8 (t ~ 2-9 s), the
    # oncoming car and cyclist pass it afterwards but pass the branch before the ego turns
    # into it (t ~ 9-12 s); the other car and cyclist start ahead of the ego. ``start`` = x at t = 0.
    oncoming = float(rng.uniform(6, 9))
    for y, direction, start, speed in ((1.75, -1, 7.0 + oncoming * rng.uniform(9.0, 10.0), oncoming),
                                       (-1.75, 1, rng.uniform(10, 20), rng.uniform(5, 7))):
        path, start_s = kit.lane_along_x(y, direction, start, extent * 2)
        kit.add_moving_car(dynamic, ids, path, speed, start_s, str(rng.choice(sizes)), 1.0)
    for y, direction in ((-3.1, 1), (3.1, -1)):
        speed = float(rng.uniform(3.5, 5.5))
        start = rng.uniform(12, 25) if direction > 0 else 7.0 + speed * rng.uniform(9.5, 11.0)
        path, start_s = kit.lane_along_x(y, direction, start, extent * 2)
        kit.add_moving_cyclist(dynamic, ids, path, speed, start_s)
    kit.sidewalk_loops(dynamic, ids, rng, True, half, 1, [(-60.0, 15.0), (28.0, 90.0), (-30.0, 10.0), (40.0, 80.0)],
                       curb)
    kit.sidewalk_loops(dynamic, ids, rng, True, half, -1, [(-12.0, 90.0), (-95.0, -48.0), (0.0, 50.0)], curb)
    # A group crossing the road in front of the ego vehicle (it stops for them); they stop
    # on the far side, on the grass.
    for k in range(3):
        speed = float(rng.uniform(1.0, 1.6))
        start_s = 3.0 + 0.6 * k + float(rng.uniform(-0.3, 0.3))
        walk_for = (15.0 - 0.5 * k - start_s) / speed
        path = Path([(6.0 + 0.8 * k, -8.0), (6.0 + 0.8 * k, 8.0)])
        kit.add_walker(dynamic, ids, rng, path, start_s, speed=speed,
                       profile=SpeedProfile(speed, (("hold", walk_for, 0.0), ("to", 0.0, 1.5))))

    # Ego: stop for the crossing group (t ~ 2.6-3.6 s), pull away, turn left into the branch (t ~ 9-12 s).
    ego_path = Path([(-8.0, -1.75), (branch_x + 1.75, -1.75), (branch_x + 1.75, extent * 2)], radius=8.0)
    profile = SpeedProfile(5.0, (("hold", 0.6, 0), ("to", 0.0, 2.5), ("hold", 1.0, 0), ("to", 4.0, 1.5),
                                 ("hold", 5.5, 0), ("to", 7.0, 1.0)))
    return Scene("campus", seed, ground, None, b.build(), dynamic, Mover(ego_path, profile), "vehicle", 1.75,
                 ids.names)
