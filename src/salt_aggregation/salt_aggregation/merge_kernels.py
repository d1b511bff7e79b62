"""Compiled per-point passes of the odometry stage (pure core, numba).

A 126k-point frame went through ~12 numpy passes in the merge (strided field reads, the structured-array
writes, the intensity clip and NaN fill) and four in each deskew; these kernels do each in one pass with
the same float32 arithmetic, in the same order (the extrinsic transform stays a BLAS product: its
rounding is the one the labels were measured with)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def any_non_finite(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> bool:
    for i in range(x.shape[0]):  # noqa: SIM110 (numba compiles no generator expressions)
        if not (np.isfinite(x[i]) and np.isfinite(y[i]) and np.isfinite(z[i])):
            return True
    return False


@njit(cache=True, nogil=True)
def merge_dense(x: np.ndarray, y: np.ndarray, z: np.ndarray, intensity: np.ndarray, scale: np.float32,
                out_x: np.ndarray, out_y: np.ndarray, out_z: np.ndarray, out_intensity: np.ndarray,
                xyz: np.ndarray) -> None:
    """Base-frame coordinates into the merged cloud's fields and the (N, 3) array the registration
    takes; intensity / scale clipped to [0, 1] (NaN -> 0), as IntensityNormaliser.normalise does.
    Every coordinate must be finite."""
    for i in range(x.shape[0]):
        px, py, pz = np.float32(x[i]), np.float32(y[i]), np.float32(z[i])
        out_x[i] = px
        out_y[i] = py
        out_z[i] = pz
        xyz[i, 0] = px
        xyz[i, 1] = py
        xyz[i, 2] = pz
        value = np.float32(intensity[i]) / scale
        if value != value or value < 0.0:
            value = np.float32(0.0)
        elif value > 1.0:
            value = np.float32(1.0)
        out_intensity[i] = value


@njit(cache=True, nogil=True)
def deskew_into(xyz: np.ndarray, offset: np.ndarray, cos: np.ndarray, sin: np.ndarray, axis: np.ndarray,
                translation: np.ndarray, out: np.ndarray) -> None:
    """Rodrigues' rotation of each point by its own angle about one axis, plus offset * translation:
    odometry.deskew_points' float32 expression term by term (cos / sin come from numpy, whose float32
    sin and cos this must match)."""
    one = np.float32(1.0)
    a0, a1, a2 = axis[0], axis[1], axis[2]
    t0, t1, t2 = translation[0], translation[1], translation[2]
    for i in range(xyz.shape[0]):
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        c, s, o = cos[i], sin[i], offset[i]
        along = (x * a0 + y * a1 + z * a2) * (one - c)
        out[i, 0] = x * c + (a1 * z - a2 * y) * s + along * a0 + o * t0
        out[i, 1] = y * c + (a2 * x - a0 * z) * s + along * a1 + o * t1
        out[i, 2] = z * c + (a0 * y - a1 * x) * s + along * a2 + o * t2


@njit(cache=True, nogil=True)
def shift_into(xyz: np.ndarray, offset: np.ndarray, translation: np.ndarray, out: np.ndarray) -> None:
    """The deskew of a motion without rotation: points + offset * translation."""
    for i in range(xyz.shape[0]):
        o = offset[i]
        out[i, 0] = xyz[i, 0] + o * translation[0]
        out[i, 1] = xyz[i, 1] + o * translation[1]
        out[i, 2] = xyz[i, 2] + o * translation[2]


@njit(cache=True, nogil=True)
def first_point_per_cell(xyz: np.ndarray, cell_m: float, min_range_m: float, max_range_m: float) -> np.ndarray:
    """Indices (ascending) of the first point of each occupied cube of side ``cell_m`` among the points whose
    range is within [min_range_m, max_range_m]: KISS-ICP's range filter and voxel down-sampling, in one pass
    over an open-addressing table of the cells (21 bits a side: +-1,000 km at 1 m)."""
    n = xyz.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    size, bits = 1, 0
    while size < 2 * n:
        size, bits = size * 2, bits + 1
    shift = np.uint64(64 - bits)
    keys = np.full(size, -1, np.int64)
    keep = np.zeros(n, np.bool_)
    low, high = min_range_m * min_range_m, max_range_m * max_range_m
    inverse = 1.0 / cell_m
    offset = 1 << 20
    for i in range(n):
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        squared = x * x + y * y + z * z
        if not (low <= squared <= high):  # also drops NaN
            continue
        key = (((np.int64(np.floor(x * inverse)) + offset) << 42) | ((np.int64(np.floor(y * inverse)) + offset) << 21)
               | (np.int64(np.floor(z * inverse)) + offset))
        slot = np.int64((np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)) >> shift)  # Fibonacci hashing: high bits
        while keys[slot] != -1 and keys[slot] != key:
            slot = (slot + 1) & (size - 1)
        if keys[slot] == -1:
            keys[slot] = key
            keep[i] = True
    return np.flatnonzero(keep)
