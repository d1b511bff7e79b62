"""Rotation prior from an IMU's gyroscope for the registration (pure core).

KISS-ICP predicts the next pose with a constant-velocity model. In a sharp turn or a sudden
change of yaw rate that guess is off by the change of rotation; the gyroscope measures the
rotation between two sweeps directly. The integrated rotation replaces the rotation part of the
prediction (the translation stays the constant-velocity one), which also improves the deskewing
done with it.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.spatial.transform import Rotation


class GyroIntegrator:
    """Keeps recent angular-velocity samples (rad/s, in the base frame) and integrates them.

    Samples are held piecewise constant from their stamp to the next one. An interval is only
    integrated when samples cover it without a gap longer than ``max_gap_s``; otherwise the
    caller gets None and keeps the constant-velocity prediction (an IMU that lags or stops must
    not bend the registration)."""

    def __init__(self, max_gap_s: float = 0.05, keep_s: float = 5.0,
                 imu_to_base: np.ndarray | None = None):
        self.max_gap_ns = int(max_gap_s * 1e9)
        self.keep_ns = int(keep_s * 1e9)
        self.imu_to_base = np.eye(3) if imu_to_base is None else np.asarray(imu_to_base, dtype=np.float64)
        self._stamps: deque[int] = deque()
        self._rates: deque[np.ndarray] = deque()
        self.samples = 0
        self.rejected = 0  # non-finite or out-of-order samples

    def add(self, stamp_ns: int, angular_velocity: np.ndarray) -> bool:
        rate = np.asarray(angular_velocity, dtype=np.float64)
        if not np.isfinite(rate).all() or (self._stamps and stamp_ns <= self._stamps[-1]):
            self.rejected += 1
            return False
        self._stamps.append(int(stamp_ns))
        self._rates.append(self.imu_to_base @ rate)
        self.samples += 1
        while self._stamps and self._stamps[0] < stamp_ns - self.keep_ns:
            self._stamps.popleft()
            self._rates.popleft()
        return True

    def covers(self, end_ns: int) -> bool:
        """Whether samples have arrived up to ``end_ns`` (within the allowed gap)."""
        return bool(self._stamps) and self._stamps[-1] >= end_ns - self.max_gap_ns

    def complete_until(self, end_ns: int) -> bool:
        """Whether a sample at or after ``end_ns`` has arrived: every sample that can enter the
        integral up to ``end_ns`` is then known (samples arrive in order), so the rotation no longer
        depends on when the caller asks — replays give the same poses every time."""
        return bool(self._stamps) and self._stamps[-1] >= end_ns

    def rotation_between(self, start_ns: int, end_ns: int) -> np.ndarray | None:
        """Rotation of the base frame from ``start_ns`` to ``end_ns`` (3x3, R_start^T R_end), or None."""
        if end_ns <= start_ns or not self._stamps:
            return None
        stamps = np.fromiter(self._stamps, dtype=np.int64, count=len(self._stamps))
        if stamps[0] > start_ns or not self.covers(end_ns):
            return None  # the interval is not covered (yet)
        first = max(int(np.searchsorted(stamps, start_ns, side="right")) - 1, 0)
        last = int(np.searchsorted(stamps, end_ns, side="left"))
        # Piece k runs from max(stamp_k, start) to min(stamp_{k+1}, end) with the rate of sample k.
        edges = np.concatenate([[start_ns], stamps[first + 1:last], [end_ns]]).astype(np.int64)
        if np.diff(edges).max() > self.max_gap_ns:
            return None
        rates = np.stack([self._rates[k] for k in range(first, first + len(edges) - 1)])
        steps = rates * (np.diff(edges)[:, None] * 1e-9)
        rotation = np.eye(3)
        for step in Rotation.from_rotvec(steps).as_matrix():  # a handful of samples per sweep
            rotation = rotation @ step
        return rotation
