"""robot_replay's later loops move each message's header stamp on: patched in the CDR bytes, the same bytes
a deserialise / serialise round trip gives."""

from pathlib import Path

from salt_bringup.robot_replay import shifted
from salt_common.bag import read_messages
from salt_common.typestore import get_typestore

BAGS = Path(__file__).resolve().parents[2] / "bags"


def round_trip(store, data: bytes, msgtype: str, shift_ns: int) -> bytes:
    msg = store.deserialize_cdr(data, msgtype)
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec + shift_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    return bytes(store.serialize_cdr(msg, msgtype))


def test_shifted_stamps_are_the_round_trips_bytes():
    store = get_typestore()
    seen = set()
    for _topic, msgtype, _, raw in read_messages(BAGS / "urban64_camera.mcap", None, raw=True):
        if msgtype.startswith("tf2_msgs") or msgtype in seen:
            continue
        seen.add(msgtype)
        for shift_ns in (2_100_000_000, 999_999_999):  # whole seconds and a nanosecond carry
            moved = shifted(store, bytes(raw), msgtype, shift_ns)
            assert moved == round_trip(store, bytes(raw), msgtype, shift_ns), msgtype
            assert store.deserialize_cdr(moved, msgtype).header.stamp != store.deserialize_cdr(
                bytes(raw), msgtype).header.stamp
    assert {"sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/Imu", "sensor_msgs/msg/Image"} <= seen, seen
