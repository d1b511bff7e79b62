"""The `salt` command."""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from pathlib import Path

from salt_bringup.exit_status import ExitStatus

SUBCOMMANDS = {
    "sim": ("salt_sim.cli", "make a simulated bag with ground truth"),
    "eval": ("salt_eval.cli", "score a run against ground truth"),
    "report": ("salt_eval.report", "write an HTML report of a run"),
    "ui": ("salt_ui.cli", "refine a run's labels in the browser"),
    "train-metric": ("salt_alignment.metric_cli", "train the texture metric network"),
    "convert-kitti": ("salt_bringup.convert", "turn a folder of KITTI .bin scans into a bag"),
}


FORCE_HELP = ("replace an earlier run in --out: its outputs, report, eval results and pictures are "
              "removed once this run has labelled a frame (put back if it labels none; other files in the "
              "folder stay); without it such a folder is refused")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="salt", description="SALT-ROS: 4D presegmentation of LiDAR bags.")
    sub = parser.add_subparsers(dest="command", required=True)
    label = sub.add_parser("label", help="replay a bag through the graph and write labels")
    label.add_argument("bag", type=Path, help="rosbag2: .mcap or .db3 file, or a bag folder")
    label.add_argument("--out", type=Path, required=True, help="run folder for the outputs")
    _graph_options(label)
    label.add_argument("--rate", type=float, help="replay speed (1.0 = recorded); default: lockstep as fast "
                       "as the graph goes")
    label.add_argument("--no-lockstep", action="store_true", help="replay at --rate without waiting for the "
                       "graph (frames may queue up; none are dropped while queues last)")
    label.add_argument("--lidar-topics", nargs="+", help="LiDAR topics, primary first (default: all "
                       "PointCloud2 topics of the bag, sorted)")
    label.add_argument("--indoor", action="store_true", help="indoor scene: the ground split also takes "
                       "out the ceiling")
    label.add_argument("--composed", action="store_true", help="run the salt graph's stages in this one process, "
                       "frames handed over in memory (no DDS, no node processes; the same labels, faster); "
                       "refuses --remote, --group, --single-process, --no-fork, --rate, --no-lockstep, "
                       "--static-peers, --domain-id")
    label.add_argument("--profile", choices=("batch", "live"), default="batch", help="batch (default): the "
                       "paper's profile, a superframe, renders and a segmentation for every frame (quality first); "
                       "live: every frame labelled at once from a world voxel map that the heavy pass refines in a "
                       "process of its own (one process like --composed; --rate paces the replay, e.g. 1 = the "
                       "recorded 10 Hz)")
    _camera_and_run_options(label, "auto", "camera mode: auto (default: every camera of the bag, an Image or "
                            "CompressedImage topic with its CameraInfo and a /tf_static transform), none, or image "
                            "topics separated by commas",
                            "ROS_DOMAIN_ID of the graph (default: a free one, whatever ROS_DOMAIN_ID says: the replay "
                            "needs no other node, and its own domain keeps it apart from a robot's topics and from "
                            "other runs)")
    live = sub.add_parser("live", help="run the graph on live topics until Ctrl-C")
    live.add_argument("--out", type=Path, required=True, help="run folder for the outputs")
    _graph_options(live)
    live.add_argument("--profile", choices=("batch", "live"), help="live (the default for the salt graph): one "
                      "process, every frame labelled at once from a world voxel map the heavy pass refines beside "
                      "it (none dropped; latency in run.json); batch (the default with another --graph or with "
                      "--remote, --group, --single-process, --no-fork, --static-peers): the graph of node "
                      "processes, every frame through the heavy chain (frames dropped when it falls behind)")
    _camera_and_run_options(live, "none", "camera mode (--profile batch): the robot's image topics separated by "
                            "commas (each with its CameraInfo at <namespace>/camera_info, a .../compressed topic as "
                            "CompressedImage; transforms from /tf_static), or none (default)",
                            "ROS_DOMAIN_ID of the robot's topics (default: $ROS_DOMAIN_ID when set, else a free one)")
    for name, (_, help_text) in SUBCOMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def _camera_and_run_options(parser: argparse.ArgumentParser, cameras_default: str, cameras_help: str,
                            domain_help: str) -> None:
    parser.add_argument("--cameras", default=cameras_default, help=cameras_help)
    parser.add_argument("--force", action="store_true", help=FORCE_HELP)
    parser.add_argument("--domain-id", type=int, help=domain_help)


def _graph_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", type=Path, help="YAML with ros__parameters per node (overrides defaults)")
    parser.add_argument("--graph", default="salt", help="which graph to run: salt (default), baseline_ground, "
                        "baseline")
    parser.add_argument("--single-process", action="store_true", help="all nodes in one process "
                        "(multi-threaded executor) instead of one process per node")
    parser.add_argument("--group", action="append", metavar="NODES", help="nodes that share one process, "
                        "comma-separated, repeatable (replaces the graph's default groups; salt: "
                        "ground_split,ground_cluster,superframe); 'none': one process per node")
    parser.add_argument("--no-fork", action="store_true", help="start every node process as an interpreter of "
                        "its own instead of forking it from the fork server that has imported the heavy "
                        "libraries once (~0.5 s of CPU more per process)")
    parser.add_argument("--remote", action="append", metavar="NODE", help="a node of the graph that runs on "
                        "another host (e.g. segmentation on a GPU machine); repeatable")
    parser.add_argument("--static-peers", help="ROS_STATIC_PEERS for a graph split over hosts, e.g. 'gpu-host'")
    parser.add_argument("--stall-timeout", type=float, default=600.0, help="give up when no frame "
                        "finishes for this many seconds (default 600)")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in SUBCOMMANDS:
        module = importlib.import_module(SUBCOMMANDS[argv[0]][0])
        return int(module.main(argv[1:]) or 0)
    args = build_parser().parse_args(argv)
    if args.command == "live" and args.profile is None:
        graph_process_options = (args.remote, args.group, args.single_process, args.no_fork, args.static_peers)
        args.profile = "live" if args.graph == "salt" and not any(graph_process_options) else "batch"
    if getattr(args, "composed", False) or args.profile == "live":
        # One BLAS / OpenMP thread, as every node of the graph gets (domain.ros_environment): set before
        # numpy loads BLAS, else its pool on top of the composed stages' threads oversubscribes the cores.
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(name, "1")
    from salt_bringup.label import run_label, run_live
    from salt_bringup.options import RunOptions

    # SIGTERM / SIGHUP (a CI timeout, a closed terminal) stop the graph like Ctrl-C does. And Ctrl-C is Ctrl-C
    # even in a process started with SIGINT ignored (a background job of a script inherits SIG_IGN, and Python
    # then installs no KeyboardInterrupt handler: `salt live` ran on after SIGINT and never wrote its run).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    try:
        options = RunOptions.from_args(args)
        return run_label(options) if args.command == "label" else run_live(options)
    except (OSError, ValueError, RuntimeError) as error:  # a bad argument or input: one line, no traceback
        print(f"salt {args.command}: error: {error}", file=sys.stderr)
        return ExitStatus.BAD_INPUT


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


if __name__ == "__main__":
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sys.exit(main())
