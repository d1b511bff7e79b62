"""Do the machine's two vCPUs give two cores' worth to the live profile's kernels? (issue 17, session 12)

The odometry stage (KISS-ICP on the dense drive's clouds) timed alone, then again while Patchwork++ runs
in a loop in another process on the same clouds. On this 2-vCPU machine the odometry took ~2x as long
beside it at one time (22.6 -> 43.0 ms a frame) and 1.05x an hour later: the host schedules the vCPUs as it
likes. A pure Python loop is timed the same way for contrast.

    .venv/bin/python benchmarks/bench_core_sharing.py [--bag BAG] [--frames 60]
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from pathlib import Path

import numpy as np


def clouds(bag: Path, count: int) -> list:
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/PointCloud2"]
        for connection, stamp, raw in reader.messages(connections=connections):
            out.append((connection.topic, stamp, reader.deserialize(raw, connection.msgtype)))
            if len(out) == count:
                break
    return out


def odometry_ms(frames: list) -> float:
    """Median odometry-stage time of the frames, ms (the live profile's KISS-ICP settings)."""
    from salt_aggregation.sync import PendingFrame
    from salt_bringup.composed import node_values, odometry_stage

    stage = odometry_stage(node_values({"odometry": {"lidar_topics": [frames[0][0]]}}, "odometry",
                                       "salt_aggregation.odometry_node"))
    config = stage.odometry.config
    config.threads, config.convergence, config.points_per_voxel = 1, 3e-3, 5
    config.prevoxel_m = 0.5 * config.map_voxel_m
    times = []
    for topic, stamp, msg in frames:
        started = time.perf_counter()
        stage.push(PendingFrame(stamp_ns=stamp, clouds={topic: (stamp, msg)}))
        times.append((time.perf_counter() - started) * 1e3)
    return float(np.median(times[3:]))


def python_loop_s() -> float:
    started, total = time.perf_counter(), 0
    for i in range(3_000_000):
        total += i
    return time.perf_counter() - started


def patchwork_loop(bag: str, count: int, ready: multiprocessing.Event, stop: multiprocessing.Event) -> None:
    from salt_bringup.composed import node_values
    from salt_common.pointcloud import pointcloud2_to_array, xyz_of
    from salt_ground.ground_split import GroundSplitter
    from salt_ground.ground_stages import split_config

    splitter = GroundSplitter(split_config(node_values({}, "ground_split", "salt_ground.ground_split_node")))
    xyz = [xyz_of(pointcloud2_to_array(msg, topic)) for topic, _, msg in clouds(Path(bag), count)]
    splitter.classify(xyz[0])
    ready.set()
    while not stop.is_set():
        for cloud in xyz:
            splitter.classify(cloud)


def python_spin(ready: multiprocessing.Event, stop: multiprocessing.Event) -> None:
    ready.set()
    while not stop.is_set():
        python_loop_s()


def beside(target, args: tuple, measure):
    """``measure()`` while ``target(*args, ready, stop)`` runs its loop in a spawned process."""
    context = multiprocessing.get_context("spawn")
    ready, stop = context.Event(), context.Event()
    process = context.Process(target=target, args=(*args, ready, stop), daemon=True)
    process.start()
    if not ready.wait(300):
        raise SystemExit("the loop in the other process did not start")
    try:
        return measure()
    finally:
        stop.set()
        process.join(30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, default=Path("/tmp/bl/urban_100_s11.mcap"),
                        help="a dense drive (salt sim --scenario urban --lidar hdl64 --frames 100 --seed 11)")
    parser.add_argument("--frames", type=int, default=60)
    args = parser.parse_args()
    frames = clouds(args.bag, args.frames)
    alone = odometry_ms(frames)
    shared = beside(patchwork_loop, (str(args.bag), 20), lambda: odometry_ms(frames))
    alone_again = odometry_ms(frames)
    loop_alone = python_loop_s()
    loop_shared = beside(python_spin, (), python_loop_s)
    print(f"odometry (KISS-ICP) a frame: alone {alone:.1f} ms (again after: {alone_again:.1f}), beside a "
          f"Patchwork++ loop in another process {shared:.1f} ms ({2 * shared / (alone + alone_again):.2f}x)")
    print(f"a pure Python loop: alone {loop_alone:.3f} s, beside another one {loop_shared:.3f} s "
          f"({loop_shared / loop_alone:.2f}x)")


if __name__ == "__main__":
    main()
