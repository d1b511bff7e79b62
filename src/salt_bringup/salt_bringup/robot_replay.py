"""A bag played as a robot would publish it: the recorded CDR bytes of the chosen topics, at the recorded
rate, on their own topic names; then it listens for the labels `salt live` sends back and says how many
it sent and heard (for the live tests and the live soak benchmark).

    python -m salt_bringup.robot_replay BAG --topics /lidar/hdl64/points /imu [--loops N] [--wait-s 240]

Prints ``sent N`` once everything is published (N frames: the clouds of the LiDAR that sent most; a
multi-LiDAR rig's frame is one cloud of each) and ``heard L C`` (PointLabels on /salt/labels, labelled
clouds on /salt/labeled_cloud) when both reached N or the wait ran out. ``--loops N`` plays the bag N times,
each loop's header stamps moved on by the bag's duration (a soak longer than the bag).
"""

from __future__ import annotations

import argparse
import struct
import time
from typing import Any

__all__ = ["main", "shifted"]

TYPES = {"sensor_msgs/msg/PointCloud2": ("sensor_msgs.msg", "PointCloud2"),
         "sensor_msgs/msg/Imu": ("sensor_msgs.msg", "Imu"),
         "sensor_msgs/msg/Image": ("sensor_msgs.msg", "Image"),
         "sensor_msgs/msg/CompressedImage": ("sensor_msgs.msg", "CompressedImage"),
         "sensor_msgs/msg/CameraInfo": ("sensor_msgs.msg", "CameraInfo"),
         "tf2_msgs/msg/TFMessage": ("tf2_msgs.msg", "TFMessage")}  # /tf_static: transient local, published once
HEADER_FIRST = {msgtype for msgtype in TYPES if not msgtype.startswith("tf2_msgs")}


def shifted(store: Any, data: bytes, msgtype: str, shift_ns: int) -> bytes:
    """The message with its header stamp ``shift_ns`` later. Little-endian CDR whose first field is a
    std_msgs/Header (clouds, IMU): the stamp patched in place at bytes 4..12; otherwise a round trip."""
    if data[:2] == b"\x00\x01" and msgtype in HEADER_FIRST:
        sec, nanosec = struct.unpack_from("<iI", data, 4)
        out = bytearray(data)
        struct.pack_into("<iI", out, 4, *divmod(sec * 1_000_000_000 + nanosec + shift_ns, 1_000_000_000))
        return bytes(out)
    msg = store.deserialize_cdr(data, msgtype)
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec + shift_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    return bytes(store.serialize_cdr(msg, msgtype))


def main(argv: list[str] | None = None) -> int:
    import importlib

    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from salt_common import topics as graph_topics
    from salt_common.bag import read_messages
    from salt_common.ros_stage import tf_static_qos
    from salt_common.typestore import get_typestore
    from salt_msgs.msg import PointLabels

    parser = argparse.ArgumentParser(prog="robot_replay", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag")
    parser.add_argument("--topics", nargs="+", required=True)
    parser.add_argument("--loops", type=int, default=1)
    parser.add_argument("--labels-only", action="store_true", help="listen for the labels only, not the labelled "
                        "clouds (no subscriber on /salt/labeled_cloud: `heard L -`)")
    parser.add_argument("--wait-s", type=float, default=240.0, help="how long to wait for salt, and for the labels")
    parser.add_argument("--await", dest="awaited", nargs="+", default=[], help="topics whose subscribers must be "
                        "there before the first message (default: the clouds'; a short bag of images is lost "
                        "whole to a camera node that subscribes a moment later)")
    args = parser.parse_args(argv)
    store = get_typestore()
    rclpy.init()
    node = rclpy.create_node("robot_replay")
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    messages = list(read_messages(args.bag, args.topics, raw=True))
    types = {topic: msgtype for topic, msgtype, _, _ in messages}
    publishers = {}
    for topic, msgtype in types.items():
        module, name = TYPES[msgtype]
        qos = tf_static_qos() if msgtype.startswith("tf2_msgs") else keep_all
        publishers[topic] = node.create_publisher(getattr(importlib.import_module(module), name), topic, qos)
    heard = {"labels": 0, "clouds": 0}
    # counted, not read: raw subscriptions (no message conversion on the machine the labeller shares)
    node.create_subscription(PointLabels, graph_topics.LABELS,
                             lambda _: heard.__setitem__("labels", heard["labels"] + 1), keep_all, raw=True)
    from sensor_msgs.msg import PointCloud2

    if args.labels_only:
        del heard["clouds"]
    else:
        node.create_subscription(PointCloud2, graph_topics.LABELED_CLOUD,
                                 lambda _: heard.__setitem__("clouds", heard["clouds"] + 1), keep_all, raw=True)
    clouds = [t for t, m in types.items() if m == "sensor_msgs/msg/PointCloud2"]
    awaited = args.awaited or clouds
    unknown = sorted(set(awaited) - set(publishers))
    if unknown:
        parser.error(f"--await {' '.join(unknown)}: not among the topics published ({', '.join(sorted(publishers))})")
    deadline = time.monotonic() + args.wait_s
    while any(publishers[t].get_subscription_count() < 1 for t in awaited) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    first_ns, last_ns = messages[0][2], messages[-1][2]
    period_ns = max(last_ns - first_ns, 0) + 100_000_000  # a loop lasts the bag and one frame
    started = time.monotonic()
    sent_per_topic = dict.fromkeys(clouds, 0)
    for loop in range(args.loops):
        shift = loop * period_ns
        for topic, msgtype, log_ns, raw in messages:
            if loop and msgtype.startswith("tf2_msgs"):
                continue  # static transforms once
            due = started + (log_ns - first_ns + shift) / 1e9
            while (remaining := due - time.monotonic()) > 0:  # woken by what it hears, else at the due time
                rclpy.spin_once(node, timeout_sec=remaining)
            data = shifted(store, bytes(raw), msgtype, shift) if shift else bytes(raw)
            publishers[topic].publish(data)
            if topic in sent_per_topic:
                sent_per_topic[topic] += 1
    sent = max(sent_per_topic.values(), default=0)  # frames: one cloud of each LiDAR, one label message back
    print(f"sent {sent}", flush=True)
    deadline = time.monotonic() + args.wait_s
    while min(heard.values()) < sent and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(f"heard {heard['labels']} {heard.get('clouds', '-')}", flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
