"""The superframe's parameters come from SuperframeConfig once (the keyframe rule's knobs and the voxel
size): the node declares every knob with the dataclass default, and salt.yaml sets only what differs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

from salt_aggregation import superframe_node
from salt_aggregation.keyframes import KeyframeConfig, KeyframeSelector
from salt_aggregation.superframe import SuperframeConfig
from salt_common.config import knob_names, param_specs

SALT_YAML = Path(__file__).resolve().parents[2] / "src/salt_bringup/salt_bringup/config/salt.yaml"


def test_every_knob_is_a_node_parameter_with_the_dataclass_default() -> None:
    declared = {spec.name: spec for spec in superframe_node.PARAMS}
    assert len(declared) == len(superframe_node.PARAMS)  # nothing declared twice
    config = SuperframeConfig()
    for spec in param_specs(SuperframeConfig):
        assert declared[spec.name] == spec
        assert getattr(config, spec.name) == spec.default and spec.description
    # the keyframe rule's knobs are the superframe's, under the names users' files have always used
    assert set(knob_names(SuperframeConfig)) == {"window_frames", "voxel_size_m", "keyframe_translation_m",
                                                 "keyframe_rotation_deg"} == set(knob_names(KeyframeConfig)) | {
                                                     "voxel_size_m"}


def test_salt_yaml_restates_no_default() -> None:
    section = yaml.safe_load(SALT_YAML.read_text())["superframe"]["ros__parameters"] or {}
    defaults = {spec.name: spec.default for spec in superframe_node.PARAMS}
    assert set(section) <= set(defaults)
    assert not {name for name, value in section.items() if value == defaults[name]}


def test_one_set_of_bounds_for_python_and_ros() -> None:
    with pytest.raises(ValueError, match=r"keyframe_rotation_deg=270\.0: 270\.0 is above the maximum 180\.0"):
        KeyframeSelector(SuperframeConfig(keyframe_rotation_deg=270.0))
    with pytest.raises(ValueError, match=r"superframe parameters: window_frames=0"):
        superframe_node.stage_config({"window_frames": 0})


@pytest.fixture
def ros():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from rclpy.context import Context

    from salt_bringup.domain import DomainLease

    lease = DomainLease()
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    yield context
    rclpy.shutdown(context=context)
    lease.release()


def test_the_node_declares_the_knobs_and_builds_its_config(ros) -> None:
    from rclpy.parameter import Parameter

    node = superframe_node.SuperframeNode(context=ros, parameter_overrides=[Parameter("window_frames", value=5)])
    try:
        for spec in param_specs(SuperframeConfig):
            assert node.get_parameter(spec.name).value == (5 if spec.name == "window_frames" else spec.default)
            assert node.describe_parameter(spec.name).description == spec.description
        assert node.builder.config == SuperframeConfig(window_frames=5)
    finally:
        node.destroy_node()
