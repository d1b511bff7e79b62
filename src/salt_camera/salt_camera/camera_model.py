"""A calibrated camera as sensor_msgs/CameraInfo describes it, and the vectorised projection of points.

Conventions (as in CameraInfo): points are in the camera's optical frame (x right, y down, z forward);
``K`` and ``D`` map them to the pixels of the *raw* (distorted) image, ``R`` and ``P`` are the
rectification of a stereo pair. An image that is already rectified (KITTI's image_2, RELLIS-3D's
undistorted frames) has ``D = 0`` and ``K = P[:, :3]``; the translation column of ``P`` (the stereo
baseline) is folded into the LiDAR -> camera transform by :meth:`CameraModel.from_kitti_calib`.

Distortion models: ``plumb_bob`` (k1 k2 p1 p2 k3) and ``rational_polynomial`` (k1 k2 p1 p2 k3 k4 k5 k6),
OpenCV's formulas; ``equidistant`` (k1 k2 k3 k4), OpenCV's fisheye model; ``""`` or ``none``: none.
Points whose undistorted image coordinates lie far outside the image are rejected before the
polynomial is applied, so that a point outside the field of view cannot fold back into the image.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

__all__ = ["DISTORTION_MODELS", "CameraModel"]

DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant", "")
_NO_DISTORTION = ("", "none")


def _matrix(values: Any, shape: tuple[int, int], default: np.ndarray) -> np.ndarray:
    array = np.asarray(values if values is not None else [], dtype=np.float64).ravel()
    if array.size == 0 or not np.any(array):
        return default.copy()
    if array.size != shape[0] * shape[1]:
        raise ValueError(f"expected {shape[0] * shape[1]} values, got {array.size}")
    return array.reshape(shape)


@dataclass
class CameraModel:
    """Intrinsics of one camera (the fields of sensor_msgs/CameraInfo, numpy-typed)."""

    width: int
    height: int
    K: np.ndarray  # 3x3
    D: np.ndarray = field(default_factory=lambda: np.zeros(0))
    distortion_model: str = ""
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    P: np.ndarray | None = None  # 3x4; None: [K | 0]
    #: smallest depth (m) in front of the camera that projects
    min_depth_m: float = 0.1
    #: how far outside the image (share of the image size) an undistorted point may lie and still be
    #: passed through the distortion polynomial (beyond, the polynomial may fold it back into the image)
    fov_margin: float = 0.25

    def __post_init__(self) -> None:
        self.width, self.height = int(self.width), int(self.height)
        self.K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        self.D = np.asarray(self.D, dtype=np.float64).ravel()
        self.R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        self.P = np.hstack([self.K, np.zeros((3, 1))]) if self.P is None else \
            np.asarray(self.P, dtype=np.float64).reshape(3, 4)
        model = (self.distortion_model or "").strip().lower()
        model = "" if model in _NO_DISTORTION else model
        if model not in DISTORTION_MODELS:
            raise ValueError(f"distortion_model {self.distortion_model!r}: not one of {DISTORTION_MODELS}")
        self.distortion_model = model
        # all-zero coefficients: the pinhole path (the same pixels, faster)
        self._distorted = bool(model) and bool(np.any(self.D))
        # no distortion, and R / P say more than K: project as a rectified image (P · [R · X; 1])
        self._rectified = not (np.allclose(self.R, np.eye(3)) and np.allclose(self.P[:, :3], self.K)
                               and np.allclose(self.P[:, 3], 0.0))
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size {self.width}x{self.height} must be positive")
        self._normalised_bounds: tuple[float, float, float, float] | None = None

    def same_as(self, other: CameraModel) -> bool:
        """The same intrinsics (size, K, D, model, R, P)."""
        return (self.width, self.height, self.distortion_model) == (other.width, other.height, other.distortion_model) \
            and all(np.array_equal(a, b) for a, b in ((self.K, other.K), (self.D, other.D), (self.R, other.R),
                                                      (self.P, other.P)))

    # ---- construction ----
    @classmethod
    def from_camera_info(cls, msg: Any) -> CameraModel:
        """From a sensor_msgs/CameraInfo (rclpy or rosbags message: fields width, height, k, d,
        distortion_model, r, p)."""
        k = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
        return cls(width=int(msg.width), height=int(msg.height), K=k,
                   D=np.asarray(msg.d, dtype=np.float64), distortion_model=str(msg.distortion_model or ""),
                   R=_matrix(msg.r, (3, 3), np.eye(3)),
                   P=_matrix(msg.p, (3, 4), np.hstack([k, np.zeros((3, 1))])))

    @classmethod
    def from_kitti_calib(cls, path: str | Path, camera: str = "P2", image_size: tuple[int, int] | None = None,
                         ) -> tuple[CameraModel, np.ndarray]:
        """(model, 4x4 LiDAR -> camera transform) from a KITTI object calib file (P0..P3, R0_rect,
        Tr_velo_to_cam). The model is the rectified camera ``camera`` (K = P[:, :3], no distortion);
        the transform is ``[I | K^-1 P[:, 3]] · R0_rect · Tr_velo_to_cam``, so that
        ``K · T · [x y z 1]`` equals KITTI's ``P · R0_rect · Tr_velo_to_cam · [x y z 1]``.
        ``image_size`` (width, height): the image's size; default read from ``../image_2/<name>.png``
        next to the calib folder when it exists, else KITTI's 1242x375."""
        path = Path(path)
        values: dict[str, np.ndarray] = {}
        for line in path.read_text().splitlines():
            if ":" not in line:
                continue
            key, _, rest = line.partition(":")
            numbers = rest.split()
            if numbers:
                values[key.strip()] = np.array([float(v) for v in numbers])
        if camera not in values:
            raise ValueError(f"{path}: no {camera} line")
        P = values[camera].reshape(3, 4)
        R0 = values.get("R0_rect", np.eye(3).ravel()).reshape(3, 3)
        tr = values.get("Tr_velo_to_cam", values.get("Tr_velo_cam"))
        if tr is None:
            raise ValueError(f"{path}: no Tr_velo_to_cam line")
        K = P[:, :3].copy()
        T = np.eye(4)
        T[:3, :4] = tr.reshape(3, 4)
        rect = np.eye(4)
        rect[:3, :3] = R0
        shift = np.eye(4)
        shift[:3, 3] = np.linalg.solve(K, P[:, 3])
        if image_size is None:
            image_size = (1242, 375)
            image = path.parent.parent / "image_2" / f"{path.stem}.png"
            if image.is_file():
                header = cv2.imread(str(image), cv2.IMREAD_UNCHANGED)
                if header is not None:
                    image_size = (header.shape[1], header.shape[0])
        model = cls(width=image_size[0], height=image_size[1], K=K, R=np.eye(3), P=np.hstack([K, np.zeros((3, 1))]))
        return model, shift @ rect @ T

    # ---- projection ----
    def _bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the normalised, undistorted coordinates that may be distorted:
        the undistorted image border, widened by ``fov_margin``."""
        if self._normalised_bounds is None:
            w, h = self.width, self.height
            u = np.concatenate([np.linspace(0, w - 1, 33), np.full(33, w - 1.0), np.linspace(0, w - 1, 33),
                                np.zeros(33)])
            v = np.concatenate([np.zeros(33), np.linspace(0, h - 1, 33), np.full(33, h - 1.0),
                                np.linspace(0, h - 1, 33)])
            xy = self.undistort_pixels(np.stack([u, v], axis=1))
            x_min, x_max = float(xy[:, 0].min()), float(xy[:, 0].max())
            y_min, y_max = float(xy[:, 1].min()), float(xy[:, 1].max())
            mx, my = self.fov_margin * (x_max - x_min), self.fov_margin * (y_max - y_min)
            self._normalised_bounds = (x_min - mx, x_max + mx, y_min - my, y_max + my)
        return self._normalised_bounds

    def distort_normalised(self, xy: np.ndarray) -> np.ndarray:
        """Normalised undistorted (x/z, y/z) -> normalised distorted coordinates (before K)."""
        xy = np.asarray(xy, dtype=np.float64)
        x, y = xy[:, 0], xy[:, 1]
        d = np.zeros(8)
        d[:min(8, self.D.size)] = self.D[:8]
        if self.distortion_model in ("plumb_bob", "rational_polynomial"):
            k1, k2, p1, p2, k3, k4, k5, k6 = d
            r2 = x * x + y * y
            radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            return np.stack([xd, yd], axis=1)
        if self.distortion_model == "equidistant":
            k1, k2, k3, k4 = d[:4]
            r = np.hypot(x, y)
            theta = np.arctan(r)
            t2 = theta * theta
            theta_d = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(r > 1e-12, theta_d / np.maximum(r, 1e-12), 1.0)
            return xy * scale[:, None]
        return xy.copy()

    def undistort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Pixels of the raw image -> normalised undistorted coordinates (x/z, y/z) (OpenCV's iterative
        inverse)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if self.distortion_model == "equidistant":
            d = np.zeros(4)
            d[:min(4, self.D.size)] = self.D[:4]
            return cv2.fisheye.undistortPoints(uv, self.K, d).reshape(-1, 2)
        if self.distortion_model in ("plumb_bob", "rational_polynomial"):
            criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
            return cv2.undistortPoints(uv, self.K, self.D, None, None, None, criteria).reshape(-1, 2)
        k_inv = np.linalg.inv(self.K)
        homogeneous = np.concatenate([uv.reshape(-1, 2), np.ones((uv.shape[0], 1))], axis=1) @ k_inv.T
        return homogeneous[:, :2] / homogeneous[:, 2:3]

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(uv (N, 2) float64 pixel coordinates of the raw image, in_front_and_inside (N,) bool) of points
        (N, 3) in the camera's optical frame. uv is NaN where the point is behind the camera."""
        pts = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        if not self._distorted and self._rectified:
            return self._project_rectified(pts)
        z = pts[:, 2]
        front = z > self.min_depth_m
        with np.errstate(invalid="ignore", divide="ignore"):
            xy = pts[:, :2] / np.where(front, z, np.nan)[:, None]
        if self._distorted:
            x_min, x_max, y_min, y_max = self._bounds()
            front &= (xy[:, 0] >= x_min) & (xy[:, 0] <= x_max) & (xy[:, 1] >= y_min) & (xy[:, 1] <= y_max)
            xy = self.distort_normalised(np.where(front[:, None], xy, np.nan))
        K = self.K
        u = K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2]
        v = K[1, 1] * xy[:, 1] + K[1, 2]
        uv = np.stack([u, v], axis=1)
        inside = front & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        return uv, inside

    def _project_rectified(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """An image without distortion whose CameraInfo has a rectification R or a projection P other than
        [K | 0] (a rectified image, e.g. KITTI's P2 with R0_rect): pixel ~ P · [R · X; 1], as the ROS
        CameraInfo defines for rectified images."""
        homogeneous = (pts @ self.R.T) @ self.P[:, :3].T + self.P[:, 3]
        w = homogeneous[:, 2]
        front = (pts @ self.R.T)[:, 2] > self.min_depth_m
        with np.errstate(invalid="ignore", divide="ignore"):
            uv = homogeneous[:, :2] / np.where(front & (w > 0), w, np.nan)[:, None]
        u, v = uv[:, 0], uv[:, 1]
        inside = front & (w > 0) & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        return uv, inside
