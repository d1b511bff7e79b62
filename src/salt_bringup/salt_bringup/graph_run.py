"""The multi-process (or single-process) ROS graph of `salt label` / `salt live`: start the nodes, watch the
frames go through, stop them (rclpy is imported only here and in the monitor)."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from salt_bringup.domain import DomainLease, ros_environment
from salt_bringup.exit_status import ExitStatus
from salt_bringup.graph import PLAYER, GraphSpec
from salt_bringup.options import RunOptions
from salt_bringup.params_file import dump_params
from salt_bringup.progress import ProgressBar
from salt_bringup.runner import ProcessGraph, describe_exit, nodes_to_start, process_groups, record_death

if TYPE_CHECKING:  # monitor imports rclpy: only runs that start the graph pay for it
    from salt_bringup.monitor import TopicWatch

    WatchFactory = Callable[[Callable[[str], list[str]]], TopicWatch]

__all__ = ["detect_sensor_qos", "run_graph"]


def run_graph(graph: GraphSpec, params: dict, out: Path, args: RunOptions, total: int, lease: DomainLease,
         with_player: bool, detect_qos: bool = False) -> int:
    env = ros_environment(lease.domain_id, args.static_peers, live=not with_player)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "ROS_STATIC_PEERS",
                                           "FASTRTPS_DEFAULT_PROFILES_FILE") if k in env})
    params_file = out / "params.yaml"
    sensors: list[str] = []
    if not with_player:
        odometry = params.get("odometry", {})
        sensors = [*odometry.get("lidar_topics", []), *([odometry["imu_topic"]] if odometry.get("imu_topic") else [])]
        try:
            if detect_qos and "odometry" in params:
                odometry["sensor_reliability"] = detect_sensor_qos(sensors, lease.domain_id)
        except KeyboardInterrupt:
            print("\nsalt live: interrupted before the graph started", file=sys.stderr)
            return ExitStatus.INTERRUPTED
    dump_params(params, params_file)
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
    from salt_bringup.monitor import TopicWatch

    reliability = params.get("odometry", {}).get("sensor_reliability", "reliable")
    watch = (lambda publishers: TopicWatch(sensors, reliability, publishers, lease.domain_id)) if sensors else None
    if args.single_process:
        return _run_single_process(graph, params_file, out, args, total, with_player, watch)
    return _run_processes(graph, params_file, out, args, total, with_player, env, watch)


def detect_sensor_qos(topics: list[str], domain_id: int, wait_s: float = 10.0) -> str:
    """The reliability to subscribe to live sensor topics with, from their publishers' QoS: waits up
    to ``wait_s`` for every topic to have a publisher (a driver starting with `salt live`)."""
    from salt_bringup.monitor import Monitor, choose_sensor_reliability

    monitor = Monitor()
    try:
        began, told = time.monotonic(), False
        while True:
            publishers = {topic: monitor.node.publisher_reliabilities(topic) for topic in topics}
            waited = time.monotonic() - began
            if all(publishers.values()) or waited > wait_s:
                break
            if waited > 3.0 and not told:
                told = True
                print(f"salt live: waiting up to {wait_s:.0f} s for publishers on "
                      f"{', '.join(t for t, p in publishers.items() if not p)} (ROS_DOMAIN_ID {domain_id})",
                      file=sys.stderr)
            time.sleep(0.2)
    finally:
        monitor.close()
    choice = choose_sensor_reliability(publishers)
    found = "; ".join(f"{t}: {', '.join(p) or 'no publisher yet'}" for t, p in publishers.items())
    print(f"salt live: subscribing to the sensors {choice} (publishers {found}; set "
          "odometry.sensor_reliability to choose)", file=sys.stderr)
    return choice


def _run_processes(graph: GraphSpec, params_file: Path, out: Path, args: RunOptions, total: int,
                   with_player: bool, env: dict[str, str], watch: WatchFactory | None = None) -> int:
    from salt_bringup.monitor import Monitor

    processes = ProcessGraph(params_file, env, out / "logs", fork=not args.no_fork)
    monitor = Monitor()
    topic_watch = watch(monitor.node.publisher_reliabilities) if watch else None
    progress = ProgressBar(total)
    status, death = 1, None
    try:
        specs = nodes_to_start(graph, with_player, tuple(args.remote or ()))
        groups = process_groups(graph, specs, args.group)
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
            if topic_watch is not None:
                topic_watch.say()
            if time.monotonic() > flush_deadline:
                print(f"\nsalt live: the graph did not flush within {args.stall_timeout} s", file=sys.stderr)
                status = ExitStatus.STALLED
                break
            death = processes.death()  # fork server, killed writer, stage node: named, with its own exit code
            if death is not None:
                print(f"\nsalt: {death.describe()}\n{death.tail()}", file=sys.stderr)
                status = death.status
                break
            dead = {p.spec.name: p for p in processes.exited()}
            if "writer" in dead:
                fallback = ExitStatus.STAGE_DIED if player_failed else ExitStatus.OK
                status = dead["writer"].process.returncode or fallback
                if status != 0:
                    print(f"\nsalt: {describe_exit(dead['writer'])}\n{dead['writer'].tail()}", file=sys.stderr)
                break
            player = dead.get(PLAYER.name)
            if player is not None and player.process.returncode not in (0, 1):
                print(f"\nsalt: {describe_exit(player)}\n{player.tail()}", file=sys.stderr)
                status = ExitStatus.BAD_INPUT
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
                status = ExitStatus.STAGE_DIED
                break
            if with_player and _stalled(last_progress, args.stall_timeout):
                status = ExitStatus.STALLED
                break
        progress.update(monitor.frames_done, force=True)
    except KeyboardInterrupt:
        print("\nsalt: interrupted; stopping every node", file=sys.stderr)
        status = ExitStatus.INTERRUPTED
    finally:
        progress.close()
        processes.stop_all()
        monitor.close()
    if death is not None:
        record_death(out, death)  # run.json says what died; the run folder opens up to its last frame
    from salt_bringup.options import print_summary

    print_summary(out)
    return status


def _stalled(last_progress: float, stall_timeout_s: float) -> bool:
    """True (and said) when no frame finished for ``stall_timeout_s``: the run gives up."""
    if time.monotonic() - last_progress <= stall_timeout_s:
        return False
    print(f"\nsalt: no frame finished for {stall_timeout_s} s; giving up", file=sys.stderr)
    return True


def _run_single_process(graph: GraphSpec, params_file: Path, out: Path, args: RunOptions, total: int,
                        with_player: bool, watch: WatchFactory | None = None) -> int:
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=["salt", "--ros-args", "--params-file", str(params_file)],
               signal_handler_options=SignalHandlerOptions.NO)
    executor = MultiThreadedExecutor(num_threads=max(4, len(graph.nodes) + 2))
    nodes = {}
    progress = ProgressBar(total)
    status = ExitStatus.INCOMPLETE
    try:
        from salt_bringup.monitor import MonitorNode

        monitor = MonitorNode()
        executor.add_node(monitor)
        topic_watch = watch(monitor.publisher_reliabilities) if watch else None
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
        while not writer.summary_written:  # finish() runs on an executor thread: wait for its run.json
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
                status = ExitStatus.STALLED
                break
            if monitor.frames_done != last_done:
                last_done, last_progress = monitor.frames_done, time.monotonic()
            progress.update(monitor.frames_done)
            if topic_watch is not None:
                topic_watch.say()
            if player is not None and player.failed:
                print(f"\nsalt: player failed: {player.failed}", file=sys.stderr)
                status = ExitStatus.STAGE_DIED
                break
            if with_player and _stalled(last_progress, args.stall_timeout):
                status = ExitStatus.STALLED
                break
        else:
            status = ExitStatus.OK if writer.ok else ExitStatus.INCOMPLETE
        progress.update(monitor.frames_done, force=True)
    except KeyboardInterrupt:
        status = ExitStatus.INTERRUPTED
    finally:
        progress.close()
        for node in nodes.values():
            node.destroy_node()
        executor.shutdown(timeout_sec=2.0)
        if rclpy.ok():
            rclpy.shutdown()
    from salt_bringup.options import print_summary

    print_summary(out)
    return status
