"""`salt live --profile live` on a robot's topics (issue 17): a separate process publishes the demo bag's
clouds and IMU at the recorded 10 Hz; every cloud sent is labelled (none dropped), the labels go out on
/salt/labels and /salt/labeled_cloud while it runs, and Ctrl-C writes the run folder with the latency."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from salt_bringup.domain import DomainLease

pytestmark = pytest.mark.faults
BAG = Path(__file__).resolve().parents[2] / "bags" / "urban64.mcap"
LIDAR, IMU = "/lidar/hdl64/points", "/imu"

# The bag's own CDR bytes, republished in log-time order at the recorded rate once salt listens; then it
# counts the labels it hears back and prints the counts.
ROBOT = """
import sys, time, rclpy
from rclpy.qos import QoSProfile, HistoryPolicy, ReliabilityPolicy
from sensor_msgs.msg import Imu, PointCloud2
from salt_msgs.msg import PointLabels
from salt_common.bag import read_messages
rclpy.init()
node = rclpy.create_node('robot')
keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
publishers = {sys.argv[2]: node.create_publisher(PointCloud2, sys.argv[2], keep_all),
              sys.argv[3]: node.create_publisher(Imu, sys.argv[3], keep_all)}
heard = {'labels': 0, 'cloud': 0}
node.create_subscription(PointLabels, '/salt/labels', lambda m: heard.__setitem__('labels', heard['labels'] + 1),
                         keep_all)
node.create_subscription(PointCloud2, '/salt/labeled_cloud',
                         lambda m: heard.__setitem__('cloud', heard['cloud'] + 1), keep_all)
deadline = time.monotonic() + 240
while publishers[sys.argv[2]].get_subscription_count() < 1 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
started, first, sent = time.monotonic(), None, 0
for topic, _, log_ns, raw in read_messages(sys.argv[1], list(publishers), raw=True):
    first = log_ns if first is None else first
    while time.monotonic() < started + (log_ns - first) / 1e9:
        rclpy.spin_once(node, timeout_sec=0.002)
    publishers[topic].publish(bytes(raw))
    sent += topic == sys.argv[2]
print('sent', sent, flush=True)
deadline = time.monotonic() + 240
while min(heard.values()) < sent and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
print('heard', heard['labels'], heard['cloud'], flush=True)
"""


def free_domain() -> int:
    lease = DomainLease()
    lease.release()
    return lease.domain_id


def wait_for(predicate, timeout: float, what: str, log: Path) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.3)
    raise AssertionError(f"timed out waiting for {what}; salt said:\n{log.read_text()[-3000:]}")


def test_live_profile_labels_every_cloud_of_a_10hz_robot_and_publishes_them(tmp_path):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(free_domain()))
    params = tmp_path / "live.yaml"
    params.write_text(f"odometry:\n  ros__parameters:\n    lidar_topics: [{LIDAR}]\n    imu_topic: {IMU}\n"
                      "    sensor_reliability: reliable\n")
    log, robot_log = tmp_path / "salt.stderr", tmp_path / "robot.stdout"
    with open(log, "w") as handle:
        salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "live", "--profile", "live", "--out",
                                 str(tmp_path / "run"), "--params", str(params)], stderr=handle,
                                stdout=subprocess.DEVNULL, env=env)
    with open(robot_log, "w") as handle:
        robot = subprocess.Popen([sys.executable, "-c", ROBOT, str(BAG), LIDAR, IMU], env=env, stdout=handle,
                                 stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: "heard" in robot_log.read_text() or robot.poll() is not None, 480,
                 "the robot to hear the labels back", log)
        salt.send_signal(signal.SIGINT)
        code = salt.wait(timeout=240)
    finally:
        for process in (salt, robot):
            if process.poll() is None:
                process.kill()
                process.wait()
    said = robot_log.read_text()
    sent = int(said.split("sent ")[1].split()[0])
    labels_heard, clouds_heard = (int(v) for v in said.split("heard ")[1].split()[:2])
    stderr = log.read_text()
    assert code == 0, stderr[-3000:]
    assert sent == 20
    assert labels_heard == clouds_heard == sent, said
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["profile"] == "live" and summary["frames_out"] == sent
    assert summary["player_messages"][LIDAR] == sent
    assert summary["latency_ms"]["max"] > 0
    assert "frames labelled" in stderr and "latency p50" in stderr
