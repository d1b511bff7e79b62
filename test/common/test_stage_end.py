"""salt_common.ros_stage.StageEnd on a stand-in node (no rclpy.init, no DDS)."""

from __future__ import annotations

from typing import Any

import pytest

from salt_common.ros_stage import StageEnd, StageReport, median_ms
from salt_msgs.msg import StreamEnd


class _Clock:
    def now(self) -> Any:
        return self

    def to_msg(self) -> Any:
        from builtin_interfaces.msg import Time

        return Time(sec=7)


class _Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text: str) -> None:
        self.lines.append(("info", text))

    def error(self, text: str) -> None:
        self.lines.append(("error", text))


class _Publisher:
    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.sent: list[StreamEnd] = []

    def publish(self, msg: StreamEnd) -> None:
        self.sent.append(msg)


class FakeNode:
    """Just what StageEnd calls on an rclpy Node."""

    def __init__(self) -> None:
        self.logger = _Logger()
        self.publishers: list[_Publisher] = []
        self.end_callbacks: dict[str, Any] = {}
        self.timer_periods: list[float] = []

    def get_name(self) -> str:
        return "fake_stage"

    def get_clock(self) -> _Clock:
        return _Clock()

    def get_logger(self) -> _Logger:
        return self.logger

    def create_publisher(self, msg_type: type, topic: str, qos: Any) -> _Publisher:
        assert msg_type is StreamEnd
        self.publishers.append(_Publisher(topic))
        return self.publishers[-1]

    def create_subscription(self, msg_type: type, topic: str, callback: Any, qos: Any) -> None:
        assert msg_type is StreamEnd
        self.end_callbacks[topic] = callback

    def create_timer(self, period_s: float, callback: Any) -> None:
        self.timer_periods.append(period_s)


def announcement(frames_sent: int, counts: dict[str, int] | None = None) -> StreamEnd:
    counts = counts or {}
    return StreamEnd(sender="upstream", frames_sent=frames_sent, topics=list(counts), counts=list(counts.values()))


def make_stage(node: FakeNode, inputs: list[str], timeout_s: float = 30.0, frames: int | None = None,
               missing_noun: str | None = None) -> tuple[StageEnd, list[int]]:
    calls: list[int] = []

    def finish() -> StageReport:
        calls.append(1)
        return StageReport(4, "end of stream after 4 scans", [1.0, 3.0, 2.0], frames=frames)

    return StageEnd(node, inputs, "/out", timeout_s, finish, missing_noun=missing_noun), calls


def test_flushes_once_every_announced_message_is_in() -> None:
    node = FakeNode()
    stage, calls = make_stage(node, ["/in"])
    assert set(node.end_callbacks) == {"/in/end"} and [p.topic for p in node.publishers] == ["/out/end"]
    assert node.timer_periods == [0.2]
    stage.count("/in", 3)
    assert not stage.check()  # nothing announced yet
    node.end_callbacks["/in/end"](announcement(9, {"/in": 4}))  # the topic's own count wins over frames_sent
    assert not stage.check() and not calls
    stage.count("/in")
    assert stage.check() and calls == [1]
    assert not stage.check() and calls == [1]  # only once
    (end,) = node.publishers[0].sent
    assert (end.sender, end.frames_sent, list(end.topics), list(end.counts)) == ("fake_stage", 4, ["/out"], [4])
    assert end.reason == "end_of_stream" and end.stage_ms_median == 2.0 and end.header.stamp.sec == 7
    assert node.logger.lines == [("info", "end of stream after 4 scans")]


def test_timeout_reports_what_never_arrived() -> None:
    node = FakeNode()
    stage, calls = make_stage(node, ["/in"], timeout_s=0.0, missing_noun="scans")
    stage.count("/in", 2)
    node.end_callbacks["/in/end"](announcement(5))  # topic not named: frames_sent counts
    assert stage.check() and calls == [1]
    assert node.logger.lines == [("error", "end of stream: 3 scans of '/in' never arrived"),
                                 ("info", "end of stream after 4 scans")]


def test_timeout_without_noun_logs_only_the_summary() -> None:
    node = FakeNode()
    stage, _ = make_stage(node, ["/in"], timeout_s=0.0)
    node.end_callbacks["/in/end"](announcement(5))
    assert stage.check()
    assert node.logger.lines == [("info", "end of stream after 4 scans")]


def test_join_waits_for_every_input_and_frames_override() -> None:
    node = FakeNode()
    stage, calls = make_stage(node, ["/a", "/b"], timeout_s=0.0, frames=2)
    node.end_callbacks["/a/end"](announcement(0, {"/a": 0}))
    assert not stage.check()  # '/b' has not announced: even a zero timeout does not flush
    node.end_callbacks["/b/end"](announcement(0, {"/b": 0}))
    assert stage.check() and calls == [1]
    (end,) = node.publishers[0].sent
    assert end.frames_sent == 2 and list(end.counts) == [4]


@pytest.mark.parametrize(("times", "median"), [([], 0.0), ([5.0], 5.0), ([1.0, 2.0, 9.0, 4.0], 3.0)])
def test_median_ms(times: list[float], median: float) -> None:
    assert median_ms(times) == median
