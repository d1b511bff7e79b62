"""Pose estimation with KISS-ICP (pure core)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class OdometryConfig:
    backend: str = "kiss_icp"  # "kiss_icp", or "none" for identity poses (static rigs, debugging)
    max_range_m: float = 100.0
    min_range_m: float = 0.5
    voxel_size_m: float = 1.5  # 0 = KISS-ICP's own choice (max range / 100)
    min_points: int = 100
    deskew: bool = True  # motion compensation from per-point times (used when the cloud has them)
    threads: int = 0  # KISS-ICP's preprocessing and registration threads (0: one per core, its default)
    convergence: float = 1e-4  # KISS-ICP's registration stops when an update is below this (its default)
    max_iterations: int = 500  # ... or after this many iterations (its default)
    points_per_voxel: int = 20  # points KISS-ICP's local map keeps per voxel (its default)
    # > 0: the cloud thinned to one point per cell of this size (m) before KISS-ICP copies it (the live
    # profile: KISS-ICP keeps one point per voxel_size / 2 cell anyway, copying 127k points costs more)
    prevoxel_m: float = 0.0

    @property
    def map_voxel_m(self) -> float:
        """The voxel size KISS-ICP maps with."""
        return self.voxel_size_m if self.voxel_size_m > 0 else self.max_range_m / 100.0


class Odometry:
    """Frame-to-map registration; returns the base frame's pose in the odometry frame."""

    def __init__(self, config: OdometryConfig):
        self.config = config
        self._pipeline = None
        self._last_pose = np.eye(4)
        self._deskew = False
        self.frames_registered = 0
        self.prior_frames = 0  # frames whose prediction used a rotation prior
        if config.backend not in ("kiss_icp", "none"):
            raise ValueError(f"unknown odometry backend {config.backend!r}")

    def _make_pipeline(self, deskew: bool) -> object:
        """KISS-ICP, deskewing only when the clouds carry per-point times (it normalises the
        times by their span, which is 0/0 for a cloud without them)."""
        from kiss_icp.config import load_config
        from kiss_icp.kiss_icp import KissICP

        kiss_config = load_config(None)
        kiss_config.data.max_range = self.config.max_range_m
        kiss_config.data.min_range = self.config.min_range_m
        # Deskewing is done here (deskew_points, vectorised) before KISS-ICP sees the cloud: its
        # own per-point SE(3) exponential costs ~10 ms more per 120k-point frame.
        kiss_config.data.deskew = False
        kiss_config.mapping.voxel_size = self.config.map_voxel_m
        kiss_config.registration.max_num_threads = self.config.threads
        kiss_config.registration.convergence_criterion = self.config.convergence
        kiss_config.registration.max_num_iterations = self.config.max_iterations
        kiss_config.mapping.max_points_per_voxel = self.config.points_per_voxel
        self._deskew = deskew
        return KissICP(config=kiss_config)

    def register(self, xyz: np.ndarray, times_s: np.ndarray | None = None,
                 rotation_prior: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """(pose 4x4, valid). Too few points keep the last pose and report it invalid.

        ``rotation_prior``: the base frame's rotation since the previous frame (3x3, e.g. from the
        gyroscope, imu_prior.GyroIntegrator); it replaces the rotation of KISS-ICP's
        constant-velocity prediction, used both as the initial guess and for the deskewing.

        ``times_s``: per-point time within the sweep; normalised to [0, 1] for KISS-ICP's
        deskewing (a sweep of a moving sensor is bent by the motion: 0.6 m at 6 m/s, 10 Hz)."""
        if self.config.backend == "none":
            return self._last_pose.copy(), True
        if len(xyz) < self.config.min_points:
            return self._last_pose.copy(), False
        stamps = None
        if times_s is not None and len(times_s) == len(xyz):
            t = np.asarray(times_s, dtype=np.float64)
            span = float(t.max() - t.min())
            if span > 0:
                stamps = (t - t.min()) / span
        if self._pipeline is None:  # the first cloud decides whether the stream has times
            self._pipeline = self._make_pipeline(self.config.deskew and stamps is not None)
        if stamps is None:
            # Without times the frame cannot be deskewed; a constant mid-sweep time makes
            # KISS-ICP's correction zero instead of dividing by a zero span.
            stamps = np.full(len(xyz), 0.5)
            stamps[0], stamps[-1] = 0.0, 1.0
        full_stamps = stamps
        if self.config.prevoxel_m > 0:
            from salt_aggregation.merge_kernels import first_point_per_cell

            keep = first_point_per_cell(np.ascontiguousarray(xyz, dtype=np.float32).reshape(-1, 3),
                                        self.config.prevoxel_m, self.config.min_range_m, self.config.max_range_m)
            if len(keep) >= self.config.min_points:
                xyz, stamps = xyz[keep], stamps[keep]
        if rotation_prior is not None and self.frames_registered:
            prediction = np.array(self._pipeline.last_delta, dtype=np.float64)
            prediction[:3, :3] = rotation_prior
            self._pipeline.last_delta = prediction  # KISS-ICP's guess is last_pose @ last_delta
            self.prior_frames += 1
        if self._deskew:  # with the last frame's motion, as KISS-ICP's constant-velocity model does
            points = deskew_points(xyz, stamps, np.asarray(self._pipeline.last_delta), out_dtype=np.float64)
        else:
            points = np.asarray(xyz, dtype=np.float64)
        self._pipeline.register_frame(points, stamps)
        self._last_pose = np.asarray(self._pipeline.last_pose, dtype=np.float64).copy()
        self.frames_registered += 1
        self.last_sweep_fraction = full_stamps if self._deskew else None
        return self._last_pose.copy(), True

    def deskewed(self, xyz: np.ndarray) -> np.ndarray:
        """The last registered cloud moved to mid-sweep (unchanged when the stream has no times)."""
        if self._pipeline is None or getattr(self, "last_sweep_fraction", None) is None:
            return xyz
        return deskew_points(xyz, self.last_sweep_fraction, np.asarray(self._pipeline.last_delta))


def deskew_points(xyz: np.ndarray, sweep_fraction: np.ndarray, delta: np.ndarray,
                  out_dtype: type = np.float32) -> np.ndarray:
    """Move each point of a sweep to where it was at mid-sweep, the instant KISS-ICP's pose
    stands for, given the motion ``delta`` (4x4) over one frame: a point taken at fraction s
    of the sweep is moved by (s - 0.5) of that motion (rotation by the scaled rotation vector,
    translation scaled linearly). So the published cloud and its pose agree and superframes
    accumulate without the smear.

    The rotation axis is the same for every point, only the angle changes, so Rodrigues'
    formula runs in float32 in one compiled pass (merge_kernels.deskew_into); ``out_dtype``
    float64 hands KISS-ICP its input without another copy."""
    from scipy.spatial.transform import Rotation

    from salt_aggregation.merge_kernels import deskew_into, shift_into

    points = np.ascontiguousarray(xyz, dtype=np.float32).reshape(-1, 3)
    offset = np.asarray(sweep_fraction, dtype=np.float32) - np.float32(0.5)
    translation = np.ascontiguousarray(delta[:3, 3], dtype=np.float32)
    out = np.empty(points.shape, dtype=out_dtype)
    rotvec = Rotation.from_matrix(delta[:3, :3]).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        shift_into(points, offset, translation, out)
        return out
    axis = (rotvec / angle).astype(np.float32)
    theta = offset * np.float32(angle)
    deskew_into(points, offset, np.cos(theta), np.sin(theta), axis, translation, out)
    return out
