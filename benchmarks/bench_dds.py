"""What one large message costs in CPU between two processes over Fast DDS: a publisher process sends a
full-size 480 x 360 PseudoImage (1.9 MB) or a 127k-point Scan (6.2 MB, merged + raw cloud) every 20 ms, a
subscriber process takes it (rclpy deserialising to Python, or ``raw`` CDR bytes); each side prints its CPU
(all threads: Python, rclpy, the DDS threads) per message. Prints figures (BENCHMARKS.md, session 5).

    .venv/bin/python benchmarks/bench_dds.py                       # both messages, the profile salt uses
    .venv/bin/python benchmarks/bench_dds.py --profile none        # Fast DDS's defaults
    .venv/bin/python benchmarks/bench_dds.py --messages 300 --raw  # subscriber takes CDR bytes
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _message(kind: str) -> object:
    import numpy as np
    from std_msgs.msg import Header

    from salt_aggregation.merge import MERGED_DTYPE
    from salt_common.pointcloud import structured
    from salt_common.ros_msgs import f32_array, to_ros_pointcloud2, u8_array, u32_array
    from salt_msgs.msg import PseudoImage, Scan

    if kind == "pseudo_image":
        height, width = 360, 480
        msg = PseudoImage()
        msg.rgb.height, msg.rgb.width, msg.rgb.encoding, msg.rgb.step = height, width, "rgb8", 3 * width
        msg.rgb.data = u8_array(np.zeros(height * width * 3, np.uint8))
        msg.voxel_index = u32_array(np.arange(height * width, dtype=np.uint32))
        msg.depth_m = f32_array(np.ones(height * width, np.float32))
        return msg
    n = 127_000
    header = Header(frame_id="base_link")
    merged = np.zeros(n, MERGED_DTYPE)
    raw = structured(x=merged["x"], y=merged["y"], z=merged["z"], intensity=merged["intensity"],
                     ring=merged["ring"], time=merged["time"])
    return Scan(header=header, cloud=to_ros_pointcloud2(merged, header), source_topics=["/lidar/points"],
                source_point_counts=[n], raw_clouds=[to_ros_pointcloud2(raw, header)])


def publisher(kind: str, count: int) -> None:
    import rclpy

    from salt_common.ros_stage import data_qos

    rclpy.init()
    node = rclpy.create_node("bench_dds_pub")
    msg = _message(kind)
    pub = node.create_publisher(type(msg), "/bench_dds", data_qos())
    while pub.get_subscription_count() < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)  # let the reader side match too
    started = _cpu_s()
    for _ in range(count):
        pub.publish(msg)
        time.sleep(0.02)
    print(f"{(_cpu_s() - started) / count * 1e3:.2f}", flush=True)
    pub.wait_for_all_acked()
    time.sleep(1.0)
    rclpy.shutdown()


def subscriber(kind: str, count: int, raw: bool) -> None:
    import rclpy

    from salt_common.ros_stage import data_qos
    from salt_msgs.msg import PseudoImage, Scan

    rclpy.init()
    node = rclpy.create_node("bench_dds_sub")
    received: list[float] = []

    def take(_msg: object) -> None:
        received.append(_cpu_s())

    node.create_subscription(PseudoImage if kind == "pseudo_image" else Scan, "/bench_dds", take, data_qos(),
                             raw=raw)
    deadline = time.monotonic() + 120.0
    while len(received) < count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    per = (received[-1] - received[0]) / max(len(received) - 1, 1) * 1e3 if len(received) > 1 else float("nan")
    print(f"{len(received)} {per:.2f}", flush=True)
    rclpy.shutdown()


def measure(kind: str, count: int, raw: bool, profile: str) -> tuple[str, str]:
    from salt_bringup.domain import DomainLease, ros_environment

    lease = DomainLease()
    try:
        env = ros_environment(lease.domain_id)
        if profile == "none":
            env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
        elif profile != "salt":
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
        this = [sys.executable, os.path.abspath(__file__)]
        sub = subprocess.Popen([*this, "--role", "sub", "--kind", kind, "--messages", str(count),
                                *(["--raw"] if raw else [])], env=env, stdout=subprocess.PIPE, text=True)
        pub = subprocess.run([*this, "--role", "pub", "--kind", kind, "--messages", str(count)], env=env,
                             stdout=subprocess.PIPE, text=True, timeout=300)
        sub_out, _ = sub.communicate(timeout=300)
        return pub.stdout.strip(), sub_out.strip()
    finally:
        lease.release()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=("pub", "sub"), help=argparse.SUPPRESS)
    parser.add_argument("--kind", choices=("pseudo_image", "scan"), help=argparse.SUPPRESS)
    parser.add_argument("--messages", type=int, default=200)
    parser.add_argument("--raw", action="store_true", help="the subscriber takes serialised CDR bytes")
    parser.add_argument("--profile", default="salt",
                        help="'salt' (salt_bringup/config/fastdds.xml), 'none' (Fast DDS defaults) or an XML path")
    args = parser.parse_args()
    if args.role == "pub":
        publisher(args.kind, args.messages)
        return 0
    if args.role == "sub":
        subscriber(args.kind, args.messages, args.raw)
        return 0
    print(f"Fast DDS profile: {args.profile}; {args.messages} messages, one every 20 ms; CPU ms per message "
          f"(all threads of each process){'; subscriber takes raw CDR' if args.raw else ''}")
    for kind, size in (("pseudo_image", "1.9 MB"), ("scan", "6.2 MB")):
        pub, sub = measure(kind, args.messages, args.raw, args.profile)
        taken, sub_ms = sub.split() if sub else ("0", "nan")
        print(f"  {kind:12s} ({size}): publisher {pub} ms, subscriber {sub_ms} ms ({taken} received)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
