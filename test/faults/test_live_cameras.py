"""`salt live --profile batch --cameras TOPIC` on a robot's topics (issue 20): a separate process publishes the
camera demo bag (clouds, IMU, the camera's images and CameraInfo, /tf_static) at 10 Hz; the camera node
takes the camera's mount from the robot's /tf_static and refines every frame; run.json says so."""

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
BAG = Path(__file__).resolve().parents[2] / "bags" / "urban64_camera.mcap"
LIDAR, IMU, IMAGE, INFO = "/lidar/hdl64/points", "/imu", "/camera/front/image_raw", "/camera/front/camera_info"


def _params(tmp_path: Path) -> Path:
    params = tmp_path / "live.yaml"
    params.write_text(f"odometry:\n  ros__parameters:\n    lidar_topics: [{LIDAR}]\n    imu_topic: {IMU}\n"
                      "    sensor_reliability: reliable\n")
    return params


def test_live_batch_graph_refines_every_frame_with_the_robots_camera(tmp_path):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(free_domain()))
    log, robot_log = tmp_path / "salt.stderr", tmp_path / "robot.stdout"
    with open(log, "w") as handle:
        salt = subprocess.Popen([sys.executable, "-m", "salt_bringup.cli", "live", "--profile", "batch", "--out",
                                 str(tmp_path / "run"), "--params", str(_params(tmp_path)), "--cameras", IMAGE],
                                stderr=handle, stdout=subprocess.DEVNULL, env=env)
    try:
        wait_for(lambda: "processes:" in log.read_text() or salt.poll() is not None, 240, "the graph to start", log)
        with open(robot_log, "w") as handle:
            robot = subprocess.Popen([sys.executable, "-m", "salt_bringup.robot_replay", str(BAG), "--topics", LIDAR,
                                      IMU, IMAGE, INFO, "/tf_static", "--wait-s", "90",
                                      "--await", LIDAR, IMAGE, INFO], env=env, stdout=handle,
                                     stderr=subprocess.STDOUT)
        wait_for(lambda: "heard" in robot_log.read_text() or robot.poll() is not None, 480,
                 "the robot to hear the labels back", log)
        salt.send_signal(signal.SIGINT)
        code = salt.wait(timeout=300)
    finally:
        for process in [salt, *([robot] if "robot" in locals() else [])]:
            if process.poll() is None:
                process.kill()
                process.wait()
    stderr = log.read_text()
    assert code == 0, stderr[-3000:]
    sent = int(robot_log.read_text().split("sent ")[1].split()[0])
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert sent == 10
    # the batch graph live: its overload policy may drop a frame (said in run.json); every other is labelled
    assert summary["frames_out"] + summary["frames_dropped"] == sent and summary["frames_out"] >= 8, stderr[-3000:]
    assert [camera["image_topic"] for camera in summary["cameras"]] == [IMAGE]
    used = [frame["cameras"] for frame in summary["frames"]]
    # the robot waits for the cloud subscribers only: the first images (and the mount) may reach the camera node
    # after the first clouds; from the first frame with the camera on, every frame has it, and each frame
    # without it is said in run.json
    first = used.index([IMAGE])
    assert first <= 3 and all(cameras == [IMAGE] for cameras in used[first:]), (used, summary["problems"])
    for frame in range(first):
        assert any(f"frame {frame}" in problem for problem in summary["problems"]), (frame, summary["problems"])


def test_the_live_profile_refuses_cameras_by_name(tmp_path):
    done = subprocess.run([sys.executable, "-m", "salt_bringup.cli", "live", "--out", str(tmp_path / "run"),
                           "--params", str(_params(tmp_path)), "--cameras", IMAGE], capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert done.returncode == 2
    assert "--profile live labels without cameras" in done.stderr and "--profile batch" in done.stderr
