"""Pseudo-camera rig (SALT Sec. 3.3.1, "4D Point Cloud as Videos through Optimization").

* N co-visible pseudo-cameras whose optical axes meet at one point (the pivot). Camera k is the
  primary rotated about the ground normal through the pivot by 2 pi k / N: the cameras stand around
  the platform and all look at the pivot (default 8, surround view).
* Intrinsics like a real camera (fx = fy = 421.466, 640 x 480 by default).
* The primary camera is placed from the motion direction and the ground plane: the *ground frame* has
  z along the ground normal, x along the motion direction projected on the ground and its origin on
  the ground below the platform. The primary stands ``distance`` behind the pivot, at height ``t``
  above the ground, pitched down by ``alpha`` (the two parameters Eq. t / Eq. r optimise).
* The transforms of the other cameras to the primary are fixed per sequence
  (``PseudoCameraRig.relative``): the optimiser moves the primary, the rig follows rigidly.
* Ablation rigs of the paper's Table "ablation": ``bev_rig`` (looking straight down) and
  ``origin_view_rig`` (real-camera-like: at the sensor, looking forward).

Frames: all poses are 4x4 camera-in-base (``base`` = the superframe's centre frame); the optical
frame is z forward, x right, y down.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .render import PinholeCamera

DEFAULT_FOCAL = 421.466


def intrinsics(width: int = 640, height: int = 480, fx: float = DEFAULT_FOCAL,
               fy: float = DEFAULT_FOCAL) -> np.ndarray:
    """Pinhole K with the principal point at the image centre (pixel centres at integers)."""
    return np.array([[fx, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def ground_frame(motion_direction: np.ndarray, ground_normal: np.ndarray, ground_offset: float,
                 platform_origin: np.ndarray | None = None) -> np.ndarray:
    """4x4 ground-frame-in-base: z = ground normal (n . p + d = 0, pointing up), x = the motion
    direction projected on the ground, origin = the platform origin dropped onto the ground."""
    n = np.asarray(ground_normal, dtype=np.float64)
    norm = np.linalg.norm(n)
    n, d = n / norm, float(ground_offset) / norm
    forward = np.asarray(motion_direction, dtype=np.float64)
    forward = forward - n * (forward @ n)
    if np.linalg.norm(forward) < 1e-9:  # standing still or moving along the normal: keep base x
        forward = np.array([1.0, 0.0, 0.0]) - n * n[0]
    forward /= np.linalg.norm(forward)
    origin = np.zeros(3) if platform_origin is None else np.asarray(platform_origin, dtype=np.float64)
    frame = np.eye(4)
    frame[:3, 0], frame[:3, 1], frame[:3, 2] = forward, np.cross(n, forward), n
    frame[:3, 3] = origin - n * (origin @ n + d)
    return frame


def camera_in_ground(position: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    """4x4 optical-frame pose in the ground frame: heading ``yaw`` about z (0 = forward, +x),
    looking down by ``pitch`` (radians)."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    z_axis = np.array([cy * cp, sy * cp, -sp])  # optical axis
    x_axis = np.array([sy, -cy, 0.0])  # image right
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x_axis, np.cross(z_axis, x_axis), z_axis
    pose[:3, 3] = position
    return pose


def _rotation_about_z(angle: float, pivot: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    rot = np.eye(4)
    rot[:2, :2] = [[c, -s], [s, c]]
    rot[:3, 3] = pivot - rot[:3, :3] @ pivot
    return rot


@dataclass(frozen=True)
class RigGeometry:
    """Shape of the co-visible rig: ``n_cameras`` around the pivot, the primary at horizontal
    ``distance`` (m) behind the pivot; image size and focal length like a real camera."""

    n_cameras: int = 8
    distance: float = 12.0
    width: int = 640
    height: int = 480
    fx: float = DEFAULT_FOCAL
    fy: float = DEFAULT_FOCAL


@dataclass
class PseudoCameraRig:
    """A primary pseudo-camera parameterised by (t, alpha) plus fixed transforms to the others.

    ``relative[k]`` is camera k in the primary's frame (identity for k = 0), fixed per sequence.
    """

    geometry: RigGeometry = field(default_factory=RigGeometry)
    relative: list[np.ndarray] = field(default_factory=list)

    @classmethod
    def build(cls, geometry: RigGeometry = RigGeometry(), t: float = 6.0, alpha: float = np.deg2rad(20.0)
              ) -> PseudoCameraRig:
        """Build the rig at (t, alpha): the relative transforms are taken there and then kept."""
        primary = cls.primary_in_ground(geometry, t, alpha)
        pivot = cls.pivot_in_ground(geometry, t, alpha)
        inverse = np.linalg.inv(primary)
        relative = [inverse @ _rotation_about_z(2.0 * np.pi * k / geometry.n_cameras, pivot) @ primary
                    for k in range(geometry.n_cameras)]
        relative[0] = np.eye(4)
        return cls(geometry, relative)

    @staticmethod
    def primary_in_ground(geometry: RigGeometry, t: float, alpha: float) -> np.ndarray:
        """Primary pose in the ground frame: ``distance`` behind the pivot, height t, pitch alpha."""
        return camera_in_ground(np.array([-geometry.distance, 0.0, t]), 0.0, alpha)

    @staticmethod
    def pivot_in_ground(geometry: RigGeometry, t: float, alpha: float) -> np.ndarray:
        """Where the optical axes meet: on the primary's axis above (or below) the platform origin."""
        return np.array([0.0, 0.0, t - geometry.distance * np.tan(alpha)])

    def k(self) -> np.ndarray:
        g = self.geometry
        return intrinsics(g.width, g.height, g.fx, g.fy)

    def cameras(self, ground: np.ndarray, t: float, alpha: float) -> list[PinholeCamera]:
        """All cameras (primary first) for a keyframe with ground frame ``ground`` (4x4 in base)."""
        primary = ground @ self.primary_in_ground(self.geometry, t, alpha)
        k = self.k()
        return [PinholeCamera(k, primary @ rel, self.geometry.width, self.geometry.height)
                for rel in self.relative]

    def primary(self, ground: np.ndarray, t: float, alpha: float) -> PinholeCamera:
        g = self.geometry
        return PinholeCamera(self.k(), ground @ self.primary_in_ground(g, t, alpha), g.width, g.height)


def pitch_range(t: float, max_ground_range: float = 60.0, max_pitch: float = np.deg2rad(80.0)
                ) -> tuple[float, float]:
    """The ground-visible range [a, b] of alpha (Eq. r): from the pitch at which the optical axis meets
    the ground ``max_ground_range`` ahead (the lower image half then shows ground, not only sky) to
    ``max_pitch`` (just short of a straight-down view)."""
    lower = float(np.arctan2(max(t, 0.1), max_ground_range))
    return min(lower, float(max_pitch)), float(max_pitch)


def bev_rig(ground: np.ndarray, height_m: float = 40.0, width: int = 640, image_height: int = 480,
            fx: float = DEFAULT_FOCAL, fy: float = DEFAULT_FOCAL) -> PinholeCamera:
    """Ablation: one bird's-eye camera ``height_m`` above the platform, looking straight down, image
    up = the motion direction."""
    pose = camera_in_ground(np.array([0.0, 0.0, height_m]), 0.0, np.pi / 2.0)
    return PinholeCamera(intrinsics(width, image_height, fx, fy), ground @ pose, width, image_height)


def origin_view_rig(sensor_in_base: np.ndarray | None = None, ground: np.ndarray | None = None,
                    width: int = 640, height: int = 480, fx: float = DEFAULT_FOCAL,
                    fy: float = DEFAULT_FOCAL) -> PinholeCamera:
    """Ablation: a real-camera-like view at the sensor origin looking forward along the motion
    direction, level with the ground."""
    position = np.zeros(3) if sensor_in_base is None else np.asarray(sensor_in_base, dtype=np.float64)[:3, 3]
    ground = np.eye(4) if ground is None else ground
    local = np.linalg.inv(ground) @ np.append(position, 1.0)
    pose = ground @ camera_in_ground(local[:3], 0.0, 0.0)
    return PinholeCamera(intrinsics(width, height, fx, fy), pose, width, height)


def axes_meeting_point(cameras: list[PinholeCamera]) -> tuple[np.ndarray, float]:
    """Least-squares point closest to all optical axes and the largest distance of an axis to it."""
    eye = np.eye(3)
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for cam in cameras:
        d = cam.pose[:3, 2]
        proj = eye - np.outer(d, d)
        a += proj
        b += proj @ cam.pose[:3, 3]
    point = np.linalg.solve(a, b)
    worst = max(np.linalg.norm((eye - np.outer(c.pose[:3, 2], c.pose[:3, 2])) @ (point - c.pose[:3, 3]))
                for c in cameras)
    return point, float(worst)


RIG_MODES = ("pseudo", "bev", "origin")


def cameras_for_mode(mode: str, rig: PseudoCameraRig, ground: np.ndarray, t: float, alpha: float,
                     sensor_in_base: np.ndarray | None = None, bev_height_m: float = 40.0
                     ) -> list[PinholeCamera]:
    """Cameras of the selected view (a node parameter): ``pseudo`` = the optimised co-visible rig,
    ``bev`` / ``origin`` = the single-camera ablation views of the paper's Table "ablation"."""
    g = rig.geometry
    if mode == "pseudo":
        return rig.cameras(ground, t, alpha)
    if mode == "bev":
        return [bev_rig(ground, bev_height_m, g.width, g.height, g.fx, g.fy)]
    if mode == "origin":
        return [origin_view_rig(sensor_in_base, ground, g.width, g.height, g.fx, g.fy)]
    raise ValueError(f"unknown rig mode {mode!r}; expected one of {RIG_MODES}")
