"""Append one uint8 field to the packed points of a PointCloud2 (pure core, no ROS).

Working on raw bytes keeps it one copy: the old point bytes, then the new byte.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from salt_common.pointcloud import UINT8


@dataclass(frozen=True)
class AppendedField:
    data: np.ndarray  # (N, point_step) uint8, the new packed points
    point_step: int
    offset: int  # byte offset of the field inside a point
    added: bool  # False when the field existed and was overwritten in place


def with_uint8_field(points: np.ndarray, name: str, values: np.ndarray) -> AppendedField:
    """Packed bytes of ``points`` (structured view of a cloud) with field ``name`` = ``values``.

    An existing uint8 field of that name is overwritten; otherwise the byte is appended
    after the last byte of each point.
    """
    n = len(points)
    if len(values) != n:
        raise ValueError(f"field '{name}': {len(values)} values for {n} points")
    step = points.dtype.itemsize
    raw = np.ascontiguousarray(points).view(np.uint8).reshape(n, step)
    names = points.dtype.names or ()
    if name in names:
        field_dtype, offset = points.dtype.fields[name][:2]
        if field_dtype.itemsize != 1:
            raise ValueError(f"field '{name}' exists with type {field_dtype}, expected uint8")
        out = raw.copy()
        out[:, offset] = values
        return AppendedField(out, step, int(offset), added=False)
    out = np.empty((n, step + 1), dtype=np.uint8)
    out[:, :step] = raw
    out[:, step] = values
    return AppendedField(out, step + 1, step, added=True)


UINT8_DATATYPE = UINT8
