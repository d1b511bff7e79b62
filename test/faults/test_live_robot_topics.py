"""`salt live` on a robot's topics (issue 19, item 4): it joins the exported ROS_DOMAIN_ID, receives
from a best-effort driver (the sensor-data QoS most LiDAR drivers use), says soon when a configured
topic has no publisher, and a run that labelled nothing exits non-zero with complete: false."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from ros_helpers import free_domain, wait_for

pytestmark = pytest.mark.faults
TOPIC = "/lidar/velodyne/points"

PUBLISHER = """
import sys, time, numpy as np, rclpy
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Header
from sensor_msgs.msg import PointCloud2
from salt_common.pointcloud import structured
from salt_common.ros_msgs import to_ros_pointcloud2
rclpy.init()
node = rclpy.create_node('best_effort_lidar')
pub = node.create_publisher(PointCloud2, sys.argv[1], qos_profile_sensor_data)  # BEST_EFFORT, like drivers
rng = np.random.default_rng(0)
deadline = time.monotonic() + 180
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:  # counts matching QoS only
    time.sleep(0.1)
time.sleep(1.0)
for i in range(8):
    xyz = np.column_stack([rng.uniform(-30, 30, (4000, 2)), rng.uniform(-2, 3, 4000)]).astype(np.float32)
    header = Header(frame_id='velodyne')
    header.stamp.sec, header.stamp.nanosec = 100 + i // 2, (i % 2) * 500_000_000
    pub.publish(to_ros_pointcloud2(structured(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2],
                                              intensity=rng.random(4000).astype(np.float32)), header))
    time.sleep(0.5)
time.sleep(60)  # stay up (a driver does) until the test ends
"""


def live(tmp_path: Path, topic: str, env: dict[str, str], *extra: str,
         odometry: str = "") -> tuple[subprocess.Popen, Path]:
    params = tmp_path / "live.yaml"
    params.write_text(f"odometry:\n  ros__parameters:\n    lidar_topics: [{topic}]\n{odometry}")
    log = tmp_path / "salt.stderr"
    with open(log, "w") as handle:
        salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "live", "--graph", "baseline", "--out",
                                 str(tmp_path / "run"), "--params", str(params), *extra],
                                stderr=handle, stdout=subprocess.DEVNULL, env=env)
    return salt, log


def stop(salt: subprocess.Popen) -> int:
    if salt.poll() is None:
        salt.send_signal(signal.SIGINT)
    try:
        return salt.wait(timeout=120)
    except subprocess.TimeoutExpired:
        salt.kill()
        return salt.wait()


def ros_env(**values: str) -> dict[str, str]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", **values)
    if "ROS_DOMAIN_ID" not in values:
        env.pop("ROS_DOMAIN_ID", None)
    return env


def test_live_on_the_exported_domain_receives_from_a_best_effort_driver(tmp_path):
    domain = free_domain()
    env = ros_env(ROS_DOMAIN_ID=str(domain))  # the robot's domain, exported; no --domain-id
    driver = subprocess.Popen([sys.executable, "-c", PUBLISHER, TOPIC], env=env, stderr=subprocess.DEVNULL)
    salt, log = live(tmp_path, TOPIC, env)
    velodyne = tmp_path / "run" / "semantic_kitti" / "sequences" / "00" / "velodyne"
    try:
        wait_for(lambda: len(list(velodyne.glob("*.bin"))) >= 3 or salt.poll() is not None, 240,
                 "three labelled frames", log)
        code = stop(salt)
    finally:
        stop(salt)
        driver.kill()
        driver.wait()
    stderr = log.read_text()
    assert code == 0, stderr[-3000:]
    assert f"ROS_DOMAIN_ID {domain}" in stderr
    assert "best_effort" in stderr  # it says which QoS it chose, and why
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["frames_out"] >= 3


def test_a_topic_nobody_publishes_is_warned_about_and_an_empty_run_fails(tmp_path):
    salt, log = live(tmp_path, "/lidar/nobody/points", ros_env(), "--domain-id", str(free_domain()))
    try:
        wait_for(lambda: "no publisher on '/lidar/nobody/points'" in log.read_text()
                 and "salt: processes:" in log.read_text(), 180, "the warning", log)
        wait_for(lambda: log.read_text().count("warning: no publisher on '/lidar/nobody/points'") >= 1, 60,
                 "the warning while the graph runs", log)
        code = stop(salt)
    finally:
        stop(salt)
    stderr = log.read_text()
    assert code == 5, stderr[-3000:]
    assert "salt live: error: no frame was labelled" in stderr
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["complete"] is False and summary["frames_out"] == 0
    assert any("no frame was labelled" in p for p in summary["problems"])


def test_a_reliable_subscription_to_a_best_effort_driver_gets_an_incompatible_qos_warning(tmp_path):
    domain = free_domain()
    env = ros_env(ROS_DOMAIN_ID=str(domain))
    driver = subprocess.Popen([sys.executable, "-c", PUBLISHER, TOPIC], env=env, stderr=subprocess.DEVNULL)
    salt, log = live(tmp_path, TOPIC, env, odometry="    sensor_reliability: reliable\n")  # the user's choice
    try:
        wait_for(lambda: f"incompatible QoS on '{TOPIC}'" in log.read_text(), 180, "the QoS warning", log)
        code = stop(salt)
    finally:
        stop(salt)
        driver.kill()
        driver.wait()
    stderr = log.read_text()
    assert "odometry.sensor_reliability: best_effort" in stderr
    assert code == 5, stderr[-3000:]  # nothing arrived, nothing labelled
