"""The pseudo-camera's parameters come from PseudoCameraConfig once: the node declares every knob with the
dataclass default, description and bounds, and salt.yaml sets only what differs from them."""

from __future__ import annotations

import yaml
from param_checks import SALT_YAML, check_knobs_declared, check_no_default_restated
from param_checks import ros as ros  # the fixture

from salt_alignment import pseudo_camera_node
from salt_alignment.pseudo_camera import PseudoCameraConfig
from salt_common.config import param_specs


def test_every_knob_is_a_node_parameter_with_the_dataclass_default() -> None:
    check_knobs_declared(pseudo_camera_node.PARAMS, PseudoCameraConfig)
    config = PseudoCameraConfig()
    assert (config.image_width_px, config.image_height_px) == (480, 360)  # the graph's size, now the one default


def test_salt_yaml_restates_no_default() -> None:
    check_no_default_restated(yaml.safe_load(SALT_YAML.read_text())["pseudo_camera"]["ros__parameters"] or {},
                              pseudo_camera_node.PARAMS)


def test_the_node_declares_the_knobs_and_builds_its_config_from_them(ros) -> None:
    from rclpy.parameter import Parameter

    node = pseudo_camera_node.PseudoCameraNode(context=ros, parameter_overrides=[
        Parameter("image_width_px", value=320), Parameter("view", value="bev")])
    try:
        for spec in param_specs(PseudoCameraConfig):
            expected = {"image_width_px": 320, "view": "bev"}.get(spec.name, spec.default)
            assert node.get_parameter(spec.name).value == expected, spec.name
            assert node.describe_parameter(spec.name).description == spec.description
        assert node.describe_parameter("image_width_px").integer_range[0].to_value == 8192
        assert node.stage.config == PseudoCameraConfig(image_width_px=320, view="bev")
    finally:
        node.destroy_node()
