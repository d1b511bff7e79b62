"""Shared checks of the stage parameter tests: a node declares every knob of its config dataclass once, with
the dataclass default, description and bounds, and salt.yaml restates none of the defaults."""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest

from salt_common.config import param_specs
from salt_common.params import ParamSpec

__all__ = ["SALT_YAML", "check_knobs_declared", "check_no_default_restated", "flat", "ros"]

SALT_YAML = Path(__file__).resolve().parents[1] / "src/salt_bringup/salt_bringup/config/salt.yaml"


def flat(section: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A ros__parameters map with nested groups as dotted names (as rcl gives them)."""
    out: dict[str, Any] = {}
    for key, value in section.items():
        out.update(flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key: value})
    return out


def check_knobs_declared(params: Sequence[ParamSpec], config_type: type, prefix: str = "") -> dict[str, ParamSpec]:
    """Every knob of ``config_type`` (nested groups as dotted names, under ``prefix``) is in ``params``
    exactly as ``param_specs`` makes it (default, description, bounds, choices), its default is the
    dataclass default and it has a description; no name is declared twice. Returns the declared specs
    by name."""
    declared = {spec.name: spec for spec in params}
    assert len(declared) == len(params)  # nothing declared twice
    config = config_type()
    for spec in param_specs(config_type, prefix):
        assert declared.get(spec.name) == spec, spec.name
        assert spec.description, spec.name
        value: Any = config
        for part in spec.name[len(prefix):].split("."):
            value = getattr(value, part)
        assert value == spec.default, spec.name
    return declared


def check_no_default_restated(given: Mapping[str, Any], params: Sequence[ParamSpec]) -> None:
    """``given`` (a node's salt.yaml section, nested or dotted) names only declared parameters and sets
    none of them to its default."""
    given = flat(given)
    defaults = {spec.name: spec.default for spec in params}
    assert set(given) <= set(defaults), f"not parameters of the node: {sorted(set(given) - set(defaults))}"
    restated = sorted(name for name, value in given.items() if value == defaults[name])
    assert not restated, f"salt.yaml restates the defaults of {restated}"


@pytest.fixture
def ros() -> Iterator[Any]:
    """An rclpy context on a domain of its own (loopback only) for nodes built in the test process."""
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
