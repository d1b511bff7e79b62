"""`salt live` on live topics until Ctrl-C, and Ctrl-C during `salt label`: clean stop,
outputs written, no orphan processes."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from salt_bringup.convert import kitti_to_bag
from salt_bringup.domain import DomainLease

KITTI_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "kitti-00-real" / "velodyne"


def node_processes(marker: str) -> list[str]:
    out = subprocess.run(["ps", "-ww", "-eo", "pid,args"], capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines() if marker in line and "--params-file" in line]


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def publish_clouds(domain_id: int, topic: str, scans: list[np.ndarray]) -> None:
    """A separate process publishing KITTI scans like a live sensor."""
    code = f"""
import time, numpy as np, rclpy
from std_msgs.msg import Header
from sensor_msgs.msg import PointCloud2
from salt_common.pointcloud import structured
from salt_common.ros_msgs import to_ros_pointcloud2
from salt_common.ros_stage import data_qos
rclpy.init()
node = rclpy.create_node('fake_lidar')
pub = node.create_publisher(PointCloud2, {topic!r}, data_qos())
deadline = time.monotonic() + 30
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.05)
time.sleep(1.0)
for i, path in enumerate({[str(p) for p in scans]!r}):
    scan = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    header = Header(frame_id='velodyne')
    header.stamp.sec = 100 + i
    pts = structured(x=scan[:, 0], y=scan[:, 1], z=scan[:, 2], intensity=scan[:, 3])
    pub.publish(to_ros_pointcloud2(pts, header))
    time.sleep(0.3)
pub.wait_for_all_acked()
node.destroy_node()
rclpy.shutdown()
"""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=90)


def test_live_until_ctrl_c_writes_the_outputs(tmp_path):
    scans = sorted(KITTI_DIR.glob("*.bin"))
    if not scans:
        pytest.skip(f"real KITTI scans not found in {KITTI_DIR}")
    params = tmp_path / "live.yaml"
    params.write_text("odometry:\n  ros__parameters:\n    lidar_topics: [/lidar/velodyne/points]\n")
    lease = DomainLease()  # a domain no other salt run holds; released for `salt live` to take
    domain = lease.domain_id
    lease.release()
    run = tmp_path / "run"
    salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "live", "--graph", "baseline", "--out",
                             str(run), "--params", str(params), "--domain-id", str(domain)],
                            stderr=subprocess.PIPE, text=True)
    try:
        publish_clouds(domain, "/lidar/velodyne/points", scans)
        wait_for(lambda: len(list((run / "semantic_kitti/sequences/00/velodyne").glob("*.bin"))) >= 2, 60,
                 "live frames on disk")
        time.sleep(1.0)
        salt.send_signal(signal.SIGINT)
        _, stderr = salt.communicate(timeout=90)
    finally:
        if salt.poll() is None:
            salt.kill()
    assert salt.returncode == 0, stderr
    summary = json.loads((run / "run.json").read_text())
    assert summary["frames_out"] == summary["frames_in"] == len(scans)
    assert not node_processes(str(run))


def test_ctrl_c_during_label_stops_every_node(tmp_path):
    scans = sorted(KITTI_DIR.glob("*.bin"))
    if not scans:
        pytest.skip(f"real KITTI scans not found in {KITTI_DIR}")
    bag = tmp_path / "slow.mcap"
    kitti_to_bag(scans * 10, bag, rate_hz=1.0)  # 30 s of data at recorded speed
    run = tmp_path / "run"
    salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "label", str(bag), "--out", str(run),
                             "--rate", "1.0", "--graph", "baseline"], stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: len(node_processes(str(run))) == 4 or salt.poll() is not None, 60, "four node processes")
        assert salt.poll() is None, salt.communicate()[1]
        time.sleep(3.0)
        salt.send_signal(signal.SIGINT)
        _, stderr = salt.communicate(timeout=60)
    finally:
        if salt.poll() is None:
            salt.kill()
    assert salt.returncode == 130, stderr
    assert "interrupted" in stderr
    wait_for(lambda: not node_processes(str(run)), 10, "no orphan node processes")


def test_killed_salt_leaves_no_orphan_nodes(tmp_path):
    scans = sorted(KITTI_DIR.glob("*.bin"))
    if not scans:
        pytest.skip(f"real KITTI scans not found in {KITTI_DIR}")
    bag = tmp_path / "slow.mcap"
    kitti_to_bag(scans * 10, bag, rate_hz=1.0)
    run = tmp_path / "run"
    salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "label", str(bag), "--out", str(run),
                             "--rate", "1.0", "--graph", "baseline"], stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: len(node_processes(str(run))) == 4, 60, "four node processes")
        salt.kill()  # SIGKILL: no chance to clean up; the nodes must still go
        salt.wait(timeout=10)
        wait_for(lambda: not node_processes(str(run)), 15, "no orphan node processes")
    finally:
        if salt.poll() is None:
            salt.kill()
