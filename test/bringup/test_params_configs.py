"""The odometry's, the writer's and the player's parameters come from their config dataclasses
(OdometryStageConfig, WriterConfig, PlayerConfig): every knob declared once with the dataclass default,
description and bounds, under the names (and in the order) users' files have always used; the graphs'
parameter files name only declared parameters."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from param_checks import check_knobs_declared, flat
from param_checks import ros as ros  # the fixture

from salt_aggregation import odometry_node
from salt_aggregation.odometry_stage import OdometryStageConfig
from salt_bringup import player_node, writer_node
from salt_bringup.player_config import PlayerConfig
from salt_bringup.writer_core import WriterConfig

CONFIG_DIR = Path(__file__).resolve().parents[2] / "src/salt_bringup/salt_bringup/config"

NAMES = {
    "odometry": ["lidar_topics", "lidar_extrinsics", "tf_static_topic", "tf_wait_s", "intensity_scales", "base_frame",
                 "odom_frame", "sync_tolerance_ms", "max_wait_s", "max_pending_frames", "odometry_backend",
                 "max_range_m", "min_range_m", "voxel_size_m", "sensor_reliability", "imu_topic",
                 "imu_orientation_in_base", "imu_max_gap_s", "imu_wait_s", "deskew_cloud", "overload_policy",
                 "max_queued_frames", "in_flight_frames", "in_flight_timeout_s", "input_end_topic", "end_timeout_s"],
    "writer": ["out_dir", "source_bag", "labels_topic", "write_mcap", "mcap_compression", "write_kitti", "lidar_topics",
               "stage_end_topics", "end_timeout_s", "odometry_node"],
    "player": ["bag_path", "lidar_topics", "rate", "lockstep", "window_frames", "ready_nodes", "matched_topics",
               "ready_timeout_s", "ack_timeout_s", "start_delay_s"],
}
MODULES = {"odometry": (odometry_node, OdometryStageConfig), "writer": (writer_node, WriterConfig),
           "player": (player_node, PlayerConfig)}


@pytest.mark.parametrize("node", sorted(MODULES))
def test_every_knob_is_a_node_parameter_under_its_old_name(node: str) -> None:
    module, config_type = MODULES[node]
    check_knobs_declared(module.PARAMS, config_type)
    assert [spec.name for spec in module.PARAMS] == NAMES[node]


@pytest.mark.parametrize("graph", ["salt.yaml", "baseline.yaml", "baseline_ground.yaml"])
def test_the_graphs_parameter_files_name_only_declared_parameters(graph: str) -> None:
    given = yaml.safe_load((CONFIG_DIR / graph).read_text())
    for node, (module, _) in MODULES.items():
        section = flat((given.get(node) or {}).get("ros__parameters") or {})
        assert set(section) <= {spec.name for spec in module.PARAMS}, (graph, node)


def test_one_set_of_bounds_for_python_and_ros() -> None:
    with pytest.raises(ValueError, match=r"max_queued_frames=0: 0 is below the minimum 1"):
        OdometryStageConfig(max_queued_frames=0).validate()
    with pytest.raises(ValueError, match=r"overload_policy='drop_newest': 'drop_newest' is not one of"):
        OdometryStageConfig(overload_policy="drop_newest").validate()
    with pytest.raises(ValueError, match=r"rate=-1\.0: -1\.0 is below the minimum 0\.0"):
        PlayerConfig(rate=-1.0).validate()
    assert OdometryStageConfig(max_range_m=50.0).odometry().max_range_m == 50.0


def test_the_nodes_build_their_configs_from_the_declared_parameters(ros, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    odometry = odometry_node.OdometryNode(context=ros, parameter_overrides=[Parameter("max_range_m", value=50.0)])
    writer = writer_node.WriterNode(context=ros, parameter_overrides=[
        Parameter("out_dir", value=str(tmp_path / "run")), Parameter("odometry_node", value=""),
        Parameter("write_mcap", value=False)])
    try:
        assert odometry.config == OdometryStageConfig(max_range_m=50.0)
        assert odometry.stage.odometry.config.max_range_m == 50.0
        assert writer.config == WriterConfig(out_dir=str(tmp_path / "run"), odometry_node="", write_mcap=False)
    finally:
        writer.finished = True  # nothing to write
        writer.destroy_node()
        odometry.destroy_node()
