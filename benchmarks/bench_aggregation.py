"""Superframes: ms/frame of the streaming SuperframeBuilder (sn = 7, 0.2 m voxels).

    .venv/bin/python benchmarks/bench_aggregation.py [--frames 40] [--no-sim] [--no-msg] [--no-nodes]

Inputs: the real KITTI scans (/work/shared/data/kitti-00-real, ~124k points; the three scans
cycled with the vehicle moving 0.86 m per frame, as recorded) and a simulated urban HDL-64
drive (salt_sim, ground-truth poses). Object points come from the ground split, as in the
node graph. Reported: median and 90th percentile ms per push (each push after the first
floor(sn/2) frames completes one superframe), object points and voxels per superframe,
keyframes, and the cost of building the salt_msgs/Superframe message (rclpy). Then the
ground_split, ground_cluster and superframe nodes run in one process on KITTI Scans and
report their median callback time (message in -> message out) through their StreamEnd.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _package in ("salt_common", "salt_ground", "salt_aggregation", "salt_sim"):
    sys.path.insert(0, str(ROOT / "src" / _package))

from salt_aggregation.superframe import SuperframeBuilder, SuperframeConfig  # noqa: E402
from salt_common.wire import POINT_OBJECT  # noqa: E402
from salt_ground.ground_split import GroundSplitConfig, GroundSplitter  # noqa: E402

KITTI_DIR = Path("/work/shared/data/kitti-00-real/velodyne")


def kitti_stream(n_frames: int):
    scans = [np.fromfile(p, dtype=np.float32).reshape(-1, 4) for p in sorted(KITTI_DIR.glob("*.bin"))]
    if not scans:
        return
    splitter = GroundSplitter(GroundSplitConfig(sensor_height_m=1.73))
    labels = [splitter.classify(s[:, :3]) for s in scans]
    for index in range(n_frames):
        pose = np.eye(4)
        pose[0, 3] = 0.86 * index
        scan = scans[index % len(scans)]
        yield index, pose, scan[:, :3], scan[:, 3], labels[index % len(scans)] == POINT_OBJECT


def sim_stream(n_frames: int):
    from salt_sim.simulate import simulate

    splitter = GroundSplitter(GroundSplitConfig(beams=64, sensor_height_m=0.0))
    for frame in simulate("urban", "hdl64", n_frames, imu=False):
        sensor = frame.sensors[0]
        local = np.stack([sensor.points[c] for c in "xyz"], 1).astype(np.float64)
        xyz = (local @ sensor.extrinsic[:3, :3].T + sensor.extrinsic[:3, 3]).astype(np.float32)
        intensity = sensor.points["intensity"] / max(float(np.percentile(sensor.points["intensity"], 99)), 1e-6)
        yield frame.index, frame.pose, xyz, np.clip(intensity, 0, 1), splitter.classify(xyz) == POINT_OBJECT


def run(name: str, stream, with_msg: bool) -> None:
    frames = list(stream)  # generate first: time the builder only
    if not frames:
        print(f"{name}: no input")
        return
    builder = SuperframeBuilder(SuperframeConfig(window_frames=7, voxel_size_m=0.2))
    to_message = None
    if with_msg:
        try:
            from builtin_interfaces.msg import Time  # noqa: F401
            from std_msgs.msg import Header

            from salt_aggregation.superframe_node import to_message
        except ImportError as error:
            print(f"(message timing left out: {error})")
    push_s, msg_s, points, voxels, keyframes, buffered = [], [], [], [], 0, 0
    for index, pose, xyz, intensity, is_object in frames:
        started = time.perf_counter()
        out = builder.push(index, pose, xyz, intensity, is_object, meta=Header() if to_message else None)
        elapsed = time.perf_counter() - started
        buffered = max(buffered, builder.buffered_frames)
        if out:
            push_s.append(elapsed)
        for superframe in out:
            points.append(int(superframe.voxels.count.sum()))
            voxels.append(len(superframe.voxels.count))
            keyframes += int(superframe.is_keyframe)
            if to_message is not None:
                started = time.perf_counter()
                to_message(superframe)
                msg_s.append(time.perf_counter() - started)
    tail = builder.flush()
    keyframes += sum(int(s.is_keyframe) for s in tail)
    line = (f"{name}: {len(frames)} frames of ~{np.mean([len(f[2]) for f in frames]):.0f} pts; superframe "
            f"median {np.median(push_s) * 1e3:.1f} ms, min {np.min(push_s) * 1e3:.1f} ms, "
            f"p90 {np.percentile(push_s, 90) * 1e3:.1f} ms; "
            f"{np.mean(points):.0f} object pts -> {np.mean(voxels):.0f} voxels per superframe; "
            f"{keyframes} keyframes; at most {buffered} frames buffered")
    if msg_s:
        line += f"; Superframe message {np.median(msg_s) * 1e3:.1f} ms"
    print(line)


def run_nodes(n_frames: int) -> None:
    """The three stage nodes in one process on KITTI Scans: each node's median callback ms
    (message in -> message out, conversions included), as its StreamEnd reports it."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    sys.path.insert(0, str(ROOT / "src" / "salt_bringup"))
    from salt_aggregation.merge import MERGED_DTYPE
    from salt_aggregation.superframe_node import SuperframeNode
    from salt_bringup.domain import DomainLease
    from salt_common.ros_msgs import matrix_to_pose, to_ros_pointcloud2
    from salt_common.ros_stage import control_qos, data_qos
    from salt_ground.ground_cluster_node import GroundClusterNode
    from salt_ground.ground_split_node import GroundSplitNode
    from salt_msgs.msg import Scan, StreamEnd

    scans = [np.fromfile(p, dtype=np.float32).reshape(-1, 4) for p in sorted(KITTI_DIR.glob("*.bin"))]
    if not scans:
        print("nodes: no KITTI scans")
        return
    lease = DomainLease()
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    try:
        stages = [GroundSplitNode(context=context, parameter_overrides=[Parameter("sensor_height_m", value=1.73)]),
                  GroundClusterNode(context=context), SuperframeNode(context=context)]
        probe = Node("bench_probe", context=context)
        ends: dict[str, StreamEnd] = {}
        scan_pub = probe.create_publisher(Scan, "/salt/scan", data_qos(50))
        end_pub = probe.create_publisher(StreamEnd, "/salt/scan/end", control_qos())
        for topic in ("/salt/scan_split/end", "/salt/ground_labels/end", "/salt/superframe/end"):
            probe.create_subscription(StreamEnd, topic, lambda m, t=topic: ends.__setitem__(t, m), control_qos())
        executor = SingleThreadedExecutor(context=context)
        for node in [*stages, probe]:
            executor.add_node(node)
        deadline = time.monotonic() + 20
        while scan_pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for index in range(n_frames):
            scan_xyzi = scans[index % len(scans)]
            points = np.zeros(len(scan_xyzi), MERGED_DTYPE)
            for axis, name in enumerate(("x", "y", "z", "intensity")):
                points[name] = scan_xyzi[:, axis]
            points["point_index"] = np.arange(len(points))
            pose = np.eye(4)
            pose[0, 3] = 0.86 * index
            scan = Scan(frame_index=index, pose_valid=True)
            scan.header.frame_id = "base_link"
            scan.cloud = to_ros_pointcloud2(points, scan.header)
            scan.pose = matrix_to_pose(pose)
            scan_pub.publish(scan)
            for _ in range(20):  # let the stages keep up: depth-50 queues, no loss either way
                executor.spin_once(timeout_sec=0.0)
        end_pub.publish(StreamEnd(sender="bench", frames_sent=n_frames, topics=["/salt/scan"], counts=[n_frames]))
        deadline = time.monotonic() + 120
        while len(ends) < 3 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for topic, msg in sorted(ends.items()):
            print(f"node {msg.sender:15s} -> {topic[:-4]:20s} {msg.frames_sent} msgs, "
                  f"median {msg.stage_ms_median:.1f} ms per input scan")
        for node in [*stages, probe]:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        lease.release()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--no-sim", action="store_true", help="KITTI only (no salt_sim)")
    parser.add_argument("--no-msg", action="store_true", help="leave out the rclpy message timing")
    parser.add_argument("--no-nodes", action="store_true", help="leave out the in-process node run")
    args = parser.parse_args(argv)
    print(f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    run("KITTI real", kitti_stream(args.frames), not args.no_msg)
    if not args.no_sim:
        try:
            run("sim urban hdl64", sim_stream(args.frames), not args.no_msg)
        except ImportError as error:
            print(f"salt_sim not importable ({error}): simulator figures left out")
    if not args.no_nodes:
        run_nodes(args.frames)
    return 0


if __name__ == "__main__":
    sys.exit(main())
