"""`salt label` and `salt live`: resolve parameters, start the graph, watch it, stop it."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from salt_bringup.bag_index import CLOUD_TYPE, BagSummary, summarise_bag
from salt_bringup.domain import DomainLease, live_domain_id, ros_environment
from salt_bringup.exit_status import ExitStatus
from salt_bringup.graph import GRAPHS, GraphSpec
from salt_bringup.graph_run import detect_sensor_qos, run_graph
from salt_bringup.options import RunOptions
from salt_bringup.params_file import dump_params, live_parameter_notes, load_params, resolve_label_params
from salt_bringup.run_folder import claim_out, out_dir, settle_replaced
from salt_bringup.runner import nodes_to_start, process_groups


def _graph(name: str) -> GraphSpec:
    if name not in GRAPHS:
        raise ValueError(f"unknown graph '{name}'; known: {sorted(GRAPHS)}")
    return GRAPHS[name]


def _load_user_params(path: Path | None) -> dict:
    if path is None:
        return {}
    import yaml

    try:
        return load_params(path)
    except FileNotFoundError:
        raise ValueError(f"--params {path}: no such file") from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        what = getattr(error, "problem", None) or " ".join(str(error).split())
        raise ValueError(f"--params {path}: not valid YAML ({where}{what})") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"--params {path}: cannot be read ({error})") from None
    except (AttributeError, TypeError) as error:
        raise ValueError(f"--params {path}: expected {{node: {{ros__parameters: {{...}}}}}} ({error})") from None


def _check_lidar_topics(bag: Path, summary: BagSummary, topics: list[str]) -> None:
    for topic in topics:
        if topic not in summary.topics:
            raise ValueError(f"bag {bag} has no topic '{topic}'; its LiDAR (PointCloud2) topics: "
                             f"{summary.lidar_topics}")
        if summary.topics[topic] != CLOUD_TYPE:
            raise ValueError(f"topic '{topic}' of bag {bag} is a {summary.topics[topic]}, not a PointCloud2")


def _check_graph_options(graph: GraphSpec, args: RunOptions, with_player: bool) -> None:
    """--remote and --group are checked before the output is touched (they are used only later)."""
    specs = nodes_to_start(graph, with_player, tuple(args.remote or ()))
    process_groups(graph, specs, args.group)


def _composed_refusals(args: RunOptions) -> dict[str, bool]:
    """The options of `salt label` that --composed (one process, no DDS, lockstep) has no use for."""
    return {"--remote": bool(args.remote), "--group": bool(args.group), "--single-process": args.single_process,
            "--no-fork": args.no_fork, "--rate": args.rate is not None, "--no-lockstep": args.no_lockstep,
            "--static-peers": bool(args.static_peers), "--domain-id": args.domain_id is not None}


def run_label(args: RunOptions) -> int:
    live = args.profile == "live"
    if args.composed or live:
        from salt_bringup.composed import check_composed_options

        refusals = _composed_refusals(args)
        if live:
            refusals.pop("--rate")  # the live profile paces its replay: latency at the sensor's rate
        check_composed_options(args.graph, refusals, "--profile live" if live else "--composed")
    graph = _graph(args.graph)
    bag = args.bag.resolve()
    summary = summarise_bag(bag)
    if not summary.topics:
        why = f" ({'; '.join(summary.notes)})" if summary.notes else ""
        raise ValueError(f"bag {bag} holds no readable message{why}")
    if not summary.lidar_topics and not args.lidar_topics:
        raise ValueError(f"bag {bag} has no PointCloud2 (LiDAR) topic; topics: {sorted(summary.topics)}")
    _check_lidar_topics(bag, summary, args.lidar_topics or [])
    out = out_dir(args.out)
    user = _load_user_params(args.params)
    live_params = _live_params(user, live)
    for node in ("player", "odometry", "writer"):
        given = user.get(node, {}).get("lidar_topics") or []
        _check_lidar_topics(bag, summary, [given] if isinstance(given, str) else list(given))
    params = resolve_label_params(graph, user, summary, bag, out, args.lidar_topics)
    graph = _use_cameras(graph, params, summary, args.cameras, live, out)
    if live:
        params["live"] = live_params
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
    _check_graph_options(graph, args, with_player=True)
    for note in summary.notes:
        print(f"note: {note}", file=sys.stderr)
    lease = DomainLease(args.domain_id)  # a replay keeps a free domain of its own
    try:
        lock, moved = claim_out(out, args.force)  # every argument checked: only now is the old run replaced
    except BaseException:
        lease.release()
        raise
    try:
        # A frame per cloud of the busiest LiDAR (clouds of the others join its frames): a lower
        # bound, the bar never shows more done than in total.
        total = max((summary.counts.get(t, 0) for t in params["player"]["lidar_topics"]), default=0)
        if live:
            status = _run_composed(params, out, total, live_rate=args.rate or 0.0)
        elif args.composed:
            status = _run_composed(params, out, total)
        else:
            status = run_graph(graph, params, out, args, total, lease, with_player=True)
            _merge_camera_report(params, out)
        _record_bag_problems(out, summary)
        status = _check_something_labelled(out, status, "salt label")
    finally:
        lease.release()
        settle_replaced(out, moved, "salt label")
        lock.release()
    return status


def _use_cameras(graph: GraphSpec, params: dict, summary: BagSummary, choice: str, live: bool,
                 out: Path) -> GraphSpec:
    """--cameras: the ``camera`` section of the chosen cameras and the graph with the camera node (the salt
    graph's batch profile; the others label without cameras, as a note says)."""
    from salt_bringup.camera_setup import camera_section
    from salt_bringup.camera_topics import find_cameras

    if choice.strip() == "none":
        return graph
    if graph.name != "salt" or live:
        found, _ = find_cameras(summary.topics)
        if found:
            why = "--profile live" if live else f"graph '{graph.name}'"
            summary.notes.append(f"{why} labels without the bag's {len(found)} camera(s): the camera mode is the "
                                 "salt graph's batch profile's")
        return graph
    section, notes = camera_section(choice, summary, params["odometry"]["base_frame"])
    summary.notes.extend(notes)
    return _install_cameras(graph, params, section, out)


def _live_cameras(graph: GraphSpec, params: dict, choice: str, live: bool, out: Path) -> GraphSpec:
    """`salt live --cameras TOPIC,...` (the batch profile of the salt graph)."""
    from salt_bringup.camera_setup import live_camera_section

    section = live_camera_section(choice, params.get("odometry", {}).get("base_frame", "base_link"))
    if section and (live or graph.name != "salt"):
        raise ValueError(f"--cameras: {'--profile live' if live else f'graph {graph.name!r}'} labels without "
                         "cameras; the camera mode is the salt graph's batch profile (--profile batch)")
    return _install_cameras(graph, params, section, out)


def _install_cameras(graph: GraphSpec, params: dict, section: dict, out: Path) -> GraphSpec:
    """The ``camera`` section into the parameters (the user's knobs win over the facts) and the camera node
    into the graph, between the LiDAR path's labels and the writer."""
    if not section:
        return graph
    from salt_bringup.camera_setup import labels_producer, with_cameras
    from salt_common.topics import LIDAR_ONLY_LABELS

    params["camera"] = {**section, "run_dir": str(out), **params.get("camera", {})}
    params[labels_producer(graph)]["output_topic"] = LIDAR_ONLY_LABELS
    graph = with_cameras(graph, section)
    for node in graph.nodes:  # the wiring facts of the graph with its camera node
        params.setdefault(node.name, {})["ready_links"] = graph.ready_topics()
    params["writer"]["stage_end_topics"] = graph.stage_end_topics()
    params.setdefault("player", {})["ready_nodes"] = [node.name for node in graph.nodes]
    return graph


def _merge_camera_report(params: dict, out: Path) -> None:
    if "camera" in params:
        from salt_bringup.composed_cameras import merge_camera_report

        merge_camera_report(out)


def _live_params(user: dict, live: bool) -> dict:
    """The ``live:`` section of --params, checked (salt_bringup.live_profile.live_section; imported only here:
    the batch profile does not load the live stages)."""
    if not live and "live" not in user:
        return {}
    from salt_bringup.live_profile import live_section

    return live_section(user, live)


def _run_composed(params: dict, out: Path, total: int, live_rate: float | None = None) -> int:
    """One process: the composed stages (batch profile) or, with ``live_rate`` (0: as fast as it goes), the
    live profile."""
    from salt_bringup.composed import run_composed
    from salt_bringup.live_profile import run_live_profile
    from salt_bringup.options import print_summary

    dump_params(params, out / "params.yaml")
    status = (run_composed(params, out, total) if live_rate is None
              else run_live_profile(params, out, total, live_rate))
    print_summary(out)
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


def run_live(args: RunOptions) -> int:
    live = args.profile == "live"
    if live:
        from salt_bringup.composed import check_composed_options

        check_composed_options(args.graph, {k: v for k, v in _composed_refusals(args).items() if k != "--domain-id"},
                               "--profile live")
    graph = _graph(args.graph)
    out = out_dir(args.out)
    user = _load_user_params(args.params)
    live_params = _live_params(user, live)
    params = resolve_label_params(graph, user, None, None, out, None)
    if live:
        params["live"] = live_params
    if not params.get("odometry", {}).get("lidar_topics"):
        raise ValueError("salt live: give odometry.lidar_topics in --params")
    params["writer"].setdefault("lidar_topics", params["odometry"]["lidar_topics"])
    graph = _live_cameras(graph, params, args.cameras, live, out)
    _check_graph_options(graph, args, with_player=False)
    for note in live_parameter_notes(params, user):  # what a bag would have told `salt label`
        print(f"salt live: {note}", file=sys.stderr)
    lease = DomainLease(live_domain_id(args.domain_id))  # the robot's domain when one is exported
    try:
        lock, moved = claim_out(out, args.force)
    except BaseException:
        lease.release()
        raise
    try:
        detect_qos = "sensor_reliability" not in user.get("odometry", {})
        if live:
            status = _run_live_profile(params, out, lease, detect_qos)
        else:
            status = run_graph(graph, params, out, args, 0, lease, with_player=False, detect_qos=detect_qos)
            _merge_camera_report(params, out)
        return _check_something_labelled(out, status, "salt live")
    finally:
        lease.release()
        settle_replaced(out, moved, "salt live")
        lock.release()


def _run_live_profile(params: dict, out: Path, lease: DomainLease, detect_qos: bool) -> int:
    """`salt live --profile live`: one rclpy node in this process (salt_bringup.live_node) until Ctrl-C."""
    from salt_bringup.live_node import run_on_robot

    env = ros_environment(lease.domain_id, None, live=True)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID",
                                           "FASTRTPS_DEFAULT_PROFILES_FILE") if k in env})
    odometry = params["odometry"]
    sensors = [*odometry["lidar_topics"], *([odometry["imu_topic"]] if odometry.get("imu_topic") else [])]
    try:
        if detect_qos:
            odometry["sensor_reliability"] = detect_sensor_qos(sensors, lease.domain_id)
    except KeyboardInterrupt:
        print("\nsalt live: interrupted before the labeller started", file=sys.stderr)
        return ExitStatus.INTERRUPTED
    return run_on_robot(params, out, lease.domain_id)


def _check_something_labelled(out: Path, status: int, command: str) -> int:
    """A run that labelled no frame, or only frames without a usable point (empty clouds, all
    coordinates non-finite), is a failure: exit 5 when nothing else failed, and run.json says so
    (`complete: true` with 0 frames hid a live run that never received a cloud)."""
    import json

    from salt_common.semantic_kitti import atomic_write_text

    run_json = out / "run.json"
    run = json.loads(run_json.read_text()) if run_json.exists() else None
    if status not in (ExitStatus.OK, ExitStatus.INTERRUPTED):
        return status  # a failed run has said why already
    frames = (run or {}).get("frames") or []
    if run is not None and run.get("frames_out", 0) > 0:
        if not frames or any(frame.get("points", 0) > 0 for frame in frames):
            return status
        why = (f"none of the {len(frames)} frames has a usable point (empty clouds or non-finite "
               "coordinates; run.json lists each frame's warnings)")
    elif command == "salt live":
        why = "no frame was labelled: no cloud arrived on the LiDAR topics (see the warnings above)"
    else:
        why = "no frame was labelled: none came through the graph"
    if run is not None:
        run["complete"] = False
        run["problems"] = [*run.get("problems", []), why]
        atomic_write_text(run_json, json.dumps(run, indent=2, sort_keys=True) + "\n")
    print(f"{command}: error: {why}", file=sys.stderr)
    return ExitStatus.NOTHING_LABELLED if status == ExitStatus.OK else status
