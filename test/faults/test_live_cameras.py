"""`salt live --cameras TOPIC` (issue 20): the live profile refuses cameras by name (the camera mode is the batch
profile's). The batch graph on a robot's camera topics has no end-to-end test yet (see the session-10 note)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.faults
LIDAR, IMU, IMAGE = "/lidar/hdl64/points", "/imu", "/camera/front/image_raw"


def _params(tmp_path: Path) -> Path:
    params = tmp_path / "live.yaml"
    params.write_text(f"odometry:\n  ros__parameters:\n    lidar_topics: [{LIDAR}]\n    imu_topic: {IMU}\n"
                      "    sensor_reliability: reliable\n")
    return params


def test_the_live_profile_refuses_cameras_by_name(tmp_path):
    done = subprocess.run([sys.executable, "-m", "salt_bringup.cli", "live", "--out", str(tmp_path / "run"),
                           "--params", str(_params(tmp_path)), "--cameras", IMAGE], capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert done.returncode == 2
    assert "--profile live labels without cameras" in done.stderr and "--profile batch" in done.stderr
