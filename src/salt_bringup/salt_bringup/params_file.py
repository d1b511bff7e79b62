"""Resolve the graph's parameter file for one run (pure core)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from salt_bringup.bag_index import BagSummary, lidar_extrinsics
from salt_bringup.graph import GraphSpec
from salt_common.tf_tree import normalise_frame
from salt_common.transforms import matrix_to_quaternion, xyzquat_to_matrix


def load_params(path: Path) -> dict[str, dict[str, Any]]:
    """{node: {param: value}} from a ros__parameters YAML file."""
    data = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of node names")
    out = {}
    for node, section in data.items():
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ValueError(f"{path}: section '{node}' has no ros__parameters")
        out[node] = dict(section["ros__parameters"] or {})
    return out


def merge_params(base: dict, override: dict) -> dict:
    """``override`` over ``base``, node by node; nested groups (``ground_cluster.regions``) merge key by key,
    so a user's ``regions: {min_region_points: 100}`` keeps the graph file's other ``regions`` values."""

    def merged(under: dict, over: dict) -> dict:
        out = dict(under)
        for key, value in over.items():
            out[key] = merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
        return out

    result = {node: dict(values) for node, values in base.items()}
    for node, values in override.items():
        result[node] = merged(result.get(node, {}), values)
    return result


class _NoAliasDumper(yaml.SafeDumper):
    """rcl's YAML parser refuses anchors/aliases, which PyYAML emits for shared lists."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_params(params: dict[str, dict[str, Any]], path: Path) -> None:
    text = yaml.dump({node: {"ros__parameters": values} for node, values in params.items()},
                     Dumper=_NoAliasDumper, sort_keys=True)
    path.write_text(text)


def extrinsics_param(extrinsics: dict[str, np.ndarray], topics: list[str]) -> list[float]:
    """Flat [x, y, z, qx, qy, qz, qw] per topic ([0.0] = identity for all)."""
    if not any(t in extrinsics for t in topics):
        return [0.0]
    flat: list[float] = []
    for topic in topics:
        matrix = extrinsics.get(topic)
        if matrix is None:
            flat += [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        else:
            flat += [float(v) for v in matrix[:3, 3]] + list(matrix_to_quaternion(matrix[:3, :3]))
    return flat


def estimate_base_height(bag: Path, extrinsics: dict[str, np.ndarray], topic: str) -> tuple[float, int]:
    """(height of the base frame above the ground, number of rings) from the first cloud of
    ``topic`` moved into the base frame (KITTI's Velodyne frame: ~1.73 m; a simulated
    base_link: ~0 m). Rings come from the ``ring`` field (0 when the cloud has none)."""
    from salt_common.bag import read_messages
    from salt_common.pointcloud import PointCloudError, pointcloud2_to_array, xyz_of
    from salt_common.transforms import transform_points
    from salt_ground.ground_split import estimate_sensor_height

    for _, _, _, msg in read_messages(bag, [topic]):
        try:
            xyz = xyz_of(pointcloud2_to_array(msg, topic), topic)
        except PointCloudError:
            continue
        xyz = xyz[np.isfinite(xyz).all(axis=1)]
        points = pointcloud2_to_array(msg, topic)
        rings = int(points["ring"].max()) + 1 if "ring" in (points.dtype.names or ()) and len(points) else 0
        if topic in extrinsics:
            xyz = transform_points(extrinsics[topic], xyz)
        if len(xyz) >= 100:
            return round(estimate_sensor_height(xyz), 3), rings
    return 0.0, 0


# Node parameters that name one fact of the run: a user may set any of them, the others follow; set
# to different values they are refused, naming every key (a mismatch ran silently: PQ 19.9, LSTQ 0).
LIDAR_TOPIC_KEYS = (("odometry", "lidar_topics"), ("player", "lidar_topics"), ("writer", "lidar_topics"))


def _given(user: dict, node: str, key: str) -> bool:
    return key in (user.get(node) or {})


def agreed_lidar_topics(user: dict, cli_topics: list[str] | None) -> list[str] | None:
    """The LiDAR topics the user chose (--lidar-topics or any *.lidar_topics of --params), or None;
    refused when two of them differ."""
    def as_list(value: Any) -> list:
        return list(value) if isinstance(value, list | tuple) else [value]

    chosen = {f"{node}.{key}": as_list(user[node][key]) for node, key in LIDAR_TOPIC_KEYS if _given(user, node, key)}
    if cli_topics:
        chosen["--lidar-topics"] = list(cli_topics)
    values = list(chosen.values())
    if any(v != values[0] for v in values[1:]):
        raise ValueError("LiDAR topics disagree: " + "; ".join(f"{k} = {v}" for k, v in chosen.items())
                         + " (set one of them: the others follow)")
    return values[0] if values else None


def derive_agreeing_params(params: dict, user: dict) -> None:
    """Make the parameters that must agree across nodes agree (in place), from the one the user set.

    * ``pseudo_camera.ground_height_m`` = -``ground_split.sensor_height_m`` (z of the ground in the
      base frame vs. height of the base frame above the ground).
    """
    if _given(user, "segmentation", "cameras"):
        # gone: each PseudoImage carries camera_count, so no second count can disagree with the renderer's
        raise ValueError("segmentation.cameras is no longer a parameter: the pseudo-images say how many "
                         "cameras rendered them; set pseudo_camera.cameras (or pseudo_camera.view)")
    if "ground_split" in params and "pseudo_camera" in params:
        split, pseudo = params["ground_split"], params["pseudo_camera"]
        height_given, ground_given = _given(user, "ground_split", "sensor_height_m"), \
            _given(user, "pseudo_camera", "ground_height_m")
        height, ground = float(split.get("sensor_height_m", 0.0)), float(pseudo.get("ground_height_m", 0.0))
        if height_given and ground_given and abs(height + ground) > 1e-6:
            raise ValueError(f"ground_split.sensor_height_m = {height} disagrees with pseudo_camera.ground_height_m "
                             f"= {ground} (must be its negative): set one of them, the other follows")
        if ground_given and not height_given:
            split["sensor_height_m"] = -ground
        else:
            pseudo["ground_height_m"] = -height


def check_frame_windows(params: dict, live: bool) -> None:
    """A frame's labels are final only after superframe.window_frames // 2 + segmentation.fusion.window_frames
    more frames: a window of frames in flight (the lockstep player's window_frames; live, the odometry's
    in_flight_frames) no larger than that waits for acknowledgements that never come (measured: the
    campus bag with player.window_frames 13 labels nothing and gives up; 14 labels all 20 frames)."""
    held = 0
    if "superframe" in params:
        from salt_aggregation.superframe import SuperframeConfig  # sn's one default

        held = params["superframe"].get("window_frames", SuperframeConfig.window_frames) // 2
    if "segmentation" in params:
        from salt_segmentation.superframe_fusion import FusionConfig  # the window's one default

        held += (params["segmentation"].get("fusion") or {}).get("window_frames", FusionConfig.window_frames)
    names = {"superframe": "superframe.window_frames // 2", "segmentation": "segmentation.fusion.window_frames"}
    parts = " + ".join(names[n] for n in names if n in params) or "no window"
    windows = [("odometry", "in_flight_frames")] if live else [("player", "window_frames")]
    for node, key in windows:
        value = params.get(node, {}).get(key)
        unbounded = node == "odometry" and (value == 0 or params[node].get("overload_policy") != "drop_oldest")
        if value is None or unbounded:  # in_flight_frames 0 = no limit; block = no window
            continue
        if value <= held:
            raise ValueError(f"{node}.{key} = {value} must be larger than the frames the stages hold ({parts} = "
                             f"{held}): the graph would wait for acknowledgements that need more frames; give "
                             f"{node}.{key} >= {held + 1}")


def resolve_label_params(graph: GraphSpec, user: dict, summary: BagSummary | None, bag: Path | None,
                         out_dir: Path, lidar_topics: list[str] | None) -> dict:
    """Defaults of the graph < facts of the bag < the user's file; parameters that must agree across
    nodes are derived from the one set. Notes on the bag's extrinsics are added to ``summary.notes``."""
    params = load_params(graph.default_params)
    facts: dict[str, dict[str, Any]] = {node.name: {"ready_links": graph.ready_topics()} for node in graph.nodes}
    facts["writer"].update({"out_dir": str(out_dir), "stage_end_topics": graph.stage_end_topics() or [""]})
    chosen_topics = agreed_lidar_topics(user, lidar_topics)
    if summary is not None and bag is not None:
        topics = chosen_topics or summary.lidar_topics
        facts["writer"].update({"source_bag": str(bag), "lidar_topics": topics})
        facts["player"] = {"bag_path": str(bag), "lidar_topics": topics, "ready_nodes": [n.name for n in graph.nodes]}
        # Replay: all clouds of a frame are sent back to back, so a LiDAR is declared stalled only
        # after a long wait (a loaded machine may take seconds between them); live keeps 1 s.
        facts["odometry"]["max_wait_s"] = 10.0
        # Extrinsics by each cloud's frame_id through the bag's TF tree, into the base frame the
        # odometry will use (the user's, else base_link or the tree's root).
        base_frame = (user.get("odometry") or {}).get("base_frame") or summary.base_frame
        extrinsics, notes = lidar_extrinsics(summary, topics, base_frame)
        given = list((user.get("odometry") or {}).get("lidar_extrinsics") or [0.0])
        if given == [0.0]:
            summary.notes += [note for note in notes if note not in summary.notes]
        elif len(given) == 7 * len(topics):  # the user's own: no warning, and the height estimate uses them
            extrinsics = {t: xyzquat_to_matrix(given[7 * i: 7 * i + 7]) for i, t in enumerate(topics)}
        if summary.tf_tree and normalise_frame(base_frame) not in summary.tf_tree:
            summary.notes.append(f"base frame '{base_frame}' is not in the bag's /tf_static tree "
                                 f"(roots: {', '.join(summary.tf_tree.roots)})")
        # the bag's transforms arrive as this parameter: the replay does not republish /tf_static
        facts["odometry"].update({"lidar_topics": topics, "lidar_extrinsics": extrinsics_param(extrinsics, topics),
                                  "base_frame": base_frame, "tf_static_topic": ""})
        imu_topics = sorted(t for t, ty in summary.topics.items() if ty == "sensor_msgs/msg/Imu")
        if len(imu_topics) == 1:  # the gyroscope's rotation prior for KISS-ICP (several: the user picks one)
            facts["odometry"]["imu_topic"] = imu_topics[0]
            facts["odometry"]["imu_wait_s"] = 10.0  # replay: wait out DDS repairs, stay deterministic
        names = {n.name for n in graph.nodes}
        if names & {"ground_split", "pseudo_camera"}:
            height, rings = estimate_base_height(bag, extrinsics, topics[0])
            if "ground_split" in names:
                facts["ground_split"]["sensor_height_m"] = height
                if rings:
                    facts["ground_split"]["beams"] = rings
            if "pseudo_camera" in names:
                facts["pseudo_camera"]["ground_height_m"] = -height
                facts["pseudo_camera"]["pictures_dir"] = str(out_dir / "pictures")
    elif chosen_topics:  # live: every node that names the LiDAR topics gets the user's
        for node, key in LIDAR_TOPIC_KEYS:
            if node in facts:
                facts[node][key] = chosen_topics
    params = merge_params(params, facts)
    params = merge_params(params, user)
    derive_agreeing_params(params, user)
    check_frame_windows(params, live=summary is None)
    # The player holds the replay until the IMU the odometry uses (the user may have changed it) has
    # its subscriber, so the first samples are not lost and every run integrates the same ones.
    imu_topic = params.get("odometry", {}).get("imu_topic", "")
    if "player" in params and imu_topic:
        params["player"]["matched_topics"] = [imu_topic]
    return params


def live_parameter_notes(params: dict, user: dict) -> list[str]:
    """What `salt live` cannot infer as `salt label` does from a bag, and uses a default for: one note
    per such parameter the user did not give, naming it (a silent default gave wrong runs)."""
    notes = []
    odometry = params.get("odometry", {})
    if "odometry" in params and not _given(user, "odometry", "lidar_extrinsics"):
        topic = odometry.get("tf_static_topic", "/tf_static")
        source = (f"from {topic} by each cloud's frame_id (waiting up to odometry.tf_wait_s for it; a frame it "
                  "lacks is merged with identity, with a warning)" if topic else "identity (tf_static_topic '')")
        notes.append(f"odometry.lidar_extrinsics not given: the LiDARs' poses in '{odometry.get('base_frame')}' "
                     f"come {source}; give 7 numbers [x, y, z, qx, qy, qz, qw] per topic to fix them")
    if "odometry" in params and not odometry.get("imu_topic"):
        notes.append("odometry.imu_topic not given: KISS-ICP predicts with constant velocity only; give the "
                     "sensor_msgs/Imu topic for the gyroscope's rotation prior")
    height_keys = [("ground_split", "sensor_height_m"), ("pseudo_camera", "ground_height_m")]
    present = [f"{n}.{k}" for n, k in height_keys if n in params]
    if present and not any(_given(user, n, k) for n, k in height_keys):
        height = params.get("ground_split", {}).get("sensor_height_m",
                                                    -params.get("pseudo_camera", {}).get("ground_height_m", 0.0))
        notes.append(f"{' / '.join(present)} not given: the base frame is taken {height} m above the ground "
                     "(`salt label` estimates it from the bag); give ground_split.sensor_height_m (e.g. 1.73 "
                     "for a base frame at a car-roof LiDAR, as in KITTI)")
    if "ground_split" in params and not _given(user, "ground_split", "beams"):
        from salt_ground.ground_split import GroundSplitConfig  # the beams' one default

        beams = params["ground_split"].get("beams", GroundSplitConfig.beams)
        notes.append(f"ground_split.beams not given: {beams} rings assumed (the "
                     "ground split's presets); give the primary LiDAR's ring count")
    return notes
