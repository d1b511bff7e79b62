"""Building blocks the scenario builders share: instance ids, ground heights, random ground,
raised strips, drawers of moving people / cars / cyclists, moving cars and cyclists on their
paths, walkers on sidewalk loops."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from salt_sim import classes as C
from salt_sim import objects as O
from salt_sim.ground import Ground
from salt_sim.materials import mat
from salt_sim.primitives import PrimitiveBuilder
from salt_sim.scene import DynamicObject
from salt_sim.trajectory import Mover, Path, SpeedProfile

__all__ = ["InstanceIds", "add_moving_car", "add_moving_cyclist", "add_walker", "car_drawer", "constant_speed",
           "cyclist_drawer", "ground_z", "lane_along_x", "person_drawer", "random_ground", "sidewalk_loops",
           "slab_strip", "start_outdoor_scene"]


class InstanceIds:
    """Instance ids: 1, 2, ... in creation order, so the same seed gives the same ids."""

    def __init__(self) -> None:
        self.next = 1
        self.names: dict[int, str] = {}

    def new(self, kind: str) -> int:
        value = self.next
        self.next += 1
        self.names[value] = kind
        return value


def ground_z(ground: Ground, x: float, y: float) -> float:
    return float(ground.height(np.array([x]), np.array([y]))[0])


def random_ground(rng: np.random.Generator, slope: float, bump: float) -> tuple[tuple[float, float], np.ndarray]:
    slope_xy = (float(rng.uniform(-slope, slope)), float(rng.uniform(-slope, slope)))
    bumps = []
    for amp, wavelength in ((bump, 60.0), (bump * 0.6, 35.0)):
        k = 2 * np.pi / (wavelength * rng.uniform(0.8, 1.25))
        bumps.append((amp, k, k * rng.uniform(0.6, 1.4), rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi)))
    return slope_xy, np.asarray(bumps)


def start_outdoor_scene(rng: np.random.Generator, slope: float, bump: float, lawn: str
                        ) -> tuple[Ground, list[tuple], PrimitiveBuilder, InstanceIds]:
    """What every outdoor scenario starts from: random terrain (class TERRAIN, material ``lawn``),
    an empty list of ground regions (the scenario stores them in ``ground.regions`` when done),
    an empty primitive builder and fresh instance ids."""
    slope_xy, bumps = random_ground(rng, slope, bump)
    ground = Ground(slope_xy, bumps, C.TERRAIN, mat(lawn), np.zeros((0, 9)))
    return ground, [], PrimitiveBuilder(), InstanceIds()


def slab_strip(b: PrimitiveBuilder, x0: float, x1: float, y0: float, y1: float, along_x: bool,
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


def person_drawer(height: float, semantic: int, instance: int, speed: float) -> Callable:
    cadence = 2 * np.pi * 0.9 * speed / 1.3

    def draw(b: PrimitiveBuilder, x: float, y: float, z: float, heading: float, t: float) -> None:
        O.add_person(b, x, y, z, heading, height, cadence * t, semantic, instance)
    return draw


def car_drawer(size: str, semantic: int, instance: int, paint: float) -> Callable:
    def draw(b: PrimitiveBuilder, x: float, y: float, z: float, heading: float, t: float) -> None:
        O.add_car(b, x, y, z, heading, size, semantic, instance, paint)
    return draw


def cyclist_drawer(semantic: int, instance: int) -> Callable:
    def draw(b: PrimitiveBuilder, x: float, y: float, z: float, heading: float, t: float) -> None:
        O.add_cyclist(b, x, y, z, heading, 2 * np.pi * 1.2 * t, semantic, instance)
    return draw


def constant_speed(speed: float) -> SpeedProfile:
    return SpeedProfile(speed)


def lane_along_x(y: float, direction: int, x_at_start: float, reach: float) -> tuple[Path, float]:
    """A straight lane along x at ``y``, driven in ``direction`` (+1 / -1) from x = -direction * reach
    to direction * reach, and the arc length at which a mover on it is at ``x_at_start``."""
    path = Path([(-direction * reach, y), (direction * reach, y)])
    return path, reach + direction * x_at_start


def add_moving_car(dynamic: list[DynamicObject], ids: InstanceIds, path: Path, speed: float, start_s: float,
                   size: str, paint: float) -> None:
    """A car of ``size`` (``O.CAR_SIZES``) driving ``path`` at ``speed`` from arc length ``start_s``."""
    inst = ids.new("car")
    dynamic.append(DynamicObject("car", C.MOVING_CAR, inst, Mover(path, constant_speed(speed), start_s),
                                 car_drawer(size, C.MOVING_CAR, inst, paint)))


def add_moving_cyclist(dynamic: list[DynamicObject], ids: InstanceIds, path: Path, speed: float,
                       start_s: float) -> None:
    """A cyclist riding ``path`` at ``speed`` from arc length ``start_s``."""
    inst = ids.new("cyclist")
    dynamic.append(DynamicObject("cyclist", C.MOVING_BICYCLIST, inst, Mover(path, constant_speed(speed), start_s),
                                 cyclist_drawer(C.MOVING_BICYCLIST, inst)))


def add_walker(dynamic: list[DynamicObject], ids: InstanceIds, rng: np.random.Generator, path: Path,
                start_s: float, z_offset: float = 0.0, speed: float | None = None,
                profile: SpeedProfile | None = None) -> None:
    speed = float(rng.uniform(1.0, 1.6)) if speed is None else speed
    inst = ids.new("person")
    mover = Mover(path, profile or constant_speed(speed), start_s, z_offset)
    dynamic.append(DynamicObject("person", C.MOVING_PERSON, inst, mover,
                                 person_drawer(float(rng.uniform(1.55, 1.92)), C.MOVING_PERSON, inst, speed)))


def sidewalk_loops(dynamic: list[DynamicObject], ids: InstanceIds, rng: np.random.Generator, along_x: bool,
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
        add_walker(dynamic, ids, rng, path, float(rng.uniform(0.0, path.length)), z_offset)
