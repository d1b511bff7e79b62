"""The scene a simulation runs in, and what moves in it.

A ``Scene`` holds the ground, an optional ceiling, the static primitives, the moving
objects (each with a fixed instance id for the whole sequence) and the ego path. The
scenarios that build one from a seed are listed in :mod:`salt_sim.scenarios`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from salt_sim.ground import Ground
from salt_sim.primitives import PrimitiveBuilder, Primitives
from salt_sim.raycast import Ceiling
from salt_sim.realism import SensorRealism
from salt_sim.trajectory import Mover, ground_aligned_poses

__all__ = ["DynamicObject", "Scene"]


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
