"""Sensor subscription QoS: reliable for replays, best effort to match sensor-data publishers."""

import pytest
from rclpy.qos import HistoryPolicy, ReliabilityPolicy

from salt_common.ros_stage import sensor_qos


def test_reliable_and_best_effort_profiles():
    assert sensor_qos("reliable").reliability == ReliabilityPolicy.RELIABLE
    assert sensor_qos("reliable", burst=True).history == HistoryPolicy.KEEP_ALL
    best = sensor_qos("best_effort", burst=True)
    assert best.reliability == ReliabilityPolicy.BEST_EFFORT and best.depth == 1000
    with pytest.raises(ValueError, match="sensor reliability"):
        sensor_qos("sometimes")
