"""Cost of PointCloud2 -> numpy for a 120k-point cloud (x, y, z, intensity, ring, time with
padding), zero-copy view vs a naive per-point struct.unpack loop, measured side by side.

    .venv/bin/python benchmarks/bench_pointcloud.py
"""

from __future__ import annotations

import struct
import time
from types import SimpleNamespace

import numpy as np

from salt_common.pointcloud import pointcloud2_layout, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import to_ros_pointcloud2

N = 120_000


def make_msg() -> SimpleNamespace:
    dtype = np.dtype({"names": ["x", "y", "z", "intensity", "ring", "time"],
                      "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "<f4"],
                      "offsets": [0, 4, 8, 16, 20, 24], "itemsize": 32})
    rng = np.random.default_rng(0)
    points = np.zeros(N, dtype)
    for name in ("x", "y", "z", "intensity", "time"):
        points[name] = rng.random(N)
    points["ring"] = rng.integers(0, 64, N)
    layout = pointcloud2_layout(points)
    fields = [SimpleNamespace(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
              for f in layout.pop("fields")]
    layout["data"] = layout["data"].tobytes()
    return SimpleNamespace(fields=fields, **layout), points


def naive(msg: SimpleNamespace) -> np.ndarray:
    out = np.empty((msg.width, 4), np.float32)
    for i in range(msg.width):
        out[i] = struct.unpack_from("<ffff", msg.data, i * msg.point_step)
    return out


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    msg, points = make_msg()
    view_s = best_of(lambda: pointcloud2_to_array(msg), 50)
    xyz_s = best_of(lambda: xyz_of(pointcloud2_to_array(msg)), 20)
    naive_s = best_of(lambda: naive(msg), 2)
    from std_msgs.msg import Header

    to_ros_s = best_of(lambda: to_ros_pointcloud2(points, Header()), 10)
    print(f"PointCloud2 -> numpy, {N} points, point_step {msg.point_step}")
    print(f"  zero-copy structured view : {view_s * 1e6:9.1f} us")
    print(f"  view + xyz (N,3) float32  : {xyz_s * 1e3:9.2f} ms")
    print(f"  naive per-point loop      : {naive_s * 1e3:9.1f} ms")
    print(f"  ratio naive / view+xyz    : {naive_s / xyz_s:9.0f}x")
    print(f"numpy -> rclpy PointCloud2  : {to_ros_s * 1e3:9.2f} ms")


if __name__ == "__main__":
    main()
