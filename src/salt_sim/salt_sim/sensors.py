"""LiDAR models: firing patterns, noise figures and mounting (rigs with extrinsics).

Spinning sensors (HDL-64E, VLP-32C, VLP-16 like) fire all lasers of a column at once
and turn clockwise at 10 Hz; their points carry ``ring`` (0 = lowest beam) and
``time``. The Livox-like sensors sample a pattern that depends on absolute time
through incommensurate frequencies, so successive frames cover new directions
(non-repetitive scanning); their points carry ``time``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FRAME_PERIOD_S = 0.1


@dataclass(frozen=True)
class LidarModel:
    model: str
    kind: str                 # "spinning" or "livox"
    max_range: float
    min_range: float
    range_noise: float        # m, 1 sigma
    intensity_noise: float    # multiplier of the material speckle
    dropout: float            # base probability of a missing return
    elevations_deg: tuple[float, ...] = ()
    columns: int = 0
    points_per_frame: int = 0
    fov_h_deg: float = 360.0
    fov_v_deg: tuple[float, float] = (-90.0, 90.0)

    @property
    def has_ring(self) -> bool:
        return self.kind == "spinning"


VLP32C_ELEVATIONS = (-25.0, -15.639, -11.31, -8.843, -7.254, -6.148, -5.333, -4.667, -4.0, -3.667,
                     -3.333, -3.0, -2.667, -2.333, -2.0, -1.667, -1.333, -1.0, -0.667, -0.333, 0.0,
                     0.333, 0.667, 1.0, 1.333, 1.667, 2.333, 3.333, 4.667, 7.0, 10.333, 15.0)

MODELS: dict[str, LidarModel] = {
    "hdl64": LidarModel(
        "hdl64", "spinning", max_range=120.0, min_range=0.9, range_noise=0.02, intensity_noise=1.0,
        dropout=0.02,
        elevations_deg=tuple(np.concatenate([np.linspace(-24.33, -8.83, 32), np.linspace(-8.33, 2.0, 32)])),
        columns=2083, fov_v_deg=(-24.33, 2.0)),
    "vlp32": LidarModel(
        "vlp32", "spinning", max_range=200.0, min_range=0.8, range_noise=0.03, intensity_noise=1.0,
        dropout=0.02, elevations_deg=VLP32C_ELEVATIONS, columns=1800, fov_v_deg=(-25.0, 15.0)),
    "vlp16": LidarModel(
        "vlp16", "spinning", max_range=100.0, min_range=0.4, range_noise=0.03, intensity_noise=1.2,
        dropout=0.02, elevations_deg=tuple(np.linspace(-15.0, 15.0, 16)), columns=1800,
        fov_v_deg=(-15.0, 15.0)),
    "mid360": LidarModel(
        "mid360", "livox", max_range=70.0, min_range=0.2, range_noise=0.02, intensity_noise=1.0,
        dropout=0.01, points_per_frame=20000, fov_v_deg=(-7.0, 52.0)),
    "hap": LidarModel(
        "hap", "livox", max_range=150.0, min_range=0.5, range_noise=0.02, intensity_noise=0.8,
        dropout=0.01, points_per_frame=45200, fov_h_deg=120.0, fov_v_deg=(-12.5, 12.5)),
}


@dataclass(frozen=True)
class MountedLidar:
    name: str                 # topic name: /lidar/<name>/points, frame_id <name>
    model: LidarModel
    extrinsic: np.ndarray     # 4x4, sensor frame in base_link


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def make_extrinsic(x: float, y: float, z: float, roll: float = 0.0, pitch: float = 0.0,
                   yaw: float = 0.0) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3] = rotation_rpy(roll, pitch, yaw)
    matrix[:3, 3] = (x, y, z)
    return matrix


RIG_NAMES = ("hdl64", "vlp32", "vlp16", "mid360", "hap", "campus_rig")


def make_rig(lidar: str, mount_height: float) -> list[MountedLidar]:
    """Sensors for a ``--lidar`` choice (a model name, ``campus_rig``, or a comma list),
    sorted by name (the topic order of the merged ground-truth scan)."""
    if lidar == "campus_rig":
        # Sensor box of the paper's outdoor platform: spinning on the roof, the solid-state
        # one looking forward (slightly down), the hybrid-solid one mounted upside down to
        # cover the near field.
        rig = [
            MountedLidar("vlp32", MODELS["vlp32"], make_extrinsic(0.0, 0.0, mount_height + 0.25)),
            MountedLidar("hap", MODELS["hap"], make_extrinsic(1.3, 0.0, mount_height - 0.2, pitch=np.radians(4.0))),
            MountedLidar("mid360", MODELS["mid360"],
                         make_extrinsic(0.9, 0.0, mount_height - 0.05, roll=np.pi, pitch=np.radians(-10.0))),
        ]
    else:
        names = [n.strip() for n in lidar.split(",") if n.strip()]
        unknown = [n for n in names if n not in MODELS]
        if unknown or not names:
            raise ValueError(f"unknown lidar {unknown or lidar!r}; choose from {', '.join(RIG_NAMES)}")
        if len(set(names)) != len(names):
            raise ValueError(f"lidar {lidar!r}: each model at most once (names are topic names)")
        rig = []
        for i, name in enumerate(names):
            height = mount_height if MODELS[name].kind == "spinning" or len(names) == 1 else mount_height - 0.2
            rig.append(MountedLidar(name, MODELS[name], make_extrinsic(0.3 * i, 0.0, height)))
    return sorted(rig, key=lambda m: m.name)


def _triangle(phase: np.ndarray) -> np.ndarray:
    """Triangle wave in [0, 1] with period 1."""
    frac = phase - np.floor(phase)
    return 1.0 - np.abs(2.0 * frac - 1.0)


@dataclass
class FiringPattern:
    directions: np.ndarray        # (N, 3) unit vectors in the sensor frame
    time: np.ndarray              # (N,) s since the frame stamp, non-decreasing
    ring: np.ndarray | None       # (N,) uint16 for spinning sensors


def directions_from_angles(azimuth: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    ce = np.cos(elevation)
    return np.stack([ce * np.cos(azimuth), ce * np.sin(azimuth), np.sin(elevation)], axis=1)


def firing_pattern(model: LidarModel, frame_index: int, density: float = 1.0) -> FiringPattern:
    """Rays of one 0.1 s frame. ``density`` scales columns / points per frame (bag size)."""
    if model.kind == "spinning":
        columns = max(8, int(round(model.columns * density)))
        elevations = np.radians(np.asarray(model.elevations_deg))
        lasers = elevations.size
        step = 2.0 * np.pi / columns
        # The column grid drifts a little from frame to frame, like a free-running motor.
        start = np.pi - step * ((frame_index * 0.381966) % 1.0)
        azimuth = start - np.arange(columns) * step
        # Outer products: trigonometry on columns and lasers only, not on every ray.
        ca, sa = np.cos(azimuth), np.sin(azimuth)
        ce, se = np.cos(elevations), np.sin(elevations)
        directions = np.empty((columns, lasers, 3))
        directions[:, :, 0] = ca[:, None] * ce[None, :]
        directions[:, :, 1] = sa[:, None] * ce[None, :]
        directions[:, :, 2] = se[None, :]
        ring = np.tile(np.arange(lasers, dtype=np.uint16), columns)
        time = np.repeat(np.arange(columns) * (FRAME_PERIOD_S / columns), lasers)
        return FiringPattern(directions.reshape(-1, 3), time, ring)
    n = max(16, int(round(model.points_per_frame * density)))
    k = np.arange(n)
    time = k * (FRAME_PERIOD_S / n)
    t_abs = frame_index * FRAME_PERIOD_S + time
    v_lo, v_hi = np.radians(model.fov_v_deg[0]), np.radians(model.fov_v_deg[1])
    if model.model == "mid360":
        lasers = 4
        laser = k % lasers
        azimuth = 2.0 * np.pi * (10.0 * t_abs + laser / lasers + 0.0713 * np.sin(2.0 * np.pi * 0.37 * t_abs))
        sweep = _triangle(1237.31 * t_abs + laser * 0.25 + 0.5 * np.sin(2.0 * np.pi * 3.1 * t_abs))
        # Denser close to the horizon, as the real rosette-like pattern.
        elevation = v_lo + (v_hi - v_lo) * sweep ** 1.35
    else:
        lasers = 6
        laser = k % lasers
        half_h = np.radians(model.fov_h_deg) / 2.0
        azimuth = -half_h + 2.0 * half_h * _triangle(71.113 * t_abs + 0.0371 * laser)
        band = (v_hi - v_lo) / lasers
        wobble = _triangle(2113.77 * t_abs + laser / lasers)
        elevation = v_lo + band * (laser + wobble)
    return FiringPattern(directions_from_angles(azimuth, elevation), time, None)
