"""Ground / object (/ ceiling) split of one scan with Patchwork++ (pure core, no ROS).

``split_ground`` gives the ground mask; ``classify_ground`` also takes the ceiling out in
indoor mode, as the SALT code does: the object points are mirrored in z and split again,
so the ceiling becomes the "ground" of the mirrored cloud.

A Patchwork++ estimator adapts its elevation / flatness thresholds (and its sensor height)
to the scans it has seen. By default every scan starts from the configured thresholds
(a fresh estimator per scan: 0.04 ms, from Parameters built once per config): measured,
carrying the thresholds over never helped and sometimes hurt (simulated indoor 16-beam
floor recall 0.83 instead of 0.99, ceiling 0.93 instead of 0.97; synthetic streets 0.96
instead of 1.0; urban unchanged). ``adaptive=True`` keeps one estimator for the stream.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from dataclasses import astuple, dataclass, field, replace

import numpy as np
import pypatchworkpp

from salt_common.config import check_knobs, knob
from salt_common.wire import POINT_CEILING, POINT_GROUND, POINT_OBJECT  # the `ground` field's values


@dataclass(frozen=True)
class PatchworkPreset:
    """Patchwork++'s patch settings for one class of sensor (not parameters: ``beams`` picks them).
    The defaults are Patchwork++'s own, tuned for a 64-beam HDL-64E."""

    max_range_m: float = 80.0
    num_min_pts: int = 10  # fewest points a patch needs to be fitted
    th_dist_m: float = 0.125  # largest distance of a ground point to its patch plane
    th_seeds_m: float = 0.125  # seed selection threshold above the lowest points of a patch
    uprightness_thr: float = 0.707  # cos of the steepest patch normal still counted as ground
    num_rings_each_zone: tuple[int, ...] = (2, 4, 4, 4)
    num_sectors_each_zone: tuple[int, ...] = (16, 32, 54, 32)


# Sparse sensors put few points in each concentric-zone patch: fewer, larger patches and a lower point
# minimum keep the patches fittable, a larger distance threshold copes with the larger ring spacing,
# and the useful range is shorter. Key: the most beams a preset is for.
PRESETS: dict[int, PatchworkPreset] = {
    16: PatchworkPreset(max_range_m=50.0, num_min_pts=5, th_dist_m=0.15, th_seeds_m=0.2,
                        num_rings_each_zone=(2, 3, 3, 3), num_sectors_each_zone=(8, 16, 27, 16)),
    32: PatchworkPreset(max_range_m=70.0, num_min_pts=7, num_sectors_each_zone=(12, 24, 40, 24)),
}


def patchwork_preset(beams: int, max_range_m: float = 0.0) -> PatchworkPreset:
    """The one place presets are applied: the preset of a sensor with ``beams`` vertical channels
    (<= 16, <= 32, else Patchwork++'s own), its range replaced by ``max_range_m`` when > 0."""
    preset = next((PRESETS[most] for most in sorted(PRESETS) if beams <= most), PatchworkPreset())
    return replace(preset, max_range_m=float(max_range_m)) if max_range_m > 0.0 else preset


@dataclass
class GroundSplitConfig:
    """The ground split's parameters (the ``ground_split`` node declares every knob); ``beams`` picks
    the Patchwork++ patch settings (``patchwork_preset``)."""

    beams: int = knob(64, "vertical channels of the (primary) LiDAR; picks Patchwork++ presets "
                      "(<= 16: fewer, larger patches)", min_value=1, max_value=512)
    sensor_height_m: float = knob(0.0, "height of the base frame origin above the ground, m (0: base frame "
                                  "on the ground, as in the simulator; 1.73 for KITTI's Velodyne frame)",
                                  min_value=-10.0, max_value=10.0)
    min_range_m: float = knob(0.5, "points nearer than this (xy, m) are never ground", min_value=0.0, max_value=100.0)
    max_range_m: float = knob(0.0, "points farther than this (xy, m) are never ground; 0 = preset "
                              "(80 m for 64 beams, 70 m for 32, 50 m for 16)", min_value=0.0, max_value=1000.0)
    indoor: bool = knob(False, "also split off the ceiling (ground = 2)")
    ceiling_height_m: float = knob(2.8, "height of the ceiling above the base frame origin, m (indoor)",
                                   min_value=0.1, max_value=20.0)
    # the floor (and ceiling) is one flat level: points farther than this from the median height of
    # their set go back to objects (low furniture, wall feet that sparse sensors let into tilted patches)
    flat_band_m: float = knob(0.1, "indoor only: floor and ceiling points farther than this from their "
                              "median height go back to objects (furniture, wall feet); 0 = off",
                              min_value=0.0, max_value=5.0)
    # flat tops of cars and walls that far patches let through (Patchwork++ checks elevation near the
    # sensor only) go back to objects; slopes and kerbs stay ground
    local_band_m: float = knob(0.5, "ground points more than this above the lowest ground point of their "
                               "4 m square go back to objects (car roofs, wall tops in far patches); 0 = off",
                               min_value=0.0, max_value=10.0)
    adaptive: bool = knob(False, "keep one Patchwork++ estimator for the stream (its adapted thresholds "
                          "carry over); false: every scan starts from the configured thresholds")
    # internal, not parameters:
    # Patchwork++ needs its origin well above the ground (seed selection and elevation thresholds are
    # relative to the sensor height): a cloud whose origin is lower (base frame on the ground) is
    # shifted down so the origin sits this high for the fit.
    min_origin_height_m: float = 1.0
    local_cell_m: float = 4.0  # the square of local_band_m
    vertical_plane_fitting: bool = True  # Patchwork++'s region-wise vertical plane fitting (RVPF)
    extra: dict[str, float] = field(default_factory=dict)  # any other Parameters() attribute; keep last

    @property
    def preset(self) -> PatchworkPreset:
        return patchwork_preset(self.beams, self.max_range_m)

    def validate(self) -> None:
        """Raise ValueError naming the first bad setting."""
        check_knobs(self)
        checks = [
            ("max_range_m", self.preset.max_range_m > self.min_range_m, "must be > min_range_m"),
            ("min_origin_height_m", 0.1 <= self.min_origin_height_m <= 10.0, "must be in [0.1, 10] m"),
            ("local_cell_m", 0.5 <= self.local_cell_m <= 100.0, "must be in [0.5, 100] m"),
        ]
        for name, ok, reason in checks:
            if not ok:
                raise ValueError(f"{name}={getattr(self, name)!r}: {reason}")


def _parameters(config: GroundSplitConfig, sensor_height_m: float) -> pypatchworkpp.Parameters:
    preset = config.preset
    params = pypatchworkpp.Parameters()
    params.sensor_height = float(sensor_height_m)
    params.min_range = float(config.min_range_m)
    params.max_range = float(preset.max_range_m)
    params.num_min_pts = int(preset.num_min_pts)
    params.th_dist = float(preset.th_dist_m)
    params.th_seeds = float(preset.th_seeds_m)
    params.uprightness_thr = float(preset.uprightness_thr)
    params.num_rings_each_zone = [int(v) for v in preset.num_rings_each_zone]
    params.num_sectors_each_zone = [int(v) for v in preset.num_sectors_each_zone]
    params.enable_RVPF = bool(config.vertical_plane_fitting)
    params.enable_RNR = False  # xyz-only input: reflected-noise removal needs raw intensities
    params.intensity_thr = 0.2  # unused without RNR, but the binding leaves it uninitialised
    params.verbose = False
    for name, value in config.extra.items():
        if not hasattr(params, name):
            raise ValueError(f"extra: Patchwork++ has no parameter '{name}'")
        setattr(params, name, value)
    return params


_STDOUT_LOCK = threading.Lock()


def _quietly(factory: Callable[[], pypatchworkpp.patchworkpp]) -> pypatchworkpp.patchworkpp:
    """Build an estimator with fd 1 on /dev/null: its constructor prints a line to stdout."""
    with _STDOUT_LOCK:
        try:
            saved = os.dup(1)
        except OSError:  # no stdout at all: nothing to mute
            return factory()
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
            return factory()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            os.close(devnull)


class GroundSplitter:
    """Patchwork++ ground (and, indoors, ceiling) split for one config."""

    def __init__(self, config: GroundSplitConfig):
        config.validate()
        self.config = config
        # Patchwork++ sees z - shift: the ground (z = -sensor_height) at -fit_height
        ground_height = max(config.sensor_height_m, config.min_origin_height_m)
        self._ground_shift = ground_height - config.sensor_height_m
        self._ground_params = _parameters(config, ground_height)
        self._ceiling_params = None
        if config.indoor:
            # mirrored cloud: the ceiling (z = +ceiling_height) becomes a floor at -ceiling_height
            ceiling_height = max(config.ceiling_height_m, config.min_origin_height_m)
            self._ceiling_shift = ceiling_height - config.ceiling_height_m
            self._ceiling_params = _parameters(config, ceiling_height)
        self._kept: dict[str, pypatchworkpp.patchworkpp] = {}

    def _estimator(self, which: str) -> pypatchworkpp.patchworkpp:
        params = self._ground_params if which == "ground" else self._ceiling_params
        if not self.config.adaptive:
            return _quietly(lambda: pypatchworkpp.patchworkpp(params))
        if which not in self._kept:
            self._kept[which] = _quietly(lambda: pypatchworkpp.patchworkpp(params))
        return self._kept[which]

    @staticmethod
    def _indices(estimator: pypatchworkpp.patchworkpp, xyz: np.ndarray, z_scale: float,
                 z_shift: float) -> np.ndarray:
        points = np.array(xyz, dtype=np.float64, order="C")
        if z_scale != 1.0 or z_shift:
            points[:, 2] *= z_scale
            points[:, 2] -= z_shift
        estimator.estimateGround(points)
        return np.asarray(estimator.getGroundIndices(), dtype=np.int64)

    def ground_mask(self, xyz: np.ndarray) -> np.ndarray:
        mask = np.zeros(len(xyz), dtype=bool)
        if len(xyz) >= 10:
            mask[self._indices(self._estimator("ground"), xyz, 1.0, self._ground_shift)] = True
        return mask

    def classify(self, xyz: np.ndarray) -> np.ndarray:
        """uint8 (N,): POINT_OBJECT 0, POINT_GROUND 1, POINT_CEILING 2 (only when indoor).

        Indoors, the floor lies below and the ceiling above the middle height of the room:
        far-away patches of the other surface (Patchwork++ checks elevation in the near
        zones only) are put back to objects.
        """
        labels = self.ground_mask(xyz).view(np.uint8).copy()
        z = np.asarray(xyz)[:, 2]
        if self.config.indoor:
            middle = (self.config.ceiling_height_m - self.config.sensor_height_m) / 2.0
            labels[(labels == POINT_GROUND) & (z > middle)] = POINT_OBJECT
        self._keep_flat(labels, z, POINT_GROUND)
        self._keep_locally_low(labels, np.asarray(xyz), POINT_GROUND, 1.0)
        if not self.config.indoor:
            return labels
        objects = np.flatnonzero(labels == POINT_OBJECT)
        if len(objects) >= 10:
            ceiling = self._estimator("ceiling")
            found = objects[self._indices(ceiling, np.asarray(xyz)[objects], -1.0, self._ceiling_shift)]
            labels[found[z[found] > middle]] = POINT_CEILING
            self._keep_flat(labels, z, POINT_CEILING)
            self._keep_locally_low(labels, np.asarray(xyz), POINT_CEILING, -1.0)
        return labels

    def _keep_flat(self, labels: np.ndarray, z: np.ndarray, label: int) -> None:
        band = self.config.flat_band_m if self.config.indoor else 0.0  # a flat floor is an indoor fact
        if band <= 0.0:
            return
        members = np.flatnonzero(labels == label)
        if len(members):
            level = np.median(z[members])
            labels[members[np.abs(z[members] - level) > band]] = POINT_OBJECT

    def _keep_locally_low(self, labels: np.ndarray, xyz: np.ndarray, label: int, z_sign: float) -> None:
        """Points of ``label`` more than local_band_m above the lowest point of that label in
        their local_cell_m square (below the highest, for the ceiling) become objects.

        The lowest point is a robust level here: Patchwork++ keeps only points within
        th_dist of their patch plane, so ground has no outliers below it.
        """
        band, cell = self.config.local_band_m, self.config.local_cell_m
        members = np.flatnonzero(labels == label)
        if band <= 0.0 or len(members) < 10:
            return
        cell_x = np.floor(xyz[members, 0] * (1.0 / cell)).astype(np.int64)
        cell_y = np.floor(xyz[members, 1] * (1.0 / cell)).astype(np.int64)
        cell_x -= cell_x.min()
        cell_y -= cell_y.min()
        n_y = int(cell_y.max()) + 1
        n_cells = (int(cell_x.max()) + 1) * n_y
        if n_cells > 16_000_000:
            return  # points spread over thousands of km: leave them alone
        index = cell_x * n_y + cell_y
        height = xyz[members, 2] * z_sign
        low = np.full(n_cells, np.inf, dtype=height.dtype)  # same dtype: ufunc.at's fast path
        np.minimum.at(low, index, height)
        labels[members[height > low[index] + band]] = POINT_OBJECT


_SPLITTERS: dict[tuple, GroundSplitter] = {}


def splitter_for(config: GroundSplitConfig) -> GroundSplitter:
    """The shared splitter of ``config`` (built on first use)."""
    key = astuple(config)[:-1] + (tuple(sorted(config.extra.items())),)
    splitter = _SPLITTERS.get(key)
    if splitter is None:
        if len(_SPLITTERS) >= 8:  # a handful of configs per process; don't grow without bound
            _SPLITTERS.clear()
        splitter = _SPLITTERS[key] = GroundSplitter(config)
    return splitter


def split_ground(xyz: np.ndarray, config: GroundSplitConfig) -> np.ndarray:
    """Boolean mask (N,), True for ground points. ``xyz`` is (N, 3) in a z-up frame."""
    return splitter_for(config).ground_mask(xyz)


def classify_ground(xyz: np.ndarray, config: GroundSplitConfig) -> np.ndarray:
    """uint8 (N,): 0 object, 1 ground, 2 ceiling (ceiling only with ``config.indoor``)."""
    return splitter_for(config).classify(xyz)


def estimate_sensor_height(xyz: np.ndarray, min_range_m: float = 3.0, max_range_m: float = 30.0) -> float:
    """Height of the frame origin above the ground, from one scan: the ground is the low
    end (5th percentile) of the heights of points 3-30 m away in xy. Good enough to
    choose between a sensor frame (KITTI: ~1.73 m) and a base frame on the ground (~0 m)."""
    ranges = np.hypot(xyz[:, 0], xyz[:, 1])
    near = xyz[(ranges > min_range_m) & (ranges < max_range_m), 2]
    if near.size < 100:
        return 0.0
    return float(max(-np.percentile(near, 5), 0.0))
