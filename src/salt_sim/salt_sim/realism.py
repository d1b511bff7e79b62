"""Sensor imperfections of a real spinning LiDAR, for the ``urban_real`` scenario.

The easy scenarios use the ideal sensor of ``simulate.py`` (one intensity law for every
beam). A real HDL-64E / VLP is calibrated per laser only approximately: the same surface
reads brighter on one beam than on its neighbour, each laser has a small range bias, and a
few percent of the returns come back with intensity 0 (weak or saturated echoes). A
``SensorRealism`` attached to a ``Scene`` adds these effects; the per-beam figures are drawn
once per (scene seed, sensor name), so they stay the same over the whole sequence.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from salt_sim.sensors import FiringPattern, LidarModel

# Lasers of the non-repetitive sensors (sensors.firing_pattern: point k fires on laser k % lasers).
_LIVOX_LASERS = {"mid360": 4, "hap": 6}


@dataclass
class SensorRealism:
    gain_sigma: float = 0.22       # log-normal spread of the per-beam intensity gain
    offset_sigma: float = 8.0       # per-beam intensity offset, 0..255 units (1 sigma)
    range_bias_sigma: float = 0.01  # per-beam range bias, m (1 sigma)
    zero_fraction: float = 0.015    # returns that report intensity 0 whatever their strength
    floor: float = 6.0              # weaker returns report 0 (dark asphalt, cars: many zeros, as in KITTI)
    incidence_floor: float = 0.5    # rough surfaces: cos(incidence) counts from this floor up
    _cache: dict = field(default_factory=dict, repr=False)

    def beams(self, model: LidarModel, pattern: FiringPattern, index: np.ndarray) -> tuple[np.ndarray, int]:
        """(beam of each returned ray, number of beams) for rays ``index`` of ``pattern``."""
        if pattern.ring is not None:
            return pattern.ring[index].astype(np.intp), len(model.elevations_deg)
        lasers = _LIVOX_LASERS.get(model.model, 1)
        return (np.asarray(index) % lasers).astype(np.intp), lasers

    def calibration(self, seed: int, sensor_name: str, n_beams: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gain, offset, range bias) per beam; fixed for a (seed, sensor)."""
        key = (int(seed), sensor_name, n_beams)
        cached = self._cache.get(key)
        if cached is None:
            rng = np.random.default_rng([int(seed), zlib.crc32(sensor_name.encode()), 4242])
            gain = np.exp(rng.normal(0.0, self.gain_sigma, n_beams))
            offset = rng.normal(0.0, self.offset_sigma, n_beams)
            bias = rng.normal(0.0, self.range_bias_sigma, n_beams)
            cached = self._cache[key] = (gain, offset, bias)
        return cached

    def incidence(self, cos_incidence: np.ndarray) -> np.ndarray:
        """Effective cos(incidence) of rough real surfaces (less falloff at grazing angles)."""
        return self.incidence_floor + (1.0 - self.incidence_floor) * cos_incidence

    def range_bias(self, seed: int, sensor_name: str, beams: np.ndarray, n_beams: int) -> np.ndarray:
        return self.calibration(seed, sensor_name, n_beams)[2][beams]

    def intensity(self, value: np.ndarray, seed: int, sensor_name: str, beams: np.ndarray, n_beams: int,
                  rng: np.random.Generator) -> np.ndarray:
        """Intensity 0..255 after the per-beam gain and offset and the zero returns."""
        gain, offset, _ = self.calibration(seed, sensor_name, n_beams)
        out = value.astype(np.float64) * gain[beams] + offset[beams]
        out[(out < self.floor) | (rng.random(out.shape[0]) < self.zero_fraction)] = 0.0
        return np.clip(np.rint(out), 0, 255).astype(np.float32)
