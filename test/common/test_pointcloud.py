"""PointCloud2 <-> numpy: layouts, padding, row_step, endianness, errors, zero copy."""

from types import SimpleNamespace

import numpy as np
import pytest

from salt_common.pointcloud import (
    FLOAT32,
    FLOAT64,
    UINT8,
    UINT16,
    PointCloudError,
    field_as,
    pointcloud2_layout,
    pointcloud2_to_array,
    structured,
    xyz_of,
)


def as_msg(points: np.ndarray, height: int = 1, row_pad: int = 0) -> SimpleNamespace:
    layout = pointcloud2_layout(points)
    width = layout["width"] // height
    data = layout["data"].reshape(height, width * layout["point_step"])
    if row_pad:
        data = np.concatenate([data, np.full((height, row_pad), 0xAB, np.uint8)], axis=1)
    fields = [SimpleNamespace(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
              for f in layout["fields"]]
    return SimpleNamespace(height=height, width=width, fields=fields, is_bigendian=layout["is_bigendian"],
                           point_step=layout["point_step"], row_step=data.shape[1],
                           data=data.reshape(-1).tobytes(), is_dense=layout["is_dense"])


def sample(n: int = 100) -> np.ndarray:
    rng = np.random.default_rng(0)
    return structured(x=rng.normal(size=n).astype(np.float32), y=rng.normal(size=n).astype(np.float32),
                      z=rng.normal(size=n).astype(np.float32), intensity=rng.random(n).astype(np.float32),
                      ring=rng.integers(0, 64, n).astype(np.uint16), time=rng.random(n).astype(np.float32))


def test_round_trip_keeps_every_field():
    points = sample()
    back = pointcloud2_to_array(as_msg(points))
    assert back.dtype.names == points.dtype.names
    for name in points.dtype.names:
        np.testing.assert_array_equal(back[name], points[name])


def test_read_is_zero_copy():
    points = sample()
    data = np.frombuffer(as_msg(points).data, np.uint8)
    msg = as_msg(points)
    msg.data = data
    view = pointcloud2_to_array(msg)
    assert np.shares_memory(view, data)


def test_point_step_padding_and_offsets():
    dtype = np.dtype({"names": ["x", "y", "z", "intensity"], "formats": ["<f4"] * 4,
                      "offsets": [0, 4, 8, 16], "itemsize": 32})
    points = np.zeros(10, dtype)
    points["x"] = np.arange(10)
    points["intensity"] = 7
    msg = as_msg(points)
    assert msg.point_step == 32
    back = pointcloud2_to_array(msg)
    np.testing.assert_array_equal(back["x"], np.arange(10))
    np.testing.assert_array_equal(back["intensity"], 7)


def test_row_step_padding_on_organised_cloud():
    points = sample(4 * 25)
    back = pointcloud2_to_array(as_msg(points, height=4, row_pad=12))
    assert back.shape == (100,)
    np.testing.assert_array_equal(back["ring"], points["ring"])


def test_big_endian():
    points = sample().astype(np.dtype([(n, ">" + points_t[1:]) for n, points_t in
                                       [(n, sample().dtype[n].str) for n in sample().dtype.names]]))
    msg = as_msg(points)
    assert msg.is_bigendian
    back = pointcloud2_to_array(msg)
    np.testing.assert_allclose(xyz_of(back)[:, 0], sample()["x"])
    assert field_as(back, "ring", np.uint16).dtype.byteorder in "=<|"


def test_missing_field_names_topic_and_field():
    points = structured(x=np.zeros(3, np.float32), y=np.zeros(3, np.float32))
    with pytest.raises(PointCloudError, match=r"topic '/lidar/a/points', field 'z': missing"):
        xyz_of(pointcloud2_to_array(as_msg(points), "/lidar/a/points"), "/lidar/a/points")


def test_wrong_type_is_refused_with_its_name():
    points = structured(x=np.zeros(3, np.uint8), y=np.zeros(3, np.float32), z=np.zeros(3, np.float32))
    with pytest.raises(PointCloudError, match="field 'x': has type uint8"):
        xyz_of(pointcloud2_to_array(as_msg(points), "t"), "t")


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float64])
def test_intensity_of_other_types_converts(dtype):
    points = structured(x=np.zeros(3, np.float32), y=np.zeros(3, np.float32), z=np.zeros(3, np.float32),
                        intensity=np.array([1, 2, 3], dtype=dtype))
    back = pointcloud2_to_array(as_msg(points))
    np.testing.assert_array_equal(field_as(back, "intensity", np.float32), [1, 2, 3])


def test_truncated_data_is_an_error():
    msg = as_msg(sample())
    msg.data = msg.data[:-5]
    with pytest.raises(PointCloudError, match="bytes"):
        pointcloud2_to_array(msg, "t")


def test_unknown_datatype_is_an_error():
    msg = as_msg(sample())
    msg.fields[0].datatype = 42
    with pytest.raises(PointCloudError, match="field 'x': unknown PointField datatype 42"):
        pointcloud2_to_array(msg, "t")


def test_empty_cloud():
    msg = as_msg(sample(0))
    assert pointcloud2_to_array(msg).shape == (0,)


def test_layout_datatypes_and_density():
    points = sample(5)
    points["x"][2] = np.nan
    layout = pointcloud2_layout(points)
    kinds = {f.name: f.datatype for f in layout["fields"]}
    assert kinds["x"] == FLOAT32 and kinds["ring"] == UINT16
    assert layout["is_dense"] is False
    assert pointcloud2_layout(structured(a=np.zeros(2, np.uint8)))["fields"][0].datatype == UINT8
    assert pointcloud2_layout(structured(a=np.zeros(2, np.float64)))["fields"][0].datatype == FLOAT64
