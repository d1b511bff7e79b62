"""Helpers for tests that spin rclpy nodes in the test process."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def spin_until(executor: Any, condition: Callable[[], bool], timeout_s: float = 20.0) -> None:
    """Spin ``executor`` until ``condition()`` holds; fails the test when it does not within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert condition(), f"not within {timeout_s} s"


def single_lidar_scan(index: int, n_points: int, topic: str, frame_id: str = "hdl64", **fields: Any) -> Any:
    """A salt_msgs/Scan of one LiDAR's ``n_points`` points at the origin (point_index 0..n-1), stamped
    ``index + 1`` s, its raw cloud in ``frame_id``, as the odometry sends it to the writer; ``fields``: more
    Scan fields."""
    import numpy as np
    from std_msgs.msg import Header

    from salt_aggregation.merge import MERGED_DTYPE
    from salt_common.pointcloud import structured
    from salt_common.ros_msgs import ns_to_time, to_ros_pointcloud2
    from salt_msgs.msg import Scan

    header = Header(frame_id="base_link", stamp=ns_to_time(1_000_000_000 * (index + 1)))
    points = np.zeros(n_points, MERGED_DTYPE)
    points["point_index"] = np.arange(n_points)
    raw = to_ros_pointcloud2(structured(x=points["x"], y=points["y"], z=points["z"]),
                             Header(frame_id=frame_id, stamp=header.stamp))
    return Scan(header=header, frame_index=index, cloud=to_ros_pointcloud2(points, header), source_topics=[topic],
                source_stamps=[header.stamp], source_point_counts=[n_points], raw_clouds=[raw], odom_frame_id="odom",
                pose_valid=True, **fields)


def free_domain() -> int:
    """A ROS domain no other salt run holds, released for the test to use."""
    from salt_bringup.domain import DomainLease

    lease = DomainLease()
    lease.release()
    return lease.domain_id


def wait_for(predicate: Callable[[], bool], timeout: float, what: str, log: Path) -> None:
    """Poll ``predicate`` until true; past ``timeout`` s fail with the tail of the process's ``log``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.3)
    raise AssertionError(f"timed out waiting for {what}; salt said:\n{log.read_text()[-3000:]}")
