"""The ground stages' parameters come from their config dataclasses once: ground_split declares
GroundSplitConfig's knobs, ground_cluster GroundClusterConfig's (flat) and GroundRegionConfig's (as
``regions.*``), each with the dataclass default, description and bounds; salt.yaml sets only what differs."""

from __future__ import annotations

import pytest
import yaml
from param_checks import SALT_YAML, check_knobs_declared, check_no_default_restated
from param_checks import ros as ros  # the fixture

from salt_common.config import param_specs
from salt_ground import ground_cluster_node, ground_split_node
from salt_ground.ground_cluster import GroundClusterConfig
from salt_ground.ground_regions import GroundRegionConfig
from salt_ground.ground_split import GroundSplitConfig

# node -> (its module, [(config type, parameter prefix)])
STAGES = {
    "ground_split": (ground_split_node, [(GroundSplitConfig, "")]),
    "ground_cluster": (ground_cluster_node, [(GroundClusterConfig, ""), (GroundRegionConfig, "regions.")]),
}


@pytest.mark.parametrize("node", sorted(STAGES))
def test_every_knob_is_a_node_parameter_with_the_dataclass_default(node: str) -> None:
    module, configs = STAGES[node]
    for config_type, prefix in configs:
        declared = check_knobs_declared(module.PARAMS, config_type, prefix)
    assert "regions.cell_size_m" not in declared  # one cell size, the shared one


@pytest.mark.parametrize("node", sorted(STAGES))
def test_salt_yaml_restates_no_default(node: str) -> None:
    check_no_default_restated(yaml.safe_load(SALT_YAML.read_text())[node]["ros__parameters"] or {},
                              STAGES[node][0].PARAMS)


def test_reconciled_defaults_are_the_graphs() -> None:
    """Where the dataclass and the node disagreed, the graph's value is now the one default."""
    split = GroundSplitConfig()
    assert (split.sensor_height_m, split.ceiling_height_m, split.flat_band_m, split.max_range_m) == (0.0, 2.8, 0.1, 0.0)
    assert split.preset.max_range_m == 80.0  # max_range_m 0 = the beams' preset


def test_the_nodes_declare_the_knobs_and_build_their_configs(ros) -> None:
    from rclpy.parameter import Parameter

    split = ground_split_node.GroundSplitNode(context=ros, parameter_overrides=[
        Parameter("beams", value=16), Parameter("indoor", value=True)])
    cluster = ground_cluster_node.GroundClusterNode(context=ros, parameter_overrides=[
        Parameter("cell_size_m", value=0.3), Parameter("regions.vote_cap", value=9)])
    try:
        for node, (_, configs) in zip((split, cluster), STAGES.values(), strict=True):
            for config_type, prefix in configs:
                for spec in param_specs(config_type):
                    assert node.describe_parameter(prefix + spec.name).description == spec.description
        assert split.splitter.config == GroundSplitConfig(beams=16, indoor=True)
        assert split.splitter.config.preset.num_min_pts == 5  # beams picked the 16-beam preset
        assert cluster.clusterer.config == GroundRegionConfig(cell_size_m=0.3, vote_cap=9)
        assert cluster.get_parameter("regions.min_region_points").value == GroundRegionConfig().min_region_points
    finally:
        split.destroy_node()
        cluster.destroy_node()
