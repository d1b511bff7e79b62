"""Resolve the graph's parameter file for one run (pure core)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from salt_bringup.bag_index import BagSummary
from salt_bringup.graph import GraphSpec
from salt_common.transforms import matrix_to_quaternion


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


def extrinsics_param(summary: BagSummary, topics: list[str]) -> list[float]:
    """Flat [x, y, z, qx, qy, qz, qw] per topic from the bag's /tf_static ([0.0] if none)."""
    if not any(t in summary.extrinsics for t in topics):
        return [0.0]
    flat: list[float] = []
    for topic in topics:
        matrix = summary.extrinsics.get(topic)
        if matrix is None:
            flat += [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        else:
            flat += [float(v) for v in matrix[:3, 3]] + list(matrix_to_quaternion(matrix[:3, :3]))
    return flat


def estimate_base_height(bag: Path, summary: BagSummary, topic: str) -> tuple[float, int]:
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
        if topic in summary.extrinsics:
            xyz = transform_points(summary.extrinsics[topic], xyz)
        if len(xyz) >= 100:
            return round(estimate_sensor_height(xyz), 3), rings
    return 0.0, 0


def resolve_label_params(graph: GraphSpec, user: dict, summary: BagSummary | None, bag: Path | None,
                         out_dir: Path, lidar_topics: list[str] | None) -> dict:
    """Defaults of the graph < facts of the bag < the user's file."""
    params = load_params(graph.default_params)
    facts: dict[str, dict[str, Any]] = {node.name: {"ready_links": graph.ready_topics()} for node in graph.nodes}
    facts["writer"].update({"out_dir": str(out_dir), "stage_end_topics": graph.stage_end_topics() or [""]})
    if summary is not None and bag is not None:
        topics = lidar_topics or summary.lidar_topics
        facts["writer"].update({"source_bag": str(bag), "lidar_topics": topics})
        facts["player"] = {"bag_path": str(bag), "lidar_topics": topics, "ready_nodes": [n.name for n in graph.nodes]}
        # Replay: all clouds of a frame are sent back to back, so a LiDAR is declared stalled only
        # after a long wait (a loaded machine may take seconds between them); live keeps 1 s.
        facts["odometry"]["max_wait_s"] = 10.0
        facts["odometry"].update({"lidar_topics": topics, "lidar_extrinsics": extrinsics_param(summary, topics),
                                  "base_frame": summary.base_frame})
        imu_topics = sorted(t for t, ty in summary.topics.items() if ty == "sensor_msgs/msg/Imu")
        if len(imu_topics) == 1:  # the gyroscope's rotation prior for KISS-ICP (several: the user picks one)
            facts["odometry"]["imu_topic"] = imu_topics[0]
            facts["odometry"]["imu_wait_s"] = 10.0  # replay: wait out DDS repairs, stay deterministic
        names = {n.name for n in graph.nodes}
        if names & {"ground_split", "pseudo_camera"}:
            height, rings = estimate_base_height(bag, summary, topics[0])
            if "ground_split" in names:
                facts["ground_split"]["sensor_height_m"] = height
                if rings:
                    facts["ground_split"]["beams"] = rings
            if "pseudo_camera" in names:
                facts["pseudo_camera"]["ground_height_m"] = -height
                facts["pseudo_camera"]["pictures_dir"] = str(out_dir / "pictures")
    params = merge_params(params, facts)
    params = merge_params(params, user)
    # The player holds the replay until the IMU the odometry uses (the user may have changed it) has
    # its subscriber, so the first samples are not lost and every run integrates the same ones.
    imu_topic = params.get("odometry", {}).get("imu_topic", "")
    if "player" in params and imu_topic:
        params["player"]["matched_topics"] = [imu_topic]
    return params
