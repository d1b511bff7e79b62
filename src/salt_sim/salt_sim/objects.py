"""Object templates: cars, people, cyclists, bicycles, trees, furniture, street furniture.

Every ``add_*`` function appends primitives to a ``PrimitiveBuilder`` in world
coordinates; ``yaw`` turns the object about its own vertical axis and ``z`` is the
height of the surface it stands on.
"""

from __future__ import annotations

import numpy as np

from salt_sim import classes as C
from salt_sim.materials import mat
from salt_sim.primitives import PrimitiveBuilder

CAR_SIZES: dict[str, tuple[float, float, float]] = {
    "small": (3.7, 1.65, 1.45), "sedan": (4.6, 1.8, 1.45), "suv": (4.8, 1.95, 1.75), "van": (5.3, 2.0, 2.1),
}


def _local(x: float, y: float, yaw: float, lx: float, ly: float) -> tuple[float, float]:
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * lx - s * ly, y + s * lx + c * ly


def add_car(b: PrimitiveBuilder, x: float, y: float, z: float, yaw: float, size: str, semantic: int,
            instance: int, paint_scale: float) -> None:
    length, width, height = CAR_SIZES[size]
    body_top = 0.3 + 0.55 * (height - 0.3)
    b.box((*_local(x, y, yaw, 0.0, 0.0), z + (0.3 + body_top) / 2), (length, width, body_top - 0.3), yaw,
          semantic, instance, mat("car_paint"), paint_scale)
    cabin_len = (0.85 if size == "van" else 0.55) * length
    cabin_shift = (0.05 if size == "van" else -0.08) * length
    b.box((*_local(x, y, yaw, cabin_shift, 0.0), z + (body_top + height) / 2),
          (cabin_len, width - 0.14, height - body_top), yaw, semantic, instance, mat("glass"), 2.0)
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.box((*_local(x, y, yaw, sx * (length / 2 - 0.75), sy * (width / 2 - 0.13)), z + 0.27),
                  (0.64, 0.24, 0.64), yaw, semantic, instance, mat("rubber"))


def add_person(b: PrimitiveBuilder, x: float, y: float, z: float, heading: float, height: float,
               phase: float, semantic: int, instance: int, stride: float = 0.2) -> None:
    swing = stride * np.sin(phase)
    hip = 0.47 * height
    for side, sign in ((-1, 1.0), (1, -1.0)):
        lx, ly = _local(x, y, heading, sign * swing, side * 0.1)
        b.cylinder(lx, ly, z, z + hip, 0.075, semantic, instance, mat("skin_cloth"), 0.9)
        ax, ay = _local(x, y, heading, -sign * 0.6 * swing, side * 0.24)
        b.cylinder(ax, ay, z + 0.5 * height, z + 0.8 * height, 0.045, semantic, instance, mat("skin_cloth"), 1.1)
    b.cylinder(x, y, z + hip, z + 0.82 * height, 0.17, semantic, instance, mat("skin_cloth"))
    b.ellipsoid((x, y, z + 0.91 * height), (0.11, 0.11, 0.12), semantic, instance, mat("skin_cloth"), 1.2)


def add_bicycle(b: PrimitiveBuilder, x: float, y: float, z: float, yaw: float, semantic: int,
                instance: int) -> None:
    for lx in (-0.52, 0.52):
        b.box((*_local(x, y, yaw, lx, 0.0), z + 0.34), (0.68, 0.05, 0.68), yaw, semantic, instance, mat("rubber"), 3.0)
    b.box((*_local(x, y, yaw, 0.0, 0.0), z + 0.62), (0.95, 0.05, 0.08), yaw, semantic, instance, mat("metal"))
    b.box((*_local(x, y, yaw, 0.45, 0.0), z + 0.95), (0.06, 0.55, 0.05), yaw, semantic, instance, mat("metal"))
    b.box((*_local(x, y, yaw, -0.2, 0.0), z + 0.9), (0.25, 0.12, 0.06), yaw, semantic, instance, mat("fabric"))


def add_cyclist(b: PrimitiveBuilder, x: float, y: float, z: float, heading: float, phase: float,
                semantic: int, instance: int) -> None:
    add_bicycle(b, x, y, z, heading, semantic, instance)
    tx, ty = _local(x, y, heading, -0.1, 0.0)
    b.cylinder(tx, ty, z + 0.95, z + 1.5, 0.17, semantic, instance, mat("skin_cloth"))
    hx, hy = _local(x, y, heading, 0.0, 0.0)
    b.ellipsoid((hx, hy, z + 1.63), (0.12, 0.12, 0.13), semantic, instance, mat("skin_cloth"), 1.2)
    for side, sign in ((-1, 1.0), (1, -1.0)):
        lx, ly = _local(x, y, heading, -0.05 + 0.12 * sign * np.sin(phase), side * 0.12)
        b.cylinder(lx, ly, z + 0.35, z + 0.95, 0.07, semantic, instance, mat("skin_cloth"), 0.9)


def add_tree(b: PrimitiveBuilder, rng: np.random.Generator, x: float, y: float, z: float,
             trunk_semantic: int = C.TRUNK, crown_semantic: int = C.VEGETATION) -> None:
    trunk_h = rng.uniform(1.8, 3.5)
    trunk_r = rng.uniform(0.12, 0.3)
    crown = rng.uniform(1.4, 3.0)
    b.cylinder(x, y, z - 0.2, z + trunk_h + 0.6 * crown, trunk_r, trunk_semantic, 0, mat("bark"))
    for _ in range(int(rng.integers(2, 5))):
        off = rng.normal(0.0, 0.35 * crown, 3)
        radii = crown * rng.uniform(0.6, 1.0, 3)
        b.ellipsoid((x + off[0], y + off[1], z + trunk_h + crown * 0.8 + 0.5 * off[2]), tuple(radii),
                    crown_semantic, 0, mat("foliage"), rng.uniform(0.8, 1.2), mean_free_path=rng.uniform(0.25, 0.5))


def add_bush(b: PrimitiveBuilder, rng: np.random.Generator, x: float, y: float, z: float, size: float,
             semantic: int = C.VEGETATION) -> None:
    for _ in range(int(rng.integers(1, 4))):
        off = rng.normal(0.0, 0.3 * size, 2)
        r = size * rng.uniform(0.5, 0.9)
        b.ellipsoid((x + off[0], y + off[1], z + 0.6 * r), (r, r * rng.uniform(0.7, 1.2), 0.7 * r), semantic, 0,
                    mat("foliage"), rng.uniform(0.8, 1.2), mean_free_path=0.22)


def add_street_lamp(b: PrimitiveBuilder, x: float, y: float, z: float, arm_yaw: float, height: float) -> None:
    b.cylinder(x, y, z, z + height, 0.09, C.POLE, 0, mat("metal"))
    ax, ay = _local(x, y, arm_yaw, 0.8, 0.0)
    b.box((ax, ay, z + height - 0.1), (1.6, 0.12, 0.12), arm_yaw, C.POLE, 0, mat("metal"))


def add_traffic_sign(b: PrimitiveBuilder, x: float, y: float, z: float, facing_yaw: float, height: float) -> None:
    b.cylinder(x, y, z, z + height, 0.04, C.POLE, 0, mat("metal"))
    b.box((x, y, z + height + 0.3), (0.04, 0.65, 0.65), facing_yaw, C.TRAFFIC_SIGN, 0, mat("sign"))


def add_fence(b: PrimitiveBuilder, x0: float, y0: float, x1: float, y1: float, z: float, height: float,
              chain_link: bool) -> None:
    length = float(np.hypot(x1 - x0, y1 - y0))
    yaw = float(np.arctan2(y1 - y0, x1 - x0))
    if chain_link:
        b.box(((x0 + x1) / 2, (y0 + y1) / 2, z + height / 2), (length, 0.05, height), yaw, C.FENCE, 0,
              mat("metal"), 0.8, mean_free_path=0.08)
        posts = max(2, int(length / 2.5) + 1)
        for f in np.linspace(0.0, 1.0, posts):
            b.cylinder(x0 + f * (x1 - x0), y0 + f * (y1 - y0), z, z + height + 0.05, 0.03, C.FENCE, 0, mat("metal"))
    else:
        b.box(((x0 + x1) / 2, (y0 + y1) / 2, z + height / 2), (length, 0.06, height), yaw, C.FENCE, 0, mat("wood"))


def add_table(b: PrimitiveBuilder, x: float, y: float, yaw: float, instance: int, length: float = 1.4,
              width: float = 0.8) -> None:
    b.box((x, y, 0.73), (length, width, 0.04), yaw, C.TABLE, instance, mat("wood"))
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.box((*_local(x, y, yaw, sx * (length / 2 - 0.06), sy * (width / 2 - 0.06)), 0.355),
                  (0.05, 0.05, 0.71), yaw, C.TABLE, instance, mat("metal"))


def add_chair(b: PrimitiveBuilder, x: float, y: float, yaw: float, instance: int) -> None:
    b.box((x, y, 0.45), (0.45, 0.45, 0.05), yaw, C.CHAIR, instance, mat("upholstery"), 1.5)
    b.box((*_local(x, y, yaw, -0.2, 0.0), 0.72), (0.05, 0.45, 0.5), yaw, C.CHAIR, instance, mat("upholstery"), 1.5)
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.box((*_local(x, y, yaw, sx * 0.19, sy * 0.19), 0.215), (0.03, 0.03, 0.43), yaw, C.CHAIR, instance,
                  mat("metal"))


def add_sofa(b: PrimitiveBuilder, x: float, y: float, yaw: float, instance: int, length: float = 2.0) -> None:
    depth = 0.9
    b.box((x, y, 0.22), (depth, length, 0.44), yaw, C.SOFA, instance, mat("upholstery"))
    b.box((*_local(x, y, yaw, -depth / 2 + 0.1, 0.0), 0.62), (0.2, length, 0.4), yaw, C.SOFA, instance,
          mat("upholstery"))
    for sy in (-1, 1):
        b.box((*_local(x, y, yaw, 0.0, sy * (length / 2 - 0.1)), 0.55), (depth, 0.2, 0.25), yaw, C.SOFA, instance,
              mat("upholstery"))
