"""Odometry quality against the simulator's ground-truth poses: ATE (RMSE of translation after
aligning the first pose) and KITTI-style relative translation error (% of distance travelled,
averaged over all segments of the given lengths), per bag.

    .venv/bin/python benchmarks/bench_odometry.py bags/urban64.mcap bags/indoor16.mcap bags/campus3.mcap
    .venv/bin/python benchmarks/bench_odometry.py --speed BAG --voxel-sizes 0 1.5   # core: ms/frame, accuracy
    .venv/bin/python benchmarks/bench_odometry.py --node BAG    # the node in-process: its ms/frame
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from salt_common import semantic_kitti as kitti
from salt_common.bag import read_messages
from salt_common.transforms import pose_msg_to_matrix


def ground_truth_poses(bag: Path) -> np.ndarray:
    return np.stack([pose_msg_to_matrix(m.pose) for t, _, _, m in read_messages(bag, ["/gt/pose"])])


def ate_m(estimate: np.ndarray, truth: np.ndarray) -> float:
    truth = np.linalg.inv(truth[0]) @ truth
    estimate = np.linalg.inv(estimate[0]) @ estimate
    return float(np.sqrt(np.mean(np.sum((estimate[:, :3, 3] - truth[:, :3, 3]) ** 2, axis=1))))


def rte_percent(estimate: np.ndarray, truth: np.ndarray, lengths_m: list[float]) -> dict[float, float]:
    """Mean over start frames of |relative translation error| / segment length, per length."""
    steps = np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1)
    travelled = np.concatenate([[0.0], np.cumsum(steps)])
    out = {}
    for length in lengths_m:
        errors = []
        for start in range(len(truth)):
            ends = np.flatnonzero(travelled >= travelled[start] + length)
            if not len(ends):
                break
            end = ends[0]
            true_rel = np.linalg.inv(truth[start]) @ truth[end]
            est_rel = np.linalg.inv(estimate[start]) @ estimate[end]
            error = np.linalg.inv(true_rel) @ est_rel
            errors.append(np.linalg.norm(error[:3, 3]) / length)
        if errors:
            out[length] = 100.0 * float(np.mean(errors))
    return out


def speed(bag: Path, frames: int, voxel_sizes: list[float]) -> None:
    """Median ms/frame of what the odometry node does per frame — decode + merge, KISS-ICP, deskew of
    the published cloud — for each KISS-ICP voxel size side by side on the same decoded frames, with
    the accuracy each one reaches (ATE, RTE@10m) when the bag has ground truth; each voxel size
    also with the gyroscope's rotation prior when the bag has /imu."""
    import time

    from salt_aggregation.imu_prior import GyroIntegrator
    from salt_aggregation.merge import IntensityNormaliser, SourceCloud, merge_clouds
    from salt_aggregation.odometry import Odometry, OdometryConfig
    from salt_bringup.bag_index import summarise_bag
    from salt_common.pointcloud import pointcloud2_to_array

    summary = summarise_bag(bag)
    normaliser = IntensityNormaliser()
    topic = summary.lidar_topics[0]
    merged_frames, merge_ms, stamps = [], [], []
    for index, (_, _, stamp, msg) in enumerate(read_messages(bag, [topic])):
        if index >= frames:
            break
        started = time.process_time()
        merged = merge_clouds([SourceCloud(topic, pointcloud2_to_array(msg, topic), stamp)], summary.extrinsics,
                              normaliser, index).points
        xyz = np.stack([merged["x"], merged["y"], merged["z"]], axis=1)
        merge_ms.append((time.process_time() - started) * 1e3)
        merged_frames.append((xyz, merged["time"]))
        stamps.append(stamp)
    imu_topics = [t for t, ty in summary.topics.items() if ty == "sensor_msgs/msg/Imu"]
    gyro = GyroIntegrator(keep_s=1e6)
    for _, _, stamp, msg in read_messages(bag, imu_topics[:1]) if imu_topics else []:
        gyro.add(stamp, [msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z])
    try:
        truth = ground_truth_poses(bag)[: len(merged_frames)]
    except (KeyError, ValueError):
        truth = None
    print(f"{bag.name}: {len(merged_frames)} frames of ~{int(np.median([len(x) for x, _ in merged_frames]))} "
          f"points; decode + merge {np.median(merge_ms):.1f} ms CPU median")
    variants = [(v, False) for v in voxel_sizes] + ([(v, True) for v in voxel_sizes] if gyro.samples else [])
    for voxel_size, with_imu in variants:
        odometry = Odometry(OdometryConfig(voxel_size_m=voxel_size))
        register_ms, deskew_ms, wall_ms, poses = [], [], [], []
        for index, (xyz, times) in enumerate(merged_frames):
            prior = gyro.rotation_between(stamps[index - 1], stamps[index]) if with_imu and index else None
            wall, cpu = time.perf_counter(), time.process_time()
            pose, _ = odometry.register(xyz, times, prior)
            register_ms.append((time.process_time() - cpu) * 1e3)
            cpu = time.process_time()
            odometry.deskewed(xyz)
            deskew_ms.append((time.process_time() - cpu) * 1e3)
            wall_ms.append((time.perf_counter() - wall) * 1e3)
            poses.append(pose)
        node_ms = np.median(merge_ms) + np.median(register_ms) + np.median(deskew_ms)
        accuracy = ""
        if truth is not None and len(truth) == len(poses) and len(poses) > 1:
            estimate = np.stack(poses)
            rte = rte_percent(estimate, truth, [10.0]).get(10.0, float("nan"))
            accuracy = f"  ATE {ate_m(estimate, truth):.3f} m  RTE@10m {rte:.2f} %"
        label = (f"{voxel_size:g} m" if voxel_size > 0 else "auto (max range / 100)") + (" + IMU" if with_imu else "")
        print(f"  voxel {label:22s} KISS-ICP {np.median(register_ms):5.1f} ms CPU  deskew {np.median(deskew_ms):4.1f}"
              f"  => node core {node_ms:5.1f} ms CPU (wall {np.median(wall_ms):5.1f} without merge){accuracy}")


def node_speed(bag: Path, frames: int) -> None:
    """The odometry node itself, in this process, fed the bag's clouds (and /imu) as rclpy
    messages: median of its own ms/frame (cloud in -> Scan, Odometry, Path out), nothing else
    running in the process, so the figure is the node's cost, not the graph's contention."""
    import os

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu, PointCloud2

    from salt_aggregation.odometry_node import OdometryNode
    from salt_aggregation.sync import PendingFrame
    from salt_bringup.bag_index import summarise_bag
    from salt_common.ros_msgs import stamp_to_ns

    summary = summarise_bag(bag)
    topic = summary.lidar_topics[0]
    imu_topics = [t for t, ty in summary.topics.items() if ty == "sensor_msgs/msg/Imu"]
    rclpy.init(args=["--ros-args", "-p", f"lidar_topics:=['{topic}']", "-p",
                     f"imu_topic:={imu_topics[0] if imu_topics else ''}"])
    try:
        node = OdometryNode()
        count = 0
        for name, _, stamp, raw in read_messages(bag, [topic, *imu_topics[:1]], raw=True):
            if name != topic:
                node.on_imu(deserialize_message(raw, Imu))
                continue
            if count >= frames:
                break
            msg = deserialize_message(raw, PointCloud2)
            node.publish_frame(PendingFrame(stamp_to_ns(msg.header.stamp), {topic: (stamp, msg)}))
            count += 1
        times = node.stage_ms[1:]  # the first frame builds KISS-ICP's map
        print(f"{bag.name}: odometry node, {count} frames: {np.median(times):.1f} ms/frame median "
              f"(p90 {np.percentile(times, 90):.1f}); rotation prior in {node.odometry.prior_frames} frames")
        node.destroy_node()
    finally:
        rclpy.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bags", nargs="+", type=Path)
    parser.add_argument("--lengths", nargs="+", type=float, default=[5.0, 10.0, 20.0])
    parser.add_argument("--speed", action="store_true", help="time the odometry core instead")
    parser.add_argument("--node", action="store_true", help="time the odometry node in this process instead")
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--voxel-sizes", nargs="+", type=float, default=[0.0],
                        help="KISS-ICP voxel sizes to compare with --speed (0 = its own choice)")
    args = parser.parse_args()
    if args.node:
        for bag in args.bags:
            node_speed(bag, args.frames)
        return
    if args.speed:
        for bag in args.bags:
            speed(bag, args.frames, args.voxel_sizes)
        return
    work = Path(tempfile.mkdtemp(prefix="salt-odom-"))
    for bag in args.bags:
        run = work / bag.stem
        subprocess.run([sys.executable, "-m", "salt_bringup.cli", "label", str(bag), "--out", str(run), "--graph",
                        "baseline"], check=True, capture_output=True)
        estimate = kitti.read_poses(run / "semantic_kitti" / "sequences" / "00")
        truth = ground_truth_poses(bag)
        n = min(len(estimate), len(truth))
        travelled = float(np.sum(np.linalg.norm(np.diff(truth[:n, :3, 3], axis=0), axis=1)))
        rte = rte_percent(estimate[:n], truth[:n], args.lengths)
        print(f"{bag.name:16s} frames {n:4d}  path {travelled:6.1f} m  ATE {ate_m(estimate[:n], truth[:n]):.3f} m  "
              + "  ".join(f"RTE@{k:g}m {v:.2f} %" for k, v in rte.items()))


if __name__ == "__main__":
    main()
