"""Grouping the clouds of several LiDARs into frames."""

from salt_aggregation.sync import FrameSynchroniser

MS = 1_000_000


def test_single_lidar_releases_each_cloud_at_once():
    sync = FrameSynchroniser(["/a"], 50 * MS)
    assert [f.stamp_ns for f in sync.add("/a", 0, "c0")] == [0]
    assert [f.stamp_ns for f in sync.add("/a", 100 * MS, "c1")] == [100 * MS]


def test_two_lidars_wait_for_each_other():
    sync = FrameSynchroniser(["/a", "/b"], 50 * MS)
    assert sync.add("/a", 0, "a0") == []
    (frame,) = sync.add("/b", 10 * MS, "b0")
    assert set(frame.clouds) == {"/a", "/b"} and frame.missing == []


def test_stopped_sensor_is_reported_and_others_go_on():
    sync = FrameSynchroniser(["/a", "/b"], 50 * MS, max_pending_frames=2)
    out = []
    for i in range(4):
        out += sync.add("/a", i * 100 * MS, f"a{i}")
    assert [f.stamp_ns for f in out] == [0, 100 * MS]
    assert all(f.missing == ["/b"] for f in out)
    rest = sync.flush()
    assert len(rest) == 2 and rest[0].missing == ["/b"]


def test_late_cloud_without_frame_is_reported_not_lost_silently():
    sync = FrameSynchroniser(["/a", "/b"], 20 * MS)
    sync.add("/a", 0, "a0")
    sync.add("/b", 500 * MS, "b-late")  # could still belong to a primary cloud at 500 ms
    assert not sync.unmatched
    sync.add("/a", 600 * MS, "a1")
    assert any("matches no frame" in note for note in sync.unmatched)


def test_secondary_before_its_primary_is_held_not_dropped():
    sync = FrameSynchroniser(["/a", "/b", "/c"], 50 * MS)
    assert sync.add("/b", 0, "b0") == []
    assert sync.add("/c", 0, "c0") == []
    (frame,) = sync.add("/a", 0, "a0")
    assert set(frame.clouds) == {"/a", "/b", "/c"} and not sync.unmatched
    assert sync.add("/c", 100 * MS, "c1") == []
    assert sync.add("/b", 100 * MS, "b1") == []
    (frame,) = sync.add("/a", 100 * MS, "a1")
    assert frame.missing == [] and not sync.unmatched


def test_late_cloud_after_stream_end_is_reported():
    sync = FrameSynchroniser(["/a", "/b"], 50 * MS)
    sync.add("/b", 900 * MS, "b-stray")
    assert sync.flush() == []
    assert any("after the last frame" in note for note in sync.unmatched)
