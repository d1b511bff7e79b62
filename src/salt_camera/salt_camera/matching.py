"""Which camera image goes with a LiDAR scan: the nearest stamp within a tolerance."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["match_image"]


def match_image(lidar_stamp_ns: int, image_stamps_ns: Sequence[int] | np.ndarray, tolerance_ns: int) -> int | None:
    """Index of the image stamp nearest to ``lidar_stamp_ns`` if it is within ``tolerance_ns`` (inclusive),
    else None (the scan is then labelled LiDAR-only). Ties go to the earlier image. Stamps need not be
    sorted."""
    stamps = np.asarray(image_stamps_ns, dtype=np.int64).ravel()
    if stamps.size == 0 or tolerance_ns < 0:
        return None
    gaps = np.abs(stamps - np.int64(lidar_stamp_ns))
    best = _nearest(stamps, gaps)
    return best if int(gaps[best]) <= tolerance_ns else None


def _nearest(stamps: np.ndarray, gaps: np.ndarray) -> int:
    candidates = np.flatnonzero(gaps == gaps.min())
    return int(candidates[np.argmin(stamps[candidates])])
