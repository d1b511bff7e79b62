"""salt sim: simulate a LiDAR sequence with exact ground truth into a rosbag2.

Example: salt sim --scenario urban --lidar hdl64 --frames 100 --seed 0 --out bags/urban64.mcap
         salt sim --scenario urban_real --lidar hdl64 --frames 20 --seed 7 --out /tmp/urban_real.mcap
         salt sim --scenario urban --lidar hdl64 --frames 10 --camera front --out /tmp/urban_camera.mcap
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from salt_sim.camera import CAMERA_CHOICES, DEFAULT_SIZE, parse_size
from salt_sim.scenarios import SCENARIOS
from salt_sim.sensors import MODELS, RIG_NAMES


def _lidar_choice(value: str) -> str:
    names = [n.strip() for n in value.split(",")]
    if value in RIG_NAMES or (names and all(n in MODELS for n in names) and len(set(names)) == len(names)):
        return value
    raise argparse.ArgumentTypeError(f"{value!r}: choose from {', '.join(RIG_NAMES)} (or a comma list of models)")


def _size(value: str) -> tuple[int, int]:
    try:
        return parse_size(value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"{value!r}: give WIDTHxHEIGHT, e.g. 640x360 ({error})") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="salt sim", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", choices=SCENARIOS, required=True,
                        help="scene family: urban (easy street: classes kept apart), urban_real (realistic "
                             "street: classes touch, kerbs, overlapping intensities, per-beam sensor "
                             "calibration), indoor, campus")
    parser.add_argument("--lidar", type=_lidar_choice, required=True,
                        help=f"sensor or rig: {', '.join(RIG_NAMES)} (or a comma list, e.g. vlp16,mid360)")
    parser.add_argument("--frames", type=int, default=100, help="number of 10 Hz frames (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="scene / noise seed (default 0)")
    parser.add_argument("--out", type=Path, help="output bag: PATH.mcap, PATH.db3 or a rosbag2 folder")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default=None,
                        help="storage plugin (default: from the suffix, else mcap)")
    parser.add_argument("--kitti-dir", type=Path, default=None,
                        help="also write a SemanticKITTI sequence folder (velodyne/, labels/, poses.txt)")
    parser.add_argument("--density", type=float, default=1.0,
                        help="fraction of the sensor's native points per frame (azimuth columns / pattern "
                             "points); e.g. 0.5 for smaller bags (default 1.0)")
    parser.add_argument("--start-frame", type=int, default=0,
                        help="skip this many 10 Hz frames of the scenario's story (ego stop/turn timing)")
    parser.add_argument("--camera", choices=CAMERA_CHOICES, default="none",
                        help="a simulated camera: front (forward-looking pinhole with plumb_bob distortion, "
                             "one rgb8 image per frame at the frame stamp, on /camera/front/image_raw with "
                             "/camera/front/camera_info and its extrinsic on /tf_static), front-night (the "
                             "same at night: almost black, heavy noise); default none")
    parser.add_argument("--camera-size", type=_size, default=DEFAULT_SIZE, metavar="WxH",
                        help=f"camera image size (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})")
    parser.add_argument("--no-imu", action="store_true", help="do not write /imu")
    parser.add_argument("--no-motion-distortion", action="store_true",
                        help="cast the whole sweep from the pose at the frame stamp")
    parser.add_argument("--compression", choices=("zstd", "none"), default="zstd",
                        help="MCAP chunk compression (default zstd)")
    parser.add_argument("--workers", type=int, default=1,
                        help="processes generating frames in parallel (same output whatever the number)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")
    parser.add_argument("--quiet", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.out is None and args.kitti_dir is None:
        print("salt sim: give --out and/or --kitti-dir", file=sys.stderr)
        return 2
    if args.frames < 1:
        print("salt sim: --frames must be >= 1", file=sys.stderr)
        return 2
    if args.start_frame < 0:
        print("salt sim: --start-frame must be >= 0", file=sys.stderr)
        return 2
    if not 0.0 < args.density <= 4.0:
        print("salt sim: --density must be in (0, 4]", file=sys.stderr)
        return 2
    if args.out is not None and args.out.exists():
        if not args.force:
            print(f"salt sim: {args.out} exists (use --force to overwrite)", file=sys.stderr)
            return 1
        if args.out.is_dir():
            shutil.rmtree(args.out)
        else:
            args.out.unlink()
    if args.storage == "sqlite3" and args.out is not None and args.out.suffix == ".mcap":
        print("salt sim: --storage sqlite3 needs an output ending in .db3 or a folder", file=sys.stderr)
        return 2
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)

    from salt_sim.bag_output import write_outputs
    from salt_sim.simulate import FRAME_NS, START_NS, SimConfig, cameras_for, rig_for, simulate_config

    config = SimConfig(args.scenario, args.lidar, args.frames, args.seed, args.density, not args.no_imu,
                       not args.no_motion_distortion, start_frame=args.start_frame, camera=args.camera,
                       camera_size=args.camera_size)
    rig = rig_for(config)
    cameras = cameras_for(config)
    start = time.perf_counter()

    def progress(frame) -> None:
        if not args.quiet and ((frame.index + 1) % 10 == 0 or frame.index + 1 == args.frames):
            rate = (frame.index + 1) / (time.perf_counter() - start)
            print(f"salt sim: frame {frame.index + 1}/{args.frames} ({rate:.1f} frames/s)", file=sys.stderr)

    summary = write_outputs(simulate_config(config, max(1, args.workers)), rig, args.out, args.storage, args.kitti_dir,
                            args.compression, progress, START_NS + args.start_frame * FRAME_NS, cameras)
    if not args.quiet:
        per_frame = ", ".join(f"{name}: {count / summary['frames']:.0f}" for name, count in summary["points"].items())
        where = [str(p) for p in (args.out, args.kitti_dir) if p is not None]
        size = ""
        if args.out is not None and args.out.is_file():
            size = f" ({args.out.stat().st_size / 1e6:.1f} MB)"
        print(f"salt sim: wrote {summary['frames']} frames to {' and '.join(where)}{size}; "
              f"points/frame {per_frame}; imu {summary['imu']}"
              + "".join(f"; camera {name}: {count} images" for name, count in summary.get("images", {}).items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
