"""The pseudo-camera's parameters come from PseudoCameraConfig once: the node declares every knob with the
dataclass default, description and bounds, and salt.yaml sets only what differs from them."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest
import yaml

from salt_alignment import pseudo_camera_node
from salt_alignment.pseudo_camera import PseudoCameraConfig
from salt_common.config import param_specs

SALT_YAML = Path(__file__).resolve().parents[2] / "src/salt_bringup/salt_bringup/config/salt.yaml"


def flat(section: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A ros__parameters map with nested groups as dotted names."""
    out: dict[str, Any] = {}
    for key, value in section.items():
        out.update(flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key: value})
    return out


def test_every_knob_is_a_node_parameter_with_the_dataclass_default() -> None:
    declared = {spec.name: spec for spec in pseudo_camera_node.PARAMS}
    assert len(declared) == len(pseudo_camera_node.PARAMS)  # nothing declared twice
    config = PseudoCameraConfig()
    for spec in param_specs(PseudoCameraConfig):
        assert declared[spec.name] == spec
        assert getattr(config, spec.name) == spec.default and spec.description
    assert (config.image_width_px, config.image_height_px) == (480, 360)  # the graph's size, now the one default


def test_salt_yaml_restates_no_default() -> None:
    section = flat(yaml.safe_load(SALT_YAML.read_text())["pseudo_camera"]["ros__parameters"] or {})
    defaults = {spec.name: spec.default for spec in pseudo_camera_node.PARAMS}
    assert set(section) <= set(defaults)
    assert not {name for name, value in section.items() if value == defaults[name]}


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
