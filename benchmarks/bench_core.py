"""What the SALT graph's stages cost without the graph: the pure-core pipeline in one process, alone
and time-sliced with a competing process on the same core, and rclpy's (de)serialisation of the
graph's biggest messages. Prints figures (BENCHMARKS.md, "Why 5 frames/s is out of reach").

    .venv/bin/python benchmarks/bench_core.py                 # 12 full-resolution urban frames, 480 x 360
    .venv/bin/python benchmarks/bench_core.py --frames 24 --width 640 --height 480

The core run is ``salt_bringup.composed.label_frames`` (the graph's own stage cores after the odometry:
ground split, ground regions, superframes, renders of a fixed 8-camera rig, bi-level DBSCAN prompts,
watershed, Algorithm 2, 4D NMS, smoothing, labels; segmentation on a second thread): ground-truth
poses, no camera optimiser, no nodes.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

# the graph gives every node one BLAS thread; so does this benchmark (before numpy loads BLAS: with two
# threads fighting over the cores the pipeline costs ~1.3x more)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np

STREAMER = ("import numpy as np, time\n"  # a memory-streaming competitor: 64 MB read and written per pass
            "a = np.random.random(8_000_000)\n"
            "end = time.time() + float(__import__('sys').argv[1])\n"
            "while time.time() < end:\n"
            "    a = (a * 1.0001)[::-1].copy()\n")


def core_ms_per_frame(frames: list, width: int, height: int, repeats: int) -> float:
    """Best of ``repeats`` passes: CPU ms per frame of the composed stages (first pass warms numba)."""
    from salt_bringup.composed import label_frames

    config = {"pseudo_camera": {"image_width_px": width, "image_height_px": height, "optimise": False}}
    inputs = [(i, x[:, :3], x[:, 3], pose) for i, x, pose in frames]
    label_frames(iter(inputs[:3]), config)
    best = float("inf")
    for _ in range(repeats):
        started = time.process_time()
        out = label_frames(iter(inputs), config)
        assert len(out) == len(inputs)
        best = min(best, (time.process_time() - started) / len(inputs) * 1e3)
    return best


def serialisation_ms() -> dict[str, tuple[float, float, float]]:
    """(MB, serialise ms, deserialise ms) of a full-resolution Scan (merged cloud + the raw cloud) and
    of one 480 x 360 PseudoImage, as rclpy does them on publish / take (median of 20)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Header

    from salt_aggregation.merge import MERGED_DTYPE
    from salt_common.pointcloud import structured
    from salt_common.ros_msgs import f32_array, to_ros_pointcloud2, u8_array, u32_array
    from salt_msgs.msg import PseudoImage, Scan

    n = 127_000
    points = np.zeros(n, MERGED_DTYPE)
    points["x"] = np.random.default_rng(0).random(n)
    raw = structured(x=points["x"], y=points["y"], z=points["z"], intensity=points["intensity"],
                     ring=points["ring"], time=points["time"])
    header = Header(frame_id="base_link")
    scan = Scan(header=header, cloud=to_ros_pointcloud2(points, header), raw_clouds=[to_ros_pointcloud2(raw, header)])
    image = PseudoImage()
    image.rgb.data = u8_array(np.zeros(480 * 360 * 3, np.uint8))
    image.voxel_index = u32_array(np.zeros(480 * 360, np.uint32))
    image.depth_m = f32_array(np.zeros(480 * 360, np.float32))

    def median_ms(action) -> float:
        action()
        times = []
        for _ in range(20):
            started = time.process_time()
            action()
            times.append((time.process_time() - started) * 1e3)
        return float(np.median(times))

    out = {}
    cases = (("Scan (merged + raw cloud)", scan, Scan), ("PseudoImage 480 x 360", image, PseudoImage))
    for name, message, kind in cases:
        data = serialize_message(message)
        out[name] = (len(data) / 1e6, median_ms(lambda m=message: serialize_message(m)),
                     median_ms(lambda d=data, k=kind: deserialize_message(d, k)))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--width", type=int, default=480)
    parser.add_argument("--height", type=int, default=360)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--no-contention", action="store_true", help="skip the pinned runs")
    args = parser.parse_args()

    from salt_sim.bag_output import merged_scan
    from salt_sim.simulate import simulate

    frames = [(f.index, merged_scan(f)[0], f.pose) for f in simulate("urban", "hdl64", args.frames, args.seed)]
    points = int(np.median([len(x) for _, x, _ in frames]))
    print(f"urban hdl64, {len(frames)} frames of ~{points} points, pseudo-images {args.width} x {args.height}")
    print(f"  pure-core pipeline, one process: {core_ms_per_frame(frames, args.width, args.height, args.repeats):.0f} "
          "ms CPU per frame")
    if not args.no_contention and hasattr(os, "sched_setaffinity"):
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        alone = core_ms_per_frame(frames, args.width, args.height, args.repeats)
        competitor = subprocess.Popen([sys.executable, "-c", STREAMER, "600"])
        try:
            os.sched_setaffinity(competitor.pid, {core})
            shared = core_ms_per_frame(frames, args.width, args.height, args.repeats)
        finally:
            competitor.kill()
            competitor.wait()
        print(f"  pinned to core {core}: alone {alone:.0f} ms CPU per frame; time-sliced with one memory-streaming "
              f"process on that core {shared:.0f} ms ({shared / alone:.2f}x: cache contention)")
    for name, (mb, ser, de) in serialisation_ms().items():
        print(f"  rclpy {name}: {mb:.2f} MB, serialise {ser:.2f} ms, deserialise {de:.2f} ms CPU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
