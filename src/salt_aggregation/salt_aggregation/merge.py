"""Merge the clouds of several LiDARs into one frame in the base frame (pure core)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from salt_aggregation.merge_kernels import any_non_finite, merge_dense
from salt_common.pointcloud import PointCloudError, field_as, xyz_of
from salt_common.transforms import transform_points

MERGED_DTYPE = np.dtype([
    ("x", np.float32), ("y", np.float32), ("z", np.float32), ("intensity", np.float32),
    ("lidar_id", np.uint8), ("point_index", np.uint32), ("ring", np.uint16), ("time", np.float32),
])


@dataclass
class SourceCloud:
    """One raw cloud as a structured array, with where it came from."""

    topic: str
    points: np.ndarray
    stamp_ns: int


@dataclass
class IntensityNormaliser:
    """Per-LiDAR intensity scale, so sensors that scale intensity differently agree.

    The scale is the 99th percentile of the sensor's first non-empty cloud (or a fixed
    value from parameters) and is then kept, so colours stay stable across frames.
    """

    fixed_scales: dict[str, float] = field(default_factory=dict)
    scales: dict[str, float] = field(default_factory=dict)

    def scale_for(self, topic: str, intensity: np.ndarray) -> float:
        """The topic's scale, taken from this cloud if it is the first non-empty one."""
        scale = self.fixed_scales.get(topic) or self.scales.get(topic)
        if not scale:
            finite = intensity[np.isfinite(intensity)]
            if finite.size:
                scale = float(np.percentile(finite, 99)) or float(finite.max()) or 1.0
                self.scales[topic] = scale
        return scale or 1.0

    def normalise(self, topic: str, intensity: np.ndarray) -> np.ndarray:
        out = intensity / self.scale_for(topic, intensity)
        np.clip(out, 0.0, 1.0, out=out)
        return np.nan_to_num(out, nan=0.0, posinf=1.0, neginf=0.0).astype(np.float32, copy=False)


@dataclass
class MergeResult:
    points: np.ndarray  # MERGED_DTYPE, in the base frame
    warnings: list[str]
    xyz: np.ndarray  # (N, 3) float32, the same coordinates contiguous (what the registration takes)


def merge_clouds(sources: list[SourceCloud], extrinsics: dict[str, np.ndarray],
                 normaliser: IntensityNormaliser, frame_index: int) -> MergeResult:
    """Concatenate the finite points of every source, moved into the base frame.

    A source that cannot be read (missing x/y/z, wrong type) contributes no points
    and a warning that names the topic, frame and field; the others go on.
    """
    # first each source's points (a cloud with gaps: its finite ones), then one pass each into its slice of
    # the merged arrays (no concatenation of the parts: a copy of every point of a multi-LiDAR frame)
    pending: list[tuple[int, int, tuple]] = []  # (lidar id, points, how to fill them)
    warnings: list[str] = []
    for lidar_id, source in enumerate(sources):
        try:
            columns = [field_as(source.points, name, np.float32, source.topic, kinds="f") for name in "xyz"]
        except PointCloudError as error:
            warnings.append(f"frame {frame_index}: {error}")
            continue
        names = source.points.dtype.names or ()
        if "intensity" in names:
            try:
                intensity = field_as(source.points, "intensity", np.float32, source.topic)
            except PointCloudError as error:
                warnings.append(f"frame {frame_index}: {error}; intensity set to 0")
                intensity = np.zeros(len(columns[0]), np.float32)
        else:
            warnings.append(f"frame {frame_index}: topic '{source.topic}', field 'intensity': missing; set to 0")
            intensity = np.zeros(len(columns[0]), np.float32)
        transform = extrinsics.get(source.topic)
        if any_non_finite(*columns):
            part, xyz_base = _merge_with_gaps(source, intensity, transform, normaliser, frame_index, warnings)
            pending.append((lidar_id, len(part), ("gaps", part, xyz_base)))
        else:  # dense clouds (the usual case): one compiled pass, no gathers
            pending.append((lidar_id, len(intensity), ("dense", source, columns, intensity, transform)))
    total = sum(count for _, count, _ in pending)
    points = np.empty(total, dtype=MERGED_DTYPE)
    coordinates = np.empty((total, 3), dtype=np.float32)
    start = 0
    for lidar_id, count, fill in pending:
        part, xyz_base = points[start:start + count], coordinates[start:start + count]
        if fill[0] == "gaps":
            part[...], xyz_base[...] = fill[1], fill[2]
        else:
            _, source, columns, intensity, transform = fill
            if transform is not None:  # a LiDAR mounted off the base frame
                moved = transform_points(transform, np.stack(columns, axis=1))
                columns = [moved[:, 0], moved[:, 1], moved[:, 2]]
            merge_dense(*columns, intensity, np.float32(normaliser.scale_for(source.topic, intensity)),
                        part["x"], part["y"], part["z"], part["intensity"], xyz_base)
            part["point_index"] = np.arange(count, dtype=np.uint32)
            part["ring"] = _optional(source.points, "ring", np.uint16, slice(None))
            part["time"] = _optional(source.points, "time", np.float32, slice(None))
        part["lidar_id"] = lidar_id
        start += count
    return MergeResult(points, warnings, coordinates)


def _merge_with_gaps(source: SourceCloud, intensity: np.ndarray, transform: np.ndarray | None,
                     normaliser: IntensityNormaliser, frame_index: int,
                     warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """A cloud with non-finite coordinates: its finite points only, with a warning."""
    xyz = xyz_of(source.points, source.topic)
    finite = np.isfinite(xyz).all(axis=1)
    warnings.append(f"frame {frame_index}: topic '{source.topic}': {int(len(finite) - finite.sum())} of "
                    f"{len(finite)} points have non-finite coordinates and are left out")
    index = np.flatnonzero(finite).astype(np.uint32)
    part = np.empty(len(index), dtype=MERGED_DTYPE)
    xyz_base = xyz[index] if transform is None else transform_points(transform, xyz[index])
    part["x"], part["y"], part["z"] = xyz_base[:, 0], xyz_base[:, 1], xyz_base[:, 2]
    part["intensity"] = normaliser.normalise(source.topic, intensity[index])
    part["point_index"] = index
    part["ring"] = _optional(source.points, "ring", np.uint16, index)
    part["time"] = _optional(source.points, "time", np.float32, index)
    return part, np.ascontiguousarray(xyz_base, dtype=np.float32)


def _optional(points: np.ndarray, name: str, dtype: type, index: np.ndarray | slice) -> np.ndarray | int:
    if name not in (points.dtype.names or ()) or points.dtype[name].kind not in "fiu":
        return 0
    values = points[name][index]
    if values.dtype.kind == "f":
        values = np.nan_to_num(values)
    return values.astype(dtype, copy=False)
