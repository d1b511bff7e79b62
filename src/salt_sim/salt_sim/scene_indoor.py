"""``indoor``: an office floor under a ceiling (walls, columns, furniture, walkers on loops),
seen from a wheelchair."""

from __future__ import annotations

import numpy as np

from salt_sim import classes as C
from salt_sim import objects as O
from salt_sim.ground import Ground, add_region
from salt_sim.materials import mat
from salt_sim.primitives import PrimitiveBuilder
from salt_sim.raycast import Ceiling
from salt_sim.scene import DynamicObject, Scene
from salt_sim.scene_kit import InstanceIds, add_walker
from salt_sim.trajectory import Mover, Path, SpeedProfile

__all__ = ["indoor"]


def indoor(rng: np.random.Generator, seed: int) -> Scene:
    ground = Ground((0.0, 0.0), np.array([[0.004, 2.1, 1.7, 0.3, 1.1]]), C.FLOOR, mat("tiles"), np.zeros((0, 9)))
    regions: list[tuple] = []
    add_region(regions, -10.0, 7.0, 20.0, 6.0, 0.0, C.FLOOR, mat("fabric"))     # carpet in the north room
    add_region(regions, 6.0, -1.0, 8.0, 5.0, 0.0, C.FLOOR, mat("wood"))          # parquet in the lounge
    ground.regions = np.asarray(regions, dtype=np.float64)
    height = 3.0
    ceiling = Ceiling(height, C.CEILING, mat("ceiling_panel"))
    b = PrimitiveBuilder()
    ids = InstanceIds()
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
            add_walker(dynamic, ids, rng, path, first + k * path.length / 2, speed=speed)

    # Wheelchair loop: a left turn after ~2 s, a stop at ~9 s, through the doorway later.
    ego_path = Path([(12.0, -5.0), (15.0, -5.0), (15.0, 7.0), (-2.0, 7.0), (-2.0, -5.0)], radius=1.5, loop=True)
    profile = SpeedProfile(0.6, (("to", 1.0, 0.5), ("hold", 6.0, 0), ("to", 0.0, 0.6), ("hold", 1.5, 0),
                                 ("to", 1.0, 0.5), ("hold", 20.0, 0), ("to", 0.6, 0.4), ("hold", 3.0, 0),
                                 ("to", 1.1, 0.4)))
    return Scene("indoor", seed, ground, ceiling, b.build(), dynamic, Mover(ego_path, profile, 0.0), "wheelchair",
                 1.1, ids.names)
