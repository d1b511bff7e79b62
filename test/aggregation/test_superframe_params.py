"""The superframe's parameters come from SuperframeConfig once (the keyframe rule's knobs and the voxel
size): the node declares every knob with the dataclass default, and salt.yaml sets only what differs."""

from __future__ import annotations

import pytest
import yaml
from param_checks import SALT_YAML, check_knobs_declared, check_no_default_restated
from param_checks import ros as ros  # the fixture

from salt_aggregation import superframe_node
from salt_aggregation.keyframes import KeyframeConfig, KeyframeSelector
from salt_aggregation.superframe import SuperframeConfig
from salt_common.config import knob_names, param_specs


def test_every_knob_is_a_node_parameter_with_the_dataclass_default() -> None:
    check_knobs_declared(superframe_node.PARAMS, SuperframeConfig)
    # the keyframe rule's knobs are the superframe's, under the names users' files have always used
    assert set(knob_names(SuperframeConfig)) == {"window_frames", "voxel_size_m", "keyframe_translation_m",
                                                 "keyframe_rotation_deg"} == set(knob_names(KeyframeConfig)) | {
                                                     "voxel_size_m"}


def test_salt_yaml_restates_no_default() -> None:
    check_no_default_restated(yaml.safe_load(SALT_YAML.read_text())["superframe"]["ros__parameters"] or {},
                              superframe_node.PARAMS)


def test_one_set_of_bounds_for_python_and_ros() -> None:
    with pytest.raises(ValueError, match=r"keyframe_rotation_deg=270\.0: 270\.0 is above the maximum 180\.0"):
        KeyframeSelector(SuperframeConfig(keyframe_rotation_deg=270.0))
    with pytest.raises(ValueError, match=r"superframe parameters: window_frames=0"):
        superframe_node.stage_config({"window_frames": 0})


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
