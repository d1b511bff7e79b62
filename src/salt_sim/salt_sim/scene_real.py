"""``urban_real``: a residential street where classes touch as they do on real streets.

The easy ``urban`` scene keeps every class apart (cars in the middle of their lane, trees
in grass strips, buildings set back, bright concrete sidewalks beside dark asphalt). Real
streets do not, and a labelling graph scores far worse on them. Here:

- cars parked against walls, hedges and fences (gap 0-0.3 m: nose-in bays of parking courts,
  driveways) and along the kerb (flank 0.1-0.3 m from it);
- street trees in the furniture zone whose crowns reach over the sidewalk, the parked cars
  and the road; yard trees whose crowns reach over the roofs; lamps and traffic signs among
  the trees (0.5-2 m from a trunk, inside the crowns);
- hedges and climbers against façades, chain-link and wooden fences running through hedges
  and bushes;
- kerbs of 8-15 cm between the road / parking lane and the sidewalk, grass verges and tree
  pits beside the sidewalk, lawns at sidewalk or ground level;
- road, parking lanes, sidewalks (paving, cobbles or asphalt) and lawns of overlapping
  reflectivity, each a wide distribution (``materials.py``: asphalt_worn ... grass_lawn);
- an imperfect sensor (``realism.SensorRealism``): per-beam intensity gain and offset,
  per-beam range bias, zero-intensity returns.

Ground truth uses the SemanticKITTI raw ids of ``classes.py``; cars and people are things
with unique instance ids.
"""

from __future__ import annotations

import numpy as np

from salt_sim import classes as C
from salt_sim import objects as O
from salt_sim import scene_kit as kit
from salt_sim.ground import Ground, add_region
from salt_sim.materials import mat
from salt_sim.primitives import PrimitiveBuilder
from salt_sim.realism import SensorRealism
from salt_sim.scene import DynamicObject, Scene
from salt_sim.trajectory import Mover, Path, SpeedProfile

EXTENT = 100.0          # the street runs along x in [-EXTENT, EXTENT]
ROAD_HALF = 3.0         # two 3 m lanes
PARKING_WIDTH = 2.1     # parking lane at road level on the north side (+y)
GUTTER = 0.25           # road asphalt between the south lane and its kerb
KERB_STONE = 0.15       # width of the kerb stone (sidewalk class)
KERB_RANGE = (0.08, 0.15)


# --------------------------------------------------------------------------- vegetation
def add_street_tree(b: PrimitiveBuilder, rng: np.random.Generator, x: float, y: float, z: float, crown_r: float,
                    crown_base: float, lean: tuple[float, float] = (0.0, 0.0)) -> None:
    """A tree with a high, wide crown (its base ``crown_base`` above the ground) leaning by ``lean``."""
    trunk_r = float(rng.uniform(0.12, 0.24))
    b.cylinder(x, y, z - 0.2, z + crown_base + 0.6 * crown_r, trunk_r, C.TRUNK, 0, mat("bark"))
    cx, cy = x + lean[0], y + lean[1]
    for _ in range(int(rng.integers(3, 7))):
        off = rng.normal(0.0, 0.3 * crown_r, 2)
        rh = crown_r * float(rng.uniform(0.55, 0.85))
        rz = crown_r * float(rng.uniform(0.45, 0.7))
        cz = z + crown_base + rz + abs(float(rng.normal(0.0, 0.25 * crown_r)))
        b.ellipsoid((cx + off[0], cy + off[1], cz), (rh, rh * float(rng.uniform(0.8, 1.2)), rz), C.VEGETATION, 0,
                    mat("foliage"), float(rng.uniform(0.75, 1.25)), mean_free_path=float(rng.uniform(0.25, 0.45)))


def add_hedge(b: PrimitiveBuilder, rng: np.random.Generator, x0: float, x1: float, y0: float, y1: float,
              ground: Ground, base: float, height: float) -> None:
    """A hedge between x0..x1 (along the street) and y0..y1: volumetric pieces of uneven height."""
    pos = x0
    while pos < x1 - 0.2:
        piece = min(float(rng.uniform(1.2, 2.8)), x1 - pos)
        h = max(0.5, height + float(rng.normal(0.0, 0.12)))
        grow = float(rng.uniform(-0.08, 0.12))
        cx, cy = pos + piece / 2, (y0 + y1) / 2
        z = kit.ground_z(ground, cx, cy) + base
        b.box((cx, cy, z + h / 2 - 0.05), (piece + 0.1, abs(y1 - y0) + grow, h + 0.1), 0.0, C.VEGETATION, 0,
              mat("foliage"), float(rng.uniform(0.8, 1.2)), mean_free_path=float(rng.uniform(0.12, 0.22)))
        pos += piece


def add_climber(b: PrimitiveBuilder, rng: np.random.Generator, x0: float, x1: float, y_wall: float, side: int,
                z: float, height: float) -> None:
    """Climbing plants on a façade at ``y_wall`` (the street is on the ``-side`` of it)."""
    thick = float(rng.uniform(0.2, 0.4))
    b.box(((x0 + x1) / 2, y_wall - side * thick / 2, z + height / 2), (x1 - x0, thick, height), 0.0, C.VEGETATION,
          0, mat("foliage"), float(rng.uniform(0.8, 1.2)), mean_free_path=0.12)


# --------------------------------------------------------------------------- scene
def urban_real(rng: np.random.Generator, seed: int) -> Scene:
    ground, regions, b, ids = kit.start_outdoor_scene(rng, 0.012, 0.12, "grass_lawn")
    extent = EXTENT
    y_kerbs = {-1: ROAD_HALF + GUTTER, 1: ROAD_HALF + PARKING_WIDTH}
    road_materials = ("asphalt_worn", "asphalt_worn", "cobble", "paving_grey")

    # Road (worn asphalt with patches), parking lanes at road level (asphalt, cobbles or paving).
    mid = (y_kerbs[1] - y_kerbs[-1]) / 2
    add_region(regions, 0.0, mid, 2 * extent + 20, y_kerbs[1] + y_kerbs[-1], 0.0, C.ROAD, mat("asphalt_worn"))
    park_y = ROAD_HALF + PARKING_WIDTH / 2
    x = -extent - 10
    while x < extent + 10:
        length = float(rng.uniform(15, 40))
        add_region(regions, x + length / 2, park_y, length, PARKING_WIDTH, 0.0, C.PARKING,
                   mat(str(rng.choice(road_materials))))
        x += length
    for _ in range(24):
        add_region(regions, float(rng.uniform(-extent, extent)), float(rng.uniform(-y_kerbs[-1], ROAD_HALF)),
                   float(rng.uniform(1.0, 6.0)), float(rng.uniform(0.8, 3.0)), float(rng.uniform(0, np.pi)),
                   C.ROAD, mat("asphalt_patch"))
    for _ in range(8):                                    # patches in the parking lane
        add_region(regions, float(rng.uniform(-extent, extent)), park_y, float(rng.uniform(1.0, 4.0)),
                   float(rng.uniform(0.8, 2.0)), 0.0, C.PARKING, mat("asphalt_patch"))
    # Worn markings: dashed centre line, a solid line along the parking lane.
    add_region(regions, 0.0, 0.0, 2 * extent + 20, 0.12, 0.0, C.LANE_MARKING, mat("paint_worn"), 6.0, 3.0)
    add_region(regions, 0.0, ROAD_HALF, 2 * extent + 20, 0.1, 0.0, C.LANE_MARKING, mat("paint_worn"))

    sides = {}
    for side in (-1, 1):
        kerb = float(rng.uniform(*KERB_RANGE))
        zone = float(rng.uniform(1.2, 1.8))               # furniture zone: verges, tree pits, lamps, signs
        walk = float(rng.uniform(2.8, 3.4))
        sides[side] = (kerb, zone, walk)

    trunks: dict[int, list[tuple[float, float]]] = {-1: [], 1: []}
    for side in (-1, 1):
        kerb, zone, walk = sides[side]
        y0 = y_kerbs[side]
        y_zone0, y_zone1 = y0 + KERB_STONE, y0 + KERB_STONE + zone
        y_walk1 = y_zone1 + walk

        def strip(a: float, c: float, lo: float, hi: float, semantic: int, material: str, offset: float,
                  _side: int = side) -> None:
            ya, yb = sorted((_side * lo, _side * hi))
            kit.slab_strip(b, a, c, ya, yb, True, offset, semantic, mat(material))

        strip(-extent, extent, y0, y_zone0, C.SIDEWALK, "kerb_stone", kerb)
        # Sidewalk proper: paving, cobbles or asphalt by stretches.
        x = -extent
        while x < extent:
            length = min(float(rng.uniform(20, 50)), extent - x)
            strip(x, x + length, y_zone1, y_walk1, C.SIDEWALK,
                  str(rng.choice(["paving_grey", "paving_grey", "asphalt_worn", "cobble"])), kerb)
            x += length
        # Furniture zone: grass verges and paved stretches with tree pits; trees every 6-10 m.
        x = -extent
        while x < extent:
            length = min(float(rng.uniform(10, 25)), extent - x)
            verge = bool(rng.random() < 0.5)
            paving = str(rng.choice(["paving_grey", "cobble"]))
            tree_x = []
            t = x + float(rng.uniform(2.0, 5.0))
            while t < x + length - 1.0:
                if rng.random() < 0.8:
                    tree_x.append(t)
                t += float(rng.uniform(6.0, 10.0))
            if verge:
                strip(x, x + length, y_zone0, y_zone1, C.TERRAIN, "grass_lawn", kerb)
                if side > 0 and rng.random() < 0.45:
                    # An overgrown hedge along the kerb, next to the parked cars' flanks.
                    add_hedge(b, rng, x + 0.5, x + length - 0.5, side * (y0 - 0.05),
                              side * (y0 + float(rng.uniform(0.6, 0.9))), ground, kerb, float(rng.uniform(1.0, 1.4)))
            else:
                cuts = [x]
                for t in tree_x:
                    cuts += [t - 0.7, t + 0.7]
                cuts.append(x + length)
                for k in range(len(cuts) - 1):
                    a, c = cuts[k], cuts[k + 1]
                    if c - a > 1e-3:
                        pit = k % 2 == 1
                        strip(a, c, y_zone0, y_zone1, C.TERRAIN if pit else C.SIDEWALK,
                              "grass_lawn" if pit else paving, kerb)
            for t in tree_x:
                ty = side * (y_zone0 + zone / 2 + float(rng.uniform(-0.15, 0.15)))
                crown = float(rng.uniform(2.5, 4.5))
                lean = (float(rng.normal(0, 0.4)), -side * float(rng.uniform(0.0, 1.0)))   # towards the road
                add_street_tree(b, rng, t, ty, kit.ground_z(ground, t, ty) + kerb, crown, float(rng.uniform(2.3, 3.6)),
                                lean)
                trunks[side].append((t, ty))
            x += length

        # Lamps and signs among the trees (0.8-2 m from a trunk, under the crowns).
        for k, (tx, ty) in enumerate(trunks[side]):
            if k % 3 == 1:
                lx = tx + float(rng.choice([-1, 1]) * rng.uniform(0.9, 2.0))
                O.add_street_lamp(b, lx, ty, kit.ground_z(ground, lx, ty) + kerb, np.pi / 2 * -side,
                                  float(rng.uniform(5.5, 8)))
            elif rng.random() < 0.25:
                sx = tx + float(rng.choice([-1, 1]) * rng.uniform(0.5, 1.2))
                sy = side * (y_zone0 + 0.25)
                O.add_traffic_sign(b, sx, sy, kit.ground_z(ground, sx, sy) + kerb, 0.0 if side < 0 else np.pi,
                                   float(rng.uniform(2.0, 2.5)))

        # Frontage blocks behind the sidewalk.
        _frontage(b, rng, ground, regions, ids, side, y_walk1, kerb)

    # Cars parked in the parking lane along the kerb: flank 0.1-0.3 m from it.
    sizes = list(O.CAR_SIZES)
    x = -extent + float(rng.uniform(1, 4))
    while x < extent - 6:
        size = str(rng.choice(sizes, p=[0.3, 0.4, 0.22, 0.08]))
        length, width, _ = O.CAR_SIZES[size]
        cx = x + length / 2
        if rng.random() < 0.6:
            cy = y_kerbs[1] - float(rng.uniform(0.1, 0.3)) - width / 2
            O.add_car(b, cx, cy, kit.ground_z(ground, cx, cy), np.pi + float(rng.normal(0, 0.015)), size, C.CAR,
                      ids.new("car"), float(rng.uniform(0.3, 1.8)))
        x += length + float(rng.uniform(0.6, 2.5))

    # Moving objects: oncoming cars, a car and a cyclist ahead of the ego, people on the sidewalks.
    dynamic: list[DynamicObject] = []
    for k in range(3):
        speed = float(rng.uniform(8, 12))
        start = float(rng.uniform(5, 25)) + 35.0 * k           # x at t = 0
        path, start_s = kit.lane_along_x(1.5, -1, start, extent * 2)
        kit.add_moving_car(dynamic, ids, path, speed, start_s, str(rng.choice(sizes)), float(rng.uniform(0.4, 1.6)))
    ahead, start_s = kit.lane_along_x(-1.5, 1, 18.0, extent * 2)
    kit.add_moving_car(dynamic, ids, ahead, float(rng.uniform(7.5, 9.0)), start_s, str(rng.choice(sizes)), 1.0)
    path, start_s = kit.lane_along_x(-2.3, 1, 4.0, extent * 2)
    kit.add_moving_cyclist(dynamic, ids, path, float(rng.uniform(5.6, 6.2)), start_s)
    for side in (-1, 1):
        kerb, zone, _ = sides[side]
        inner = y_kerbs[side] + KERB_STONE + zone
        spans = [(-float(rng.uniform(40, 80)), -float(rng.uniform(0, 10))),
                 (float(rng.uniform(0, 10)) + 2.0, float(rng.uniform(40, 80)))]
        kit.sidewalk_loops(dynamic, ids, rng, True, inner, side, spans, kerb)

    # Ego: 5 m/s, slows down for a while, pulls away (never faster than the cyclist ahead).
    ego_path = Path([(-25.0, -1.5), (extent * 2, -1.5)])
    profile = SpeedProfile(5.0, (("hold", 3.0, 0), ("to", 2.5, 1.0), ("hold", 2.0, 0), ("to", 5.0, 1.0)))
    scene = Scene("urban_real", seed, ground, None, b.build(), dynamic, Mover(ego_path, profile), "vehicle", 1.73,
                  ids.names, SensorRealism())
    ground.regions = np.asarray(regions, dtype=np.float64)
    return scene


def _building(b: PrimitiveBuilder, rng: np.random.Generator, ground: Ground, x0: float, x1: float, side: int,
              near: float, depth: float, height: float) -> None:
    """A building over x0..x1 whose façade is at |y| = ``near`` and extends ``depth`` away from the street."""
    cx, cy = (x0 + x1) / 2, side * (near + depth / 2)
    base = min(kit.ground_z(ground, cx + dx, cy + dy) for dx in (-(x1 - x0) / 2, (x1 - x0) / 2)
               for dy in (-depth / 2, depth / 2))
    b.box((cx, cy, base - 1.0 + (height + 1.0) / 2), (x1 - x0, depth, height + 1.0), 0.0, C.BUILDING, 0,
          mat(str(rng.choice(["brick", "plaster", "concrete"]))), float(rng.uniform(0.7, 1.3)))


def _fence(b: PrimitiveBuilder, rng: np.random.Generator, ground: Ground, x0: float, x1: float, y: float,
           base: float, chain: bool) -> None:
    zc = kit.ground_z(ground, (x0 + x1) / 2, y) + base
    O.add_fence(b, x0, y, x1, y, zc, float(rng.uniform(1.0, 1.6)), chain)


def _frontage(b: PrimitiveBuilder, rng: np.random.Generator, ground: Ground, regions: list[tuple], ids: kit.InstanceIds,
              side: int, front: float, kerb: float) -> None:
    """Blocks behind the sidewalk (|y| >= ``front``): façades, front yards, parking courts."""
    sizes = list(O.CAR_SIZES)
    x = -EXTENT + float(rng.uniform(0, 3))

    def y(across: float) -> float:
        return side * across

    while x < EXTENT - 8:
        length = min(float(rng.uniform(12, 28)), EXTENT - x)
        x0, x1 = x, x + length
        kind = str(rng.choice(["facade", "yard", "court"], p=[0.35, 0.38, 0.27]))
        if kind == "facade":
            _building(b, rng, ground, x0, x1, side, front, float(rng.uniform(10, 16)), float(rng.uniform(8, 20)))
            z = kit.ground_z(ground, (x0 + x1) / 2, y(front)) + kerb
            pos = x0 + float(rng.uniform(0, 3))
            while pos < x1 - 2:                            # climbers and hedges against the façade
                span = min(float(rng.uniform(2, 7)), x1 - pos)
                pick = rng.random()
                if pick < 0.35:
                    add_climber(b, rng, pos, pos + span, y(front), side, z, float(rng.uniform(2.0, 7.0)))
                elif pick < 0.6:
                    add_hedge(b, rng, pos, pos + span, y(front - float(rng.uniform(0.35, 0.5))), y(front), ground,
                              kerb, float(rng.uniform(0.8, 1.4)))
                pos += span + float(rng.uniform(1, 5))
        elif kind == "yard":
            depth = float(rng.uniform(3.0, 8.0))
            house_h = float(rng.uniform(4.5, 8.0))
            _building(b, rng, ground, x0 + 0.5, x1 - 0.5, side, front + depth, float(rng.uniform(9, 13)), house_h)
            lawn_raised = bool(rng.random() < 0.5)
            lawn_base = kerb if lawn_raised else 0.0
            if lawn_raised:
                ya, yb = sorted((y(front), y(front + depth + 0.5)))
                kit.slab_strip(b, x0, x1, ya, yb, True, kerb, C.TERRAIN, mat("grass_lawn"))
            drive = None
            if not lawn_raised and depth > 5.2 and rng.random() < 0.6:
                drive = x0 + float(rng.uniform(2.0, length - 2.0))
                add_region(regions, drive, y(front + depth / 2), 3.0, depth, 0.0, C.OTHER_GROUND, mat("cobble"))
                size = str(rng.choice(sizes[:3]))
                clen = O.CAR_SIZES[size][0]
                gap = float(rng.uniform(0.0, 0.3))
                cy = y(front + depth - gap - clen / 2)
                O.add_car(b, drive, cy, kit.ground_z(ground, drive, cy), side * np.pi / 2 + float(rng.normal(0, 0.03)),
                          size, C.CAR, ids.new("car"), float(rng.uniform(0.3, 1.8)))
            boundary = str(rng.choice(["hedge", "wood", "chain"], p=[0.45, 0.25, 0.3]))
            pieces = [(x0, x1)] if drive is None else [(x0, drive - 1.5), (drive + 1.5, x1)]
            for a, c in pieces:
                if c - a < 0.8:
                    continue
                if boundary == "hedge":
                    add_hedge(b, rng, a, c, y(front + 0.05), y(front + float(rng.uniform(0.6, 1.0))), ground,
                              lawn_base, float(rng.uniform(1.0, 1.8)))
                else:
                    _fence(b, rng, ground, a, c, y(front + 0.05), lawn_base, boundary == "chain")
                    # Vegetation the fence runs through: a hedge behind a chain-link fence, bushes astride.
                    if boundary == "chain" and rng.random() < 0.6:
                        add_hedge(b, rng, a, c, y(front - 0.1), y(front + 0.8), ground, lawn_base,
                                  float(rng.uniform(0.9, 1.7)))
                    else:
                        pos = a + float(rng.uniform(0.3, 2.0))
                        while pos < c - 0.3:
                            by = y(front + 0.05 + float(rng.uniform(-0.3, 0.3)))
                            O.add_bush(b, rng, pos, by, kit.ground_z(ground, pos, by) + lawn_base,
                                       float(rng.uniform(0.5, 1.1)))
                            pos += float(rng.uniform(1.5, 4.0))
            if rng.random() < 0.75:                       # a yard tree whose crown reaches over the roof
                tx = x0 + float(rng.uniform(1.5, length - 1.5))
                if drive is not None and abs(tx - drive) < 2.5:
                    tx = drive + 3.0 if drive + 3.0 < x1 - 0.5 else drive - 3.0
                ty = y(front + depth - float(rng.uniform(0.8, 2.0)))
                crown = float(rng.uniform(2.8, 4.5))
                crown_base = max(2.3, house_h - float(rng.uniform(1.0, 2.5)))
                add_street_tree(b, rng, tx, ty, kit.ground_z(ground, tx, ty) + lawn_base, crown, crown_base,
                                (0.0, side * float(rng.uniform(1, 2))))
        else:                                             # parking court: nose-in bays against a wall/hedge/fence
            court = 5.6
            back = front + court
            ya, yb = sorted((y(front), y(back)))
            kit.slab_strip(b, x0, x1, ya, yb, True, kerb, C.PARKING, mat(str(rng.choice(["asphalt_worn", "cobble"]))))
            boundary = str(rng.choice(["wall", "hedge", "fence"], p=[0.4, 0.35, 0.25]))
            if boundary == "wall":
                _building(b, rng, ground, x0, x1, side, back, float(rng.uniform(10, 15)), float(rng.uniform(6, 15)))
            elif boundary == "hedge":
                add_hedge(b, rng, x0, x1, y(back), y(back + float(rng.uniform(0.7, 1.1))), ground, kerb,
                          float(rng.uniform(1.2, 1.9)))
                _building(b, rng, ground, x0, x1, side, back + float(rng.uniform(2.5, 5)), float(rng.uniform(10, 14)),
                          float(rng.uniform(6, 14)))
            else:
                chain = bool(rng.random() < 0.5)
                _fence(b, rng, ground, x0, x1, y(back + 0.03), kerb, chain)
                add_hedge(b, rng, x0, x1, y(back + 0.1), y(back + 1.0), ground, kerb, float(rng.uniform(1.0, 1.8)))
                _building(b, rng, ground, x0, x1, side, back + float(rng.uniform(3, 6)), float(rng.uniform(10, 14)),
                          float(rng.uniform(6, 14)))
            if rng.random() < 0.4:                        # cars parked parallel along the back boundary
                pos = x0 + float(rng.uniform(0.3, 1.5))
                while pos < x1 - 3.8:
                    size = str(rng.choice(sizes[:3], p=[0.35, 0.4, 0.25]))
                    clen, cwid, _ = O.CAR_SIZES[size]
                    if pos + clen > x1 - 0.2:
                        break
                    if rng.random() < 0.8:
                        cy = y(back - float(rng.uniform(0.0, 0.3)) - cwid / 2)
                        cx = pos + clen / 2
                        O.add_car(b, cx, cy, kit.ground_z(ground, cx, cy) + kerb, float(rng.choice([0.0, np.pi])), size,
                                  C.CAR, ids.new("car"), float(rng.uniform(0.3, 1.8)))
                    pos += clen + float(rng.uniform(0.5, 1.5))
                x += length + float(rng.uniform(0.0, 3.0))
                continue
            slot = x0 + 1.4
            while slot < x1 - 1.2:
                if rng.random() < 0.75:
                    size = str(rng.choice(sizes[:3], p=[0.35, 0.4, 0.25]))
                    clen = O.CAR_SIZES[size][0]
                    gap = float(rng.uniform(0.0, 0.3))
                    cy = y(back - gap - clen / 2)
                    cx = slot + float(rng.uniform(-0.12, 0.12))
                    nose_in = rng.random() < 0.7
                    yaw = side * np.pi / 2 + (0.0 if nose_in else np.pi) + float(rng.normal(0, 0.03))
                    O.add_car(b, cx, cy, kit.ground_z(ground, cx, cy) + kerb, yaw, size, C.CAR, ids.new("car"),
                              float(rng.uniform(0.3, 1.8)))
                    if rng.random() < 0.12:               # somebody standing beside the car
                        py = y(back - clen + 0.4)
                        px = cx + float(rng.choice([-1, 1])) * 1.25
                        O.add_person(b, px, py, kit.ground_z(ground, px, py) + kerb, float(rng.uniform(-np.pi, np.pi)),
                                     float(rng.uniform(1.6, 1.9)), 0.0, C.PERSON, ids.new("person"), stride=0.0)
                slot += 2.6
        x += length + float(rng.uniform(0.0, 3.0))
