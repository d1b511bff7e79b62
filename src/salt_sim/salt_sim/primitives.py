"""Scene primitives as flat numpy arrays, one table per shape.

Shapes (all yaw-only so a ray can be moved into the local frame with one 2D rotation):
- box:       cx cy cz hx hy hz yaw            (solid, or volumetric with a mean free path)
- cylinder:  cx cy z0 z1 r                    (vertical, solid)
- ellipsoid: cx cy cz rx ry rz                (axis aligned, solid or volumetric)
- slab:      cx cy hu hv yaw offset           (a raised ground area: its top follows the
                                               ground height + offset, its sides are curbs)
Volumetric shapes (vegetation, chain-link fences) return a point at a random depth
drawn from an exponential law, so rays scatter through them instead of hitting a wall.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SHAPES = ("box", "cylinder", "ellipsoid", "slab")
GEOMETRY_COLUMNS = {"box": 7, "cylinder": 5, "ellipsoid": 6, "slab": 6}


@dataclass
class ShapeTable:
    """Geometry plus per-primitive attributes for one shape."""

    geometry: np.ndarray          # (M, columns) float64
    semantic: np.ndarray          # (M,) int32
    instance: np.ndarray          # (M,) int32
    material: np.ndarray          # (M,) int32
    scale: np.ndarray             # (M,) float64, reflectivity multiplier of the object
    mean_free_path: np.ndarray    # (M,) float64, 0 = solid

    def __len__(self) -> int:
        return int(self.geometry.shape[0])

    @staticmethod
    def empty(shape: str) -> ShapeTable:
        return ShapeTable(np.zeros((0, GEOMETRY_COLUMNS[shape])), *(np.zeros(0, np.int32) for _ in range(3)),
                          np.zeros(0), np.zeros(0))

    @staticmethod
    def concat(tables: list[ShapeTable]) -> ShapeTable:
        non_empty = [t for t in tables if len(t)]
        if len(non_empty) == 1:
            return non_empty[0]          # keeps static tables (and caches keyed on them) shared
        return ShapeTable(*(np.concatenate([getattr(t, name) for t in tables]) for name in
                            ("geometry", "semantic", "instance", "material", "scale", "mean_free_path")))


@dataclass
class Primitives:
    tables: dict[str, ShapeTable]

    def __len__(self) -> int:
        return sum(len(t) for t in self.tables.values())

    @staticmethod
    def concat(parts: list[Primitives]) -> Primitives:
        return Primitives({s: ShapeTable.concat([p.tables[s] for p in parts]) for s in SHAPES})


@dataclass
class PrimitiveBuilder:
    """Collects primitives in Python lists; ``build`` turns them into tables."""

    rows: dict[str, list[tuple]] = field(default_factory=lambda: {s: [] for s in SHAPES})

    def _add(self, shape: str, geometry: tuple, semantic: int, instance: int, material: int,
             scale: float, mean_free_path: float) -> None:
        self.rows[shape].append((geometry, semantic, instance, material, scale, mean_free_path))

    def box(self, center: tuple[float, float, float], size: tuple[float, float, float], yaw: float,
            semantic: int, instance: int, material: int, scale: float = 1.0, mean_free_path: float = 0.0) -> None:
        cx, cy, cz = center
        sx, sy, sz = size
        self._add("box", (cx, cy, cz, sx / 2, sy / 2, sz / 2, yaw), semantic, instance, material, scale,
                  mean_free_path)

    def cylinder(self, cx: float, cy: float, z0: float, z1: float, radius: float, semantic: int,
                 instance: int, material: int, scale: float = 1.0) -> None:
        self._add("cylinder", (cx, cy, z0, z1, radius), semantic, instance, material, scale, 0.0)

    def ellipsoid(self, center: tuple[float, float, float], radii: tuple[float, float, float], semantic: int,
                  instance: int, material: int, scale: float = 1.0, mean_free_path: float = 0.0) -> None:
        self._add("ellipsoid", (*center, *radii), semantic, instance, material, scale, mean_free_path)

    def slab(self, cx: float, cy: float, length: float, width: float, yaw: float, offset: float,
             semantic: int, material: int) -> None:
        self._add("slab", (cx, cy, length / 2, width / 2, yaw, offset), semantic, 0, material, 1.0, 0.0)

    def build(self) -> Primitives:
        tables = {}
        for shape in SHAPES:
            rows = self.rows[shape]
            if not rows:
                tables[shape] = ShapeTable.empty(shape)
                continue
            tables[shape] = ShapeTable(
                np.array([r[0] for r in rows], dtype=np.float64).reshape(-1, GEOMETRY_COLUMNS[shape]),
                np.array([r[1] for r in rows], dtype=np.int32),
                np.array([r[2] for r in rows], dtype=np.int32),
                np.array([r[3] for r in rows], dtype=np.int32),
                np.array([r[4] for r in rows], dtype=np.float64),
                np.array([r[5] for r in rows], dtype=np.float64),
            )
        return Primitives(tables)


def transform_local(prims: Primitives, x: float, y: float, z: float, yaw: float) -> Primitives:
    """Primitives given in an object frame, moved to (x, y, z) and turned by ``yaw``.

    Ellipsoids keep their axes (objects use spheres for moving parts).
    """
    c, s = np.cos(yaw), np.sin(yaw)
    out = {}
    for shape, table in prims.tables.items():
        g = table.geometry.copy()
        if len(g):
            lx, ly = g[:, 0].copy(), g[:, 1].copy()
            g[:, 0] = x + c * lx - s * ly
            g[:, 1] = y + s * lx + c * ly
            if shape in ("box", "ellipsoid"):
                g[:, 2] += z
            if shape == "cylinder":
                g[:, 2:4] += z
            if shape in ("box",):
                g[:, 6] += yaw
            if shape == "slab":
                g[:, 4] += yaw
        out[shape] = ShapeTable(g, table.semantic, table.instance, table.material, table.scale,
                                table.mean_free_path)
    return Primitives(out)
