"""`salt live` on a robot's topics (issue 19, item 4), pure parts: the domain it joins, the sensor QoS
it subscribes with, the warnings about configured topics nobody publishes."""

from __future__ import annotations

import pytest

from salt_bringup.domain import live_domain_id
from salt_bringup.monitor import TopicWatch, choose_sensor_reliability
from salt_bringup.progress import ProgressBar


def test_live_joins_the_exported_domain_and_domain_id_wins():
    assert live_domain_id(None, {"ROS_DOMAIN_ID": "17"}) == 17
    assert live_domain_id(42, {"ROS_DOMAIN_ID": "17"}) == 42
    assert live_domain_id(None, {}) is None  # a free one
    assert live_domain_id(None, {"ROS_DOMAIN_ID": " "}) is None
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
        live_domain_id(None, {"ROS_DOMAIN_ID": "robot"})


def test_sensor_qos_follows_the_publishers():
    assert choose_sensor_reliability({"/a": ["reliable"], "/b": ["reliable"]}) == "reliable"
    # a driver with the sensor-data QoS: a reliable subscription would never receive from it
    assert choose_sensor_reliability({"/a": ["reliable"], "/b": ["best_effort"]}) == "best_effort"
    # nobody yet: best effort also matches a reliable publisher that comes later
    assert choose_sensor_reliability({"/a": []}) == "best_effort"
    assert choose_sensor_reliability({"/a": ["reliable"], "/b": []}) == "best_effort"


class FakeGraph:
    def __init__(self) -> None:
        self.publishers: dict[str, list[str]] = {}

    def __call__(self, topic: str) -> list[str]:
        return self.publishers.get(topic, [])


def test_a_topic_without_publisher_is_warned_about_soon_and_again_later():
    graph = FakeGraph()
    watch = TopicWatch(["/lidar/a/points", "/lidar/b/points"], "best_effort", graph, domain_id=7,
                       started=0.0, first_after_s=3.0, repeat_s=30.0)
    assert watch.check(1.0) == []  # discovery takes a moment
    graph.publishers["/lidar/a/points"] = ["best_effort"]
    first = watch.check(3.5)
    assert len(first) == 1 and "/lidar/b/points" in first[0] and "no publisher" in first[0]
    assert "ROS_DOMAIN_ID 7" in first[0]
    assert watch.check(10.0) == []  # not on every poll
    assert len(watch.check(34.0)) == 1  # but again while it lasts
    graph.publishers["/lidar/b/points"] = ["reliable"]
    assert watch.check(70.0) == []


def test_a_best_effort_publisher_under_a_reliable_subscription_is_named():
    graph = FakeGraph()
    graph.publishers["/lidar/a/points"] = ["best_effort"]
    watch = TopicWatch(["/lidar/a/points"], "reliable", graph, domain_id=0, started=0.0)
    (warning,) = watch.check(5.0)
    assert "incompatible QoS" in warning and "sensor_reliability" in warning and "best_effort" in warning


def test_live_progress_shows_frames_and_rate_without_a_total():
    import io

    bar = ProgressBar(0, stream=io.StringIO())
    bar.done = 12
    line = bar.line(bar.started + 4.0)
    assert "12 frames" in line and "3.0 fr/s" in line and "ETA" not in line and "/0" not in line


def test_the_bar_never_shows_more_done_than_in_total():
    import io

    bar = ProgressBar(10, stream=io.StringIO())  # the estimate: the busiest LiDAR's clouds
    bar.done = 20
    line = bar.line(bar.started + 10.0)
    assert "20/20 frames" in line and "-" not in line.split("ETA")[1]


def test_live_keeps_an_exported_discovery_range_a_replay_does_not(monkeypatch):
    from salt_bringup.domain import ros_environment

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")  # the driver is on the robot's other computer
    assert ros_environment(7, live=True)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert ros_environment(7)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE")
    assert ros_environment(7, live=True)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
