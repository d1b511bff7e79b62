"""Paths (polylines with rounded corners) and speed profiles (stops, accelerations).

The ego platform and every moving object follow a ``Path`` with a ``SpeedProfile``;
positions are functions of absolute time, so they are exact at every ray's firing time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from salt_sim.ground import Ground


class Path:
    """Arc-length parametrised 2D path through waypoints, corners rounded with ``radius``."""

    def __init__(self, waypoints: list[tuple[float, float]], radius: float = 0.0, loop: bool = False,
                 spacing: float = 0.05):
        pts = np.asarray(waypoints, dtype=np.float64)
        if loop:
            pts = np.vstack([pts, pts[:1]])
        dense = [pts[0]]
        for i in range(1, len(pts) - 1):
            a, b, c = pts[i - 1], pts[i], pts[i + 1]
            u1, u2 = (b - a) / np.linalg.norm(b - a), (c - b) / np.linalg.norm(c - b)
            turn = np.arctan2(u1[0] * u2[1] - u1[1] * u2[0], float(u1 @ u2))
            cut = radius * np.tan(abs(turn) / 2.0) if radius > 0 else 0.0
            cut = min(cut, 0.45 * np.linalg.norm(b - a), 0.45 * np.linalg.norm(c - b))
            if cut < 1e-6:
                dense.append(b)
                continue
            start, end = b - u1 * cut, b + u2 * cut
            dense.append(start)
            # Quadratic Bezier through the corner: smooth, close to a circular arc.
            s = np.linspace(0.0, 1.0, max(24, int(2 * cut / 0.02)))[1:, None]
            dense.extend((1 - s) ** 2 * start + 2 * (1 - s) * s * b + s ** 2 * end)
        dense.append(pts[-1])
        coarse = np.asarray(dense)
        seg = np.linalg.norm(np.diff(coarse, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-9])
        coarse = coarse[keep]
        s_coarse = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(coarse, axis=0), axis=1))])
        self.length = float(s_coarse[-1])
        self.s = np.arange(0.0, self.length + spacing, spacing)
        self.xy = np.stack([np.interp(self.s, s_coarse, coarse[:, 0]), np.interp(self.s, s_coarse, coarse[:, 1])], 1)
        tangent = np.gradient(self.xy, axis=0)
        self.heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
        # Curvature (1/m), smoothed over ~0.5 m so the IMU does not see the polyline's kinks.
        raw = np.gradient(self.heading, self.s) if self.s.size > 1 else np.zeros(1)
        width = max(1, int(round(0.5 / spacing)))
        kernel = np.ones(width) / width
        self.curvature = np.convolve(np.pad(raw, (width // 2, width - 1 - width // 2), mode="edge"), kernel, "valid")
        self.loop = loop

    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) at arc length ``s``; beyond the end the path goes straight on."""
        s = np.asarray(s, dtype=np.float64)
        if self.loop:
            s = np.mod(s, self.length)
        inside = np.clip(s, 0.0, self.length)
        x = np.interp(inside, self.s, self.xy[:, 0])
        y = np.interp(inside, self.s, self.xy[:, 1])
        heading = np.interp(inside, self.s, self.heading)
        extra = s - inside
        return x + extra * np.cos(heading), y + extra * np.sin(heading), heading


@dataclass
class SpeedProfile:
    """Speed as a function of time built from phases.

    ``phases``: (kind, value, rate) tuples: ("hold", seconds, _) keeps the speed,
    ("to", target m/s, |acceleration| m/s^2) ramps to a speed. After the last phase
    the speed stays constant.
    """

    initial_speed: float
    phases: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        times, speeds = [0.0], [self.initial_speed]
        for kind, value, rate in self.phases:
            if kind == "hold":
                times.append(times[-1] + value)
                speeds.append(speeds[-1])
            elif kind == "to":
                duration = abs(value - speeds[-1]) / max(rate, 1e-6)
                times.append(times[-1] + duration)
                speeds.append(value)
            else:
                raise ValueError(f"unknown speed phase {kind!r}")
        self._t = np.asarray(times)
        self._v = np.asarray(speeds)
        # Arc length at each knot (speed is piecewise linear -> trapezoids are exact).
        self._s = np.concatenate([[0.0], np.cumsum(np.diff(self._t) * (self._v[1:] + self._v[:-1]) / 2.0)])

    def speed(self, t: np.ndarray | float) -> np.ndarray:
        return np.interp(t, self._t, self._v)

    def acceleration(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        slopes = np.append(np.diff(self._v) / np.maximum(np.diff(self._t), 1e-9), 0.0)
        idx = np.searchsorted(self._t, t, "right") - 1
        return np.where(idx >= 0, slopes[np.clip(idx, 0, len(slopes) - 1)], 0.0)

    def distance(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        idx = np.clip(np.searchsorted(self._t, t, "right") - 1, 0, len(self._t) - 1)
        t0, v0, s0 = self._t[idx], self._v[idx], self._s[idx]
        v1 = self.speed(t)
        return s0 + (np.maximum(t, t0) - t0) * (v0 + v1) / 2.0 + np.minimum(t - t0, 0.0) * v0


@dataclass
class Mover:
    """Something that follows a path: position and heading at absolute time."""

    path: Path
    profile: SpeedProfile
    start_s: float = 0.0
    z_offset: float = 0.0

    def planar(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.path.at(self.start_s + self.profile.distance(t))

    def kinematics(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(heading, speed, tangential acceleration, curvature) at ``t``, analytically."""
        t = np.asarray(t, dtype=np.float64)
        s = self.start_s + self.profile.distance(t)
        if self.path.loop:
            s = np.mod(s, self.path.length)
        s_in = np.clip(s, 0.0, self.path.length)
        heading = np.interp(s_in, self.path.s, self.path.heading)
        curvature = np.where(s > self.path.length, 0.0, np.interp(s_in, self.path.s, self.path.curvature))
        return heading, self.profile.speed(t), self.profile.acceleration(t), curvature


def ground_aligned_poses(ground: Ground | None, x: np.ndarray, y: np.ndarray, heading: np.ndarray,
                         z_offset: float = 0.0) -> np.ndarray:
    """(K, 4, 4) poses of a wheeled platform standing on the ground (pitch/roll from the slope)."""
    x, y, heading = (np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in (x, y, heading))
    if ground is None:
        z, gx, gy = np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)
    else:
        z, gx, gy = ground.height_and_gradient(x, y)
    up = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    forward = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], axis=1)
    forward -= np.einsum("ij,ij->i", forward, up)[:, None] * up
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    left = np.cross(up, forward)
    poses = np.tile(np.eye(4), (x.size, 1, 1))
    poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = forward, left, up
    poses[:, :3, 3] = np.stack([x, y, z + z_offset], axis=1)
    return poses


def ground_aligned_pose(ground: Ground | None, x: float, y: float, heading: float, z_offset: float = 0.0
                        ) -> np.ndarray:
    """4x4 pose of a wheeled platform standing on the ground (pitch/roll from the slope)."""
    return ground_aligned_poses(ground, np.array([x]), np.array([y]), np.array([heading]), z_offset)[0]
