"""KITTI / SemanticKITTI .bin scans -> rosbag2, so real sequences replay through the graph."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from salt_common.bag import BagWriter
from salt_common.pointcloud import structured
from salt_common.typestore import make_pointcloud2

KITTI_TOPIC = "/lidar/velodyne/points"


def kitti_to_bag(bin_files: list[Path], out: Path, topic: str = KITTI_TOPIC, rate_hz: float = 10.0,
                 start_ns: int = 1_700_000_000_000_000_000, storage: str | None = None) -> int:
    """Write each scan as one PointCloud2 (x, y, z, intensity float32) at ``rate_hz``."""
    frame_id = topic.strip("/").split("/")[1] if topic.count("/") >= 3 else "lidar"
    with BagWriter(out, storage=storage) as writer:
        for index, path in enumerate(bin_files):
            scan = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
            points = structured(x=scan[:, 0], y=scan[:, 1], z=scan[:, 2], intensity=scan[:, 3])
            stamp = start_ns + int(index * 1e9 / rate_hz)
            writer.write(topic, "sensor_msgs/msg/PointCloud2", stamp, make_pointcloud2(points, stamp, frame_id))
    return len(bin_files)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="salt convert-kitti", description=__doc__)
    parser.add_argument("velodyne_dir", type=Path, help="folder of NNNNNN.bin scans")
    parser.add_argument("--out", type=Path, required=True, help="bag to write (.mcap, .db3 or a folder)")
    parser.add_argument("--topic", default=KITTI_TOPIC)
    parser.add_argument("--rate-hz", type=float, default=10.0)
    args = parser.parse_args(argv)
    files = sorted(args.velodyne_dir.glob("*.bin"))
    if not files:
        parser.error(f"no .bin scans in {args.velodyne_dir}")
    n = kitti_to_bag(files, args.out, args.topic, args.rate_hz)
    print(f"wrote {n} scans to {args.out}")
    return 0
