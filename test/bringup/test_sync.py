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
    assert frame.stamp_ns == 0  # the primary's stamp


def test_stopped_sensor_is_reported_and_others_go_on():
    sync = FrameSynchroniser(["/a", "/b"], 50 * MS, max_wait_s=1.0)
    assert sync.add("/a", 0, "a0", now_s=0.0) == []
    assert sync.add("/a", 100 * MS, "a1", now_s=0.1) == []  # /b may only lag: wait
    out = sync.poll(now_s=1.5)  # /b silent for longer than max_wait_s: stalled
    assert [f.missing for f in out] == [["/b"]] * 2
    assert "/b" in sync.stalled and any("sent nothing" in n for n in sync.unmatched)
    (frame,) = sync.add("/a", 200 * MS, "a2", now_s=1.6)  # no more waiting for a stalled sensor
    assert frame.missing == ["/b"]
    sync.add("/b", 300 * MS, "b3", now_s=1.7)
    assert "/b" not in sync.stalled


def test_a_burst_of_one_topic_does_not_split_frames():
    sync = FrameSynchroniser(["/a", "/b"], 50 * MS, max_wait_s=1.0)
    out = []
    for i in range(8):
        out += sync.add("/a", i * 100 * MS, f"a{i}", now_s=0.01 * i)
    for i in range(8):
        out += sync.add("/b", i * 100 * MS, f"b{i}", now_s=0.1 + 0.01 * i)
    assert len(out) == 8 and all(f.missing == [] for f in out)


def test_stopped_primary_does_not_stop_the_others():
    sync = FrameSynchroniser(["/a", "/b"], 50 * MS, max_wait_s=0.5)
    out = []
    for i in range(5):
        if i < 2:
            out += sync.add("/a", i * 100 * MS, f"a{i}", now_s=i)
        out += sync.add("/b", i * 100 * MS, f"b{i}", now_s=i)
    out += sync.flush()
    assert len(out) == 5
    assert [f.missing for f in out[2:]] == [["/a"]] * 3


def test_secondary_before_its_primary_joins_the_same_frame():
    sync = FrameSynchroniser(["/a", "/b", "/c"], 50 * MS)
    assert sync.add("/b", 0, "b0") == []
    assert sync.add("/c", 0, "c0") == []
    (frame,) = sync.add("/a", 0, "a0")
    assert set(frame.clouds) == {"/a", "/b", "/c"}
    assert sync.add("/c", 100 * MS, "c1") == []
    assert sync.add("/b", 100 * MS, "b1") == []
    (frame,) = sync.add("/a", 100 * MS, "a1")
    assert frame.missing == []


def test_far_cloud_starts_its_own_frame_instead_of_being_dropped():
    sync = FrameSynchroniser(["/a", "/b"], 20 * MS)
    frames = sync.add("/a", 0, "a0") + sync.add("/b", 500 * MS, "b-late") + sync.flush()
    assert [sorted(f.clouds) for f in frames] == [["/a"], ["/b"]]


def test_duplicate_cloud_of_one_lidar_makes_a_second_frame():
    sync = FrameSynchroniser(["/a"], 50 * MS)
    first = sync.add("/a", 0, "a0")
    second = sync.add("/a", 0, "a0-again")
    assert len(first) == len(second) == 1
