"""PointCloud2 <-> numpy structured arrays, zero-copy, for any field layout.

Works on any object with the PointCloud2 attributes (rclpy messages, rosbags
messages, plain dataclasses): nothing here imports ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

# sensor_msgs/PointField datatype codes.
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
DATATYPE_TO_NUMPY: dict[int, np.dtype] = {
    INT8: np.dtype(np.int8),
    UINT8: np.dtype(np.uint8),
    INT16: np.dtype(np.int16),
    UINT16: np.dtype(np.uint16),
    INT32: np.dtype(np.int32),
    UINT32: np.dtype(np.uint32),
    FLOAT32: np.dtype(np.float32),
    FLOAT64: np.dtype(np.float64),
}
NUMPY_TO_DATATYPE: dict[str, int] = {dt.str[1:]: code for code, dt in DATATYPE_TO_NUMPY.items()}


class PointCloudError(ValueError):
    """A cloud that cannot be read; the message names the topic and the field."""

    def __init__(self, topic: str, field: str | None, reason: str):
        where = f"topic '{topic}'" + (f", field '{field}'" if field else "")
        super().__init__(f"{where}: {reason}")
        self.topic = topic
        self.field = field
        self.reason = reason


@dataclass(frozen=True)
class FieldSpec:
    """One PointField: name, byte offset, datatype code, count."""

    name: str
    offset: int
    datatype: int
    count: int = 1


def dtype_from_fields(
    fields: list[Any], point_step: int, is_bigendian: bool, topic: str = "?"
) -> np.dtype:
    """Structured dtype for one point, honouring offsets, padding and byte order."""
    order = ">" if is_bigendian else "<"
    names, formats, offsets = [], [], []
    for field in fields:
        if field.datatype not in DATATYPE_TO_NUMPY:
            raise PointCloudError(topic, field.name, f"unknown PointField datatype {field.datatype}")
        base = DATATYPE_TO_NUMPY[field.datatype].newbyteorder(order)
        count = max(int(field.count), 1)
        if field.offset + base.itemsize * count > point_step:
            raise PointCloudError(
                topic, field.name, f"offset {field.offset} + size exceeds point_step {point_step}"
            )
        if field.name in names:
            raise PointCloudError(topic, field.name, "field appears twice")
        names.append(field.name)
        formats.append(base if count == 1 else (base, (count,)))
        offsets.append(int(field.offset))
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def pointcloud2_to_array(msg: Any, topic: str = "?") -> np.ndarray:
    """View ``msg.data`` as a structured array of shape (height * width,), without copying.

    Rows padded beyond ``width * point_step`` (row_step) are skipped by striding; in
    that case the result is a strided view, still without a copy.
    """
    height, width, point_step = int(msg.height), int(msg.width), int(msg.point_step)
    dtype = dtype_from_fields(list(msg.fields), point_step, bool(msg.is_bigendian), topic)
    buffer = memoryview(msg.data).cast("B") if not isinstance(msg.data, np.ndarray) else msg.data
    n_bytes = len(buffer) if not isinstance(buffer, np.ndarray) else buffer.nbytes
    if height * width == 0:
        return np.zeros(0, dtype=dtype)
    row_step = int(msg.row_step) or width * point_step
    if row_step < width * point_step:
        raise PointCloudError(topic, None, f"row_step {row_step} < width {width} * point_step {point_step}")
    needed = (height - 1) * row_step + width * point_step
    if n_bytes < needed:
        raise PointCloudError(topic, None, f"data has {n_bytes} bytes, header needs {needed}")
    if row_step == width * point_step:
        return np.frombuffer(buffer, dtype=dtype, count=height * width)
    rows = np.ndarray(shape=(height, width), dtype=dtype, buffer=buffer, strides=(row_step, point_step))
    return rows.reshape(-1) if rows.flags.c_contiguous else rows.ravel()


def field_as(points: np.ndarray, name: str, dtype: np.dtype | type, topic: str = "?",
             kinds: str = "fiu") -> np.ndarray:
    """One field as a native-endian array of ``dtype``; copies only when it must convert."""
    if points.dtype.names is None or name not in points.dtype.names:
        have = ", ".join(points.dtype.names or ())
        raise PointCloudError(topic, name, f"missing (cloud has: {have or 'no fields'})")
    column = points[name]
    if column.dtype.kind not in kinds:
        raise PointCloudError(topic, name, f"has type {column.dtype}, expected one of kinds '{kinds}'")
    return np.asarray(column, dtype=np.dtype(dtype).newbyteorder("="))


def xyz_of(points: np.ndarray, topic: str = "?") -> np.ndarray:
    """(N, 3) float32 coordinates; raises PointCloudError naming a missing or bad field."""
    out = np.empty((points.shape[0], 3), dtype=np.float32)
    for axis, name in enumerate("xyz"):
        out[:, axis] = field_as(points, name, np.float32, topic, kinds="f")
    return out


def fields_from_dtype(dtype: np.dtype) -> list[FieldSpec]:
    """PointField specs for a structured dtype (sub-arrays become count > 1)."""
    specs = []
    for name in dtype.names:
        field_dtype, offset = dtype.fields[name][:2]
        if field_dtype.subdtype:
            base, count = field_dtype.subdtype[0], int(np.prod(field_dtype.subdtype[1]))
        else:
            base, count = field_dtype, 1
        key = base.str[1:]
        if key not in NUMPY_TO_DATATYPE:
            raise TypeError(f"field '{name}': numpy type {base} has no PointField datatype")
        specs.append(FieldSpec(name, int(offset), NUMPY_TO_DATATYPE[key], count))
    return specs


def pointcloud2_layout(points: np.ndarray) -> dict[str, Any]:
    """Everything a PointCloud2 needs except header and field objects.

    ``data`` is a flat uint8 view of ``points`` (a copy only if ``points`` is not
    contiguous). Byte order follows the array; mixed orders are refused.
    """
    if points.dtype.names is None:
        raise TypeError("points must be a structured array")
    points = np.ascontiguousarray(points.reshape(-1))
    orders = {points.dtype.fields[n][0].base.byteorder for n in points.dtype.names} - {"|", "="}
    if len(orders) > 1:
        raise TypeError("fields of mixed byte order")
    is_bigendian = ">" in orders or (not orders and np.little_endian is False)
    finite = True
    for name in ("x", "y", "z"):
        if name in points.dtype.names and points.dtype[name].kind == "f":
            finite = finite and bool(np.isfinite(points[name]).all())
    return {
        "height": 1,
        "width": int(points.shape[0]),
        "fields": fields_from_dtype(points.dtype),
        "is_bigendian": is_bigendian,
        "point_step": int(points.dtype.itemsize),
        "row_step": int(points.dtype.itemsize * points.shape[0]),
        "data": points.view(np.uint8).reshape(-1),
        "is_dense": finite,
    }


def structured(**columns: np.ndarray) -> np.ndarray:
    """Pack equal-length 1-D columns into a packed structured array (field order kept)."""
    lengths = {len(c) for c in columns.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns of different lengths: {lengths}")
    n = lengths.pop() if lengths else 0
    dtype = np.dtype([(name, np.asarray(col).dtype) for name, col in columns.items()])
    out = np.empty(n, dtype=dtype)
    for name, col in columns.items():
        out[name] = col
    return out
