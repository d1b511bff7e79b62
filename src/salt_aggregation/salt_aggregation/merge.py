"""Merge the clouds of several LiDARs into one frame in the base frame (pure core)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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

    def normalise(self, topic: str, intensity: np.ndarray) -> np.ndarray:
        scale = self.fixed_scales.get(topic) or self.scales.get(topic)
        finite = intensity[np.isfinite(intensity)]
        if not scale and finite.size:
            scale = float(np.percentile(finite, 99)) or float(finite.max()) or 1.0
            self.scales[topic] = scale
        out = intensity / (scale or 1.0)
        np.clip(out, 0.0, 1.0, out=out)
        return np.nan_to_num(out, nan=0.0, posinf=1.0, neginf=0.0).astype(np.float32, copy=False)


@dataclass
class MergeResult:
    points: np.ndarray  # MERGED_DTYPE, in the base frame
    warnings: list[str]


def merge_clouds(sources: list[SourceCloud], extrinsics: dict[str, np.ndarray],
                 normaliser: IntensityNormaliser, frame_index: int) -> MergeResult:
    """Concatenate the finite points of every source, moved into the base frame.

    A source that cannot be read (missing x/y/z, wrong type) contributes no points
    and a warning that names the topic, frame and field; the others go on.
    """
    parts, warnings = [], []
    for lidar_id, source in enumerate(sources):
        try:
            xyz = xyz_of(source.points, source.topic)
        except PointCloudError as error:
            warnings.append(f"frame {frame_index}: {error}")
            continue
        names = source.points.dtype.names or ()
        if "intensity" in names:
            try:
                intensity = field_as(source.points, "intensity", np.float32, source.topic)
            except PointCloudError as error:
                warnings.append(f"frame {frame_index}: {error}; intensity set to 0")
                intensity = np.zeros(len(xyz), np.float32)
        else:
            warnings.append(f"frame {frame_index}: topic '{source.topic}', field 'intensity': missing; set to 0")
            intensity = np.zeros(len(xyz), np.float32)
        finite = np.isfinite(xyz).all(axis=1)
        dropped = int(len(finite) - finite.sum())
        if dropped:
            warnings.append(f"frame {frame_index}: topic '{source.topic}': {dropped} of {len(finite)} points "
                            "have non-finite coordinates and are left out")
        index = np.arange(len(finite), dtype=np.uint32) if not dropped else np.flatnonzero(finite).astype(np.uint32)
        kept = slice(None) if not dropped else index  # dense clouds (the usual case) skip the gathers
        part = np.empty(len(index), dtype=MERGED_DTYPE)
        transform = extrinsics.get(source.topic)
        xyz_base = xyz[kept] if transform is None else transform_points(transform, xyz[kept])
        part["x"], part["y"], part["z"] = xyz_base[:, 0], xyz_base[:, 1], xyz_base[:, 2]
        part["intensity"] = normaliser.normalise(source.topic, intensity[kept])
        part["lidar_id"] = lidar_id
        part["point_index"] = index
        part["ring"] = _optional(source.points, "ring", np.uint16, kept)
        part["time"] = _optional(source.points, "time", np.float32, kept)
        parts.append(part)
    points = np.concatenate(parts) if parts else np.zeros(0, dtype=MERGED_DTYPE)
    return MergeResult(points, warnings)


def _optional(points: np.ndarray, name: str, dtype: type, index: np.ndarray | slice) -> np.ndarray | int:
    if name not in (points.dtype.names or ()) or points.dtype[name].kind not in "fiu":
        return 0
    values = points[name][index]
    if values.dtype.kind == "f":
        values = np.nan_to_num(values)
    return values.astype(dtype, copy=False)
