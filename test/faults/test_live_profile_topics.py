"""`salt live --profile live` on a robot's topics (issue 17): a separate process publishes the demo bag's
clouds and IMU at the recorded 10 Hz; every cloud sent is labelled (none dropped), the labels go out on
/salt/labels and /salt/labeled_cloud while it runs, and Ctrl-C writes the run folder with the latency."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import free_domain, wait_for
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.faults
BAG = Path(__file__).resolve().parents[2] / "bags" / "urban64.mcap"
LIDAR, IMU = "/lidar/hdl64/points", "/imu"

@pytest.mark.parametrize("labels_only", [False, True], ids=["cloud-listener", "no-cloud-listener"])
def test_live_profile_labels_every_cloud_of_a_10hz_robot_and_publishes_them(tmp_path, labels_only):
    """With no subscriber on /salt/labeled_cloud the node makes no labelled cloud; labels.mcap gets it all the
    same (the writer makes it)."""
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
        robot = subprocess.Popen([sys.executable, "-m", "salt_bringup.robot_replay", str(BAG), "--topics", LIDAR, IMU,
                                  "/tf_static", *(["--labels-only"] if labels_only else [])],
                                 env=env, stdout=handle, stderr=subprocess.STDOUT)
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
    labels_heard, clouds_heard = said.split("heard ")[1].split()[:2]
    labels_heard, clouds_heard = int(labels_heard), (int(labels_heard) if labels_only else int(clouds_heard))
    stderr = log.read_text()
    assert code == 0, stderr[-3000:]
    assert sent == 20
    assert labels_heard == clouds_heard == sent, said
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["profile"] == "live" and summary["frames_out"] == sent
    assert summary["player_messages"][LIDAR] == sent
    assert summary["latency_ms"]["max"] > 0
    assert "frames labelled" in stderr and "latency p50" in stderr
    # no extrinsics given: the LiDAR's mount from the robot's /tf_static, by the clouds' frame id
    assert "topic '/lidar/hdl64/points': frame 'hdl64' at (0.000, 0.000, 1.730) m in 'base_link'" in stderr
    # labels.mcap stores the labelled clouds the node published (their bytes kept): the frames' labels
    sequence = tmp_path / "run" / "semantic_kitti" / "sequences" / "00" / "presegments"
    with AnyReader([tmp_path / "run" / "labels.mcap"]) as reader:
        clouds = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == "/salt/labeled_cloud"])]
    assert len(clouds) == sent
    for index, cloud in enumerate(clouds):
        labels = np.frombuffer(cloud.data, np.uint32).reshape(-1, 5)[:, 4]
        assert (labels == np.fromfile(sequence / f"{index:06d}.label", np.uint32)).all(), index


def test_live_is_the_default_profile_and_warns_about_a_silent_topic(tmp_path):
    """`salt live` (salt graph, no --profile) runs the live profile; a topic nobody publishes is said within
    seconds, and a run that labelled nothing exits 5. Started as a script's background job is (SIGINT
    ignored, which Python's own Ctrl-C handling then leaves ignored), Ctrl-C still stops it."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(free_domain()))
    params = tmp_path / "live.yaml"
    params.write_text("odometry:\n  ros__parameters:\n    lidar_topics: [/lidar/nobody/points]\n"
                      "    sensor_reliability: reliable\n")
    log = tmp_path / "salt.stderr"
    with open(log, "w") as handle:
        salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "live", "--out", str(tmp_path / "run"),
                                 "--params", str(params)], stderr=handle, stdout=subprocess.DEVNULL, env=env,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        wait_for(lambda: "warning: no publisher on '/lidar/nobody/points'" in log.read_text(), 180, "the warning", log)
        salt.send_signal(signal.SIGINT)
        code = salt.wait(timeout=240)
    finally:
        if salt.poll() is None:
            salt.kill()
            salt.wait()
    stderr = log.read_text()
    assert "salt live --profile live" in stderr  # the default profile said at start
    assert code == 5, stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["profile"] == "live" and summary["frames_out"] == 0 and summary["complete"] is False
