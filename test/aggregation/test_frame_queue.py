"""The odometry node's frame queue and in-flight window (pure core, no rclpy)."""

import pytest

from salt_aggregation.frame_queue import (
    DroppedFrame,
    FrameQueue,
    InFlightWindow,
)
from salt_aggregation.sync import PendingFrame

TOPICS = ("/lidar/front/points", "/lidar/rear/points")


def frame(stamp_ns: int, topics: tuple[str, ...] = TOPICS) -> PendingFrame:
    return PendingFrame(stamp_ns, {t: (stamp_ns, object()) for t in topics})


def test_drop_oldest_keeps_the_newest_and_counts_every_drop():
    queue = FrameQueue("drop_oldest", max_frames=3)
    dropped = queue.push(frame(s) for s in range(5))
    assert [d.stamp_ns for d in dropped] == [0, 1]
    assert queue.dropped == 2 and len(queue) == 3 and not queue.over_limit
    assert [queue.pop().stamp_ns for _ in range(3)] == [2, 3, 4]
    assert dropped[0].topics == tuple(sorted(TOPICS))
    assert "max_queued_frames 3" in dropped[1].reason and "2 dropped so far" in dropped[1].reason
    assert queue.push([frame(9)]) == [] and queue.dropped == 2  # room again: nothing more dropped


def test_block_never_drops_and_says_when_over_the_limit():
    queue = FrameQueue("block", max_frames=2)
    assert queue.push(frame(s) for s in range(5)) == []
    assert queue.dropped == 0 and len(queue) == 5 and queue.over_limit
    while queue.over_limit:
        queue.pop()
    assert len(queue) == 2 and queue.head.stamp_ns == 3


def test_bad_policy_or_limit_is_refused():
    with pytest.raises(ValueError, match="drop_newest"):
        FrameQueue("drop_newest", 4)
    with pytest.raises(ValueError, match="at least 1"):
        FrameQueue("drop_oldest", 0)


def test_the_log_line_of_a_dropped_frame_names_its_stamp_topics_and_reason():
    notice = DroppedFrame(1_700_000_000_123_456_789, TOPICS, "overload_policy drop_oldest: 9 frames waiting").notice()
    assert notice.startswith("skipped frame stamped 1700000000123456789 ns") and "'/lidar/front/points'" in notice
    assert notice.endswith("by odometry: overload_policy drop_oldest: 9 frames waiting")


def test_in_flight_window_holds_until_acknowledged():
    window = InFlightWindow(max_frames=2, timeout_s=5.0)
    for _ in range(2):
        assert window.allows(0.0)
        window.sent()
    assert not window.allows(1.0) and window.in_flight() == 2
    window.acknowledged(0, 2.0)
    assert window.allows(2.0)
    window.sent()
    # Frame 1 lost further down: acknowledging frame 2 frees both, the window does not shrink for good.
    window.acknowledged(2, 3.0)
    assert window.in_flight() == 0 and window.allows(3.0)
    window.acknowledged(1, 3.0)  # a late, older acknowledgement changes nothing
    assert window.acked_through == 2


def test_in_flight_window_lets_one_frame_through_after_the_timeout():
    window = InFlightWindow(max_frames=1, timeout_s=5.0)
    window.sent()
    assert not window.allows(10.0)
    assert not window.allows(14.0)
    assert window.allows(15.5) and window.timeouts == 1
    window.sent()
    assert not window.allows(16.0)  # the next one waits a whole timeout again
    assert not window.allows(20.0)
    assert window.allows(21.5) and window.timeouts == 2


def test_no_window_limit_always_allows():
    window = InFlightWindow(max_frames=0)
    for _ in range(100):
        window.sent()
    assert window.allows(0.0)
