"""Ground / object split of one scan with Patchwork++ (pure core, no ROS)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pypatchworkpp


@dataclass
class GroundSplitConfig:
    sensor_height_m: float = 1.73  # height of the base frame origin above the ground
    min_range_m: float = 0.5
    max_range_m: float = 80.0


def split_ground(xyz: np.ndarray, config: GroundSplitConfig) -> np.ndarray:
    """Boolean mask (N,), True for ground points. ``xyz`` is (N, 3) in a z-up frame."""
    mask = np.zeros(len(xyz), dtype=bool)
    if len(xyz) < 10:
        return mask
    params = pypatchworkpp.Parameters()
    params.sensor_height = config.sensor_height_m
    params.min_range = config.min_range_m
    params.max_range = config.max_range_m
    params.enable_RNR = False  # xyz-only input: reflected-noise removal needs real intensities
    params.verbose = False
    estimator = pypatchworkpp.patchworkpp(params)
    estimator.estimateGround(np.ascontiguousarray(xyz, dtype=np.float64))
    mask[np.asarray(estimator.getGroundIndices(), dtype=np.int64)] = True
    return mask
