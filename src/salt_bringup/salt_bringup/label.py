"""`salt label` and `salt live`: resolve parameters, start the graph, watch it, stop it."""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

from salt_bringup.bag_index import summarise_bag
from salt_bringup.domain import DomainLease, ros_environment
from salt_bringup.graph import GRAPHS, PLAYER, GraphSpec
from salt_bringup.params_file import dump_params, load_params, resolve_label_params
from salt_bringup.progress import ProgressBar
from salt_bringup.runner import ProcessGraph, describe_exit, nodes_to_start, process_groups

RUN_OUTPUTS = ("labels.mcap", "semantic_kitti", "run.json", "params.yaml", "logs", "labels.mcap.partial")


def _graph(name: str) -> GraphSpec:
    if name not in GRAPHS:
        raise ValueError(f"unknown graph '{name}'; known: {sorted(GRAPHS)}")
    return GRAPHS[name]


def _prepare_out(out: Path, force: bool) -> None:
    existing = [name for name in RUN_OUTPUTS if (out / name).exists()]
    if existing and not force:
        raise RuntimeError(f"{out} already holds a run ({', '.join(existing)}); "
                           "pass --force to replace it or choose another --out")
    for name in existing:
        path = out / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    out.mkdir(parents=True, exist_ok=True)


def run_label(args: argparse.Namespace) -> int:
    graph = _graph(args.graph)
    bag = args.bag.resolve()
    summary = summarise_bag(bag)
    if not summary.lidar_topics and not args.lidar_topics:
        raise ValueError(f"bag {bag} has no PointCloud2 (LiDAR) topic; topics: {sorted(summary.topics)}")
    for note in summary.notes:
        print(f"note: {note}", file=sys.stderr)
    out = args.out.resolve()
    _prepare_out(out, args.force)
    user = load_params(args.params) if args.params else {}
    params = resolve_label_params(graph, user, summary, bag, out, args.lidar_topics)
    if args.rate is not None:
        params["player"]["rate"] = args.rate
    if args.no_lockstep:
        params["player"]["lockstep"] = False
    if "overload_policy" not in user.get("odometry", {}) and "odometry" in params:
        # Lockstep replay never overloads the graph: nothing may be dropped. Without lockstep the
        # replay is live-like and keeps the graph's drop_oldest (bounded queues, drops listed).
        params["odometry"]["overload_policy"] = "block" if params["player"].get("lockstep", True) else "drop_oldest"
    if args.indoor and "ground_split" in params:
        params["ground_split"]["indoor"] = True
    params_file = out / "params.yaml"
    dump_params(params, params_file)
    total = summary.counts.get(params["player"]["lidar_topics"][0], 0)
    status = _run(graph, params_file, out, args, total, with_player=True)
    _record_bag_problems(out, summary)
    return status


def _record_bag_problems(out: Path, summary) -> None:
    """Messages the bag lists but that could not be replayed go into run.json and to stderr."""
    import json

    from salt_common.semantic_kitti import atomic_write_text

    run_json = out / "run.json"
    if not run_json.exists():
        return
    run = json.loads(run_json.read_text())
    sent = run.get("player_messages") or {}
    problems = [note for note in summary.notes if "not replayed" not in note]
    problems += [f"bag lists {n} messages on '{t}', {sent.get(t, 0)} were replayed"
                 for t, n in sorted(summary.counts.items()) if t in sent and sent.get(t, 0) != n]
    if problems:
        run["bag_problems"] = problems
        atomic_write_text(run_json, json.dumps(run, indent=2, sort_keys=True) + "\n")
        for problem in problems:
            print(f"salt label: {problem}", file=sys.stderr)


def run_live(args: argparse.Namespace) -> int:
    graph = _graph(args.graph)
    out = args.out.resolve()
    _prepare_out(out, force=True)
    user = load_params(args.params) if args.params else {}
    params = resolve_label_params(graph, user, None, None, out, None)
    if not params.get("odometry", {}).get("lidar_topics"):
        raise ValueError("salt live: give odometry.lidar_topics in --params")
    params["writer"].setdefault("lidar_topics", params["odometry"]["lidar_topics"])
    params_file = out / "params.yaml"
    dump_params(params, params_file)
    return _run(graph, params_file, out, args, total=0, with_player=False)


def _run(graph: GraphSpec, params_file: Path, out: Path, args: argparse.Namespace, total: int,
         with_player: bool) -> int:
    lease = DomainLease(args.domain_id)
    env = ros_environment(lease.domain_id, args.static_peers)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "ROS_STATIC_PEERS",
                                           "FASTRTPS_DEFAULT_PROFILES_FILE") if k in env})
    if args.remote:
        modules = {node.name: node.module for node in graph.nodes}
        for name in args.remote:
            print(f"salt: expecting '{name}' from another host (ROS_STATIC_PEERS={env.get('ROS_STATIC_PEERS', '')}); "
                  f"start there, with a copy of {params_file}: ROS_DOMAIN_ID={lease.domain_id} "
                  f"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_STATIC_PEERS=<this host's address> python -m "
                  f"{modules.get(name, '<node module>')} --ros-args --params-file {params_file.name}", file=sys.stderr)
    print(f"salt: graph '{graph.name}', ROS_DOMAIN_ID {lease.domain_id}, "
          f"{'one process' if args.single_process else 'a process per node or group'}; logs in {out / 'logs'}",
          file=sys.stderr)
    try:
        if args.single_process:
            return _run_single_process(graph, params_file, out, args, total, with_player)
        return _run_processes(graph, params_file, out, args, total, with_player, env)
    finally:
        lease.release()


def _run_processes(graph: GraphSpec, params_file: Path, out: Path, args: argparse.Namespace, total: int,
                   with_player: bool, env: dict[str, str]) -> int:
    from salt_bringup.monitor import Monitor

    processes = ProcessGraph(params_file, env, out / "logs", fork=not getattr(args, "no_fork", False))
    monitor = Monitor()
    progress = ProgressBar(total)
    status = 1
    try:
        specs = nodes_to_start(graph, with_player, tuple(args.remote or ()))
        groups = process_groups(graph, specs, getattr(args, "group", None))
        print("salt: processes: " + " | ".join("+".join(spec.name for spec in g) for g in groups), file=sys.stderr)
        for group in groups:
            processes.start_group(group)
        last_progress, last_done, interrupted, flush_deadline = time.monotonic(), 0, False, float("inf")
        player_failed = False
        while True:
            try:
                monitor.spin(0.1)
            except KeyboardInterrupt:
                if interrupted or with_player:
                    raise
                interrupted = True  # live: first Ctrl-C ends the stream and lets the writer finish
                print("\nsalt live: stopping, flushing the graph (Ctrl-C again to abort)", file=sys.stderr)
                monitor.end_stream()
                flush_deadline = time.monotonic() + args.stall_timeout
            if monitor.frames_done != last_done:
                last_done, last_progress = monitor.frames_done, time.monotonic()
            progress.update(monitor.frames_done)
            if time.monotonic() > flush_deadline:
                print(f"\nsalt live: the graph did not flush within {args.stall_timeout} s", file=sys.stderr)
                status = 4
                break
            dead = {p.spec.name: p for p in processes.exited()}
            if "writer" in dead:
                status = dead["writer"].process.returncode or (3 if player_failed else 0)
                if status != 0:
                    print(f"\nsalt: {describe_exit(dead['writer'])}\n{dead['writer'].tail()}", file=sys.stderr)
                break
            player = dead.get(PLAYER.name)
            if player is not None and player.process.returncode not in (0, 1):
                print(f"\nsalt: {describe_exit(player)}\n{player.tail()}", file=sys.stderr)
                status = 2
                break
            if player is not None and player.process.returncode == 1 and not player_failed:
                # The player has already sent the end of stream for what it read: the graph
                # flushes and the writer writes every frame that was replayed.
                player_failed = True
                print(f"\nsalt: {describe_exit(player)}\n{player.tail()}", file=sys.stderr)
            failed = [p for name, p in dead.items() if name != PLAYER.name]
            if failed:
                for node in failed:
                    print(f"\nsalt: {describe_exit(node)}\n{node.tail()}", file=sys.stderr)
                status = 3
                break
            if with_player and time.monotonic() - last_progress > args.stall_timeout:
                print(f"\nsalt: no frame finished for {args.stall_timeout} s; giving up", file=sys.stderr)
                status = 4
                break
        progress.update(monitor.frames_done, force=True)
    except KeyboardInterrupt:
        print("\nsalt: interrupted; stopping every node", file=sys.stderr)
        status = 130
    finally:
        progress.close()
        processes.stop_all()
        monitor.close()
    from salt_bringup.cli import print_summary

    print_summary(out)
    return status


def _run_single_process(graph: GraphSpec, params_file: Path, out: Path, args: argparse.Namespace, total: int,
                        with_player: bool) -> int:
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=["salt", "--ros-args", "--params-file", str(params_file)],
               signal_handler_options=SignalHandlerOptions.NO)
    executor = MultiThreadedExecutor(num_threads=max(4, len(graph.nodes) + 2))
    nodes = {}
    progress = ProgressBar(total)
    status = 1
    try:
        from salt_bringup.monitor import MonitorNode

        monitor = MonitorNode()
        executor.add_node(monitor)
        from salt_common.params import refuse_unknown_parameters
        from salt_common.ros_stage import ReadinessReporter

        readiness = []
        for spec in nodes_to_start(graph, with_player, tuple(args.remote or ())):
            nodes[spec.name] = spec.load_class()()
            if spec.name != PLAYER.name:
                readiness.append(ReadinessReporter(nodes[spec.name]))
            refuse_unknown_parameters(nodes[spec.name])
            executor.add_node(nodes[spec.name])
        writer, player = nodes["writer"], nodes.get(PLAYER.name)
        last_progress, last_done, flush_deadline = time.monotonic(), 0, float("inf")
        while not writer.finished:
            try:
                executor.spin_once(timeout_sec=0.1)
            except KeyboardInterrupt:
                if with_player or flush_deadline != float("inf"):
                    raise
                monitor.end_stream()
                flush_deadline = time.monotonic() + args.stall_timeout
                continue
            if time.monotonic() > flush_deadline:
                print(f"\nsalt live: the graph did not flush within {args.stall_timeout} s", file=sys.stderr)
                status = 4
                break
            if monitor.frames_done != last_done:
                last_done, last_progress = monitor.frames_done, time.monotonic()
            progress.update(monitor.frames_done)
            if player is not None and player.failed:
                print(f"\nsalt: player failed: {player.failed}", file=sys.stderr)
                status = 3
                break
            if with_player and time.monotonic() - last_progress > args.stall_timeout:
                print(f"\nsalt: no frame finished for {args.stall_timeout} s; giving up", file=sys.stderr)
                status = 4
                break
        else:
            status = 0 if writer.ok else 1
        progress.update(monitor.frames_done, force=True)
    except KeyboardInterrupt:
        status = 130
    finally:
        progress.close()
        for node in nodes.values():
            node.destroy_node()
        executor.shutdown(timeout_sec=2.0)
        if rclpy.ok():
            rclpy.shutdown()
    from salt_bringup.cli import print_summary

    print_summary(out)
    return status
