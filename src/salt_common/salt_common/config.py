"""One source for a stage's parameters: its config dataclass (pure, no rclpy).

A stage core's config is a (nested) dataclass; each field a user may set is a ``knob``: its one default,
its description and its one set of bounds live on the field. From it:

* ``param_specs(Config)`` gives the ROS parameters (``ParamSpec``), nested groups as dotted names
  (``prompts.fine_eps_m``), which ``declare_parameters`` declares with descriptions and ranges;
* ``config_from_params(Config, values)`` builds the config from the declared values;
* ``check_knobs(config)`` checks every knob against its bounds (a config's ``validate`` calls it), so a
  config built in Python is refused exactly as a ROS parameter would be.

Fields without ``knob`` metadata are internal (derived or fixed) and are not parameters. Model: KISS-ICP's
one nested ``KISSConfig`` per pipeline.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

from salt_common.params import ParameterValueError, ParamSpec

__all__ = ["check_knobs", "config_from_params", "knob", "knob_names", "param_specs", "validated"]

_KNOB = "salt_knob"


def knob(default: Any, doc: str, *, min_value: float | None = None, max_value: float | None = None,
         choices: tuple[Any, ...] = ()) -> Any:
    """A dataclass field that is a user parameter: default, description and bounds in one place.
    A list default is copied per instance."""
    metadata = {_KNOB: ParamSpec("", default, doc, min_value, max_value, tuple(choices))}
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _groups_and_knobs(config_type: type) -> tuple[dict[str, type], dict[str, ParamSpec]]:
    hints = typing.get_type_hints(config_type)
    groups, knobs = {}, {}
    for f in dataclasses.fields(config_type):
        if _KNOB in f.metadata:
            knobs[f.name] = f.metadata[_KNOB]
        elif dataclasses.is_dataclass(hints.get(f.name)):
            groups[f.name] = hints[f.name]
    return groups, knobs


def param_specs(config_type: type, prefix: str = "") -> list[ParamSpec]:
    """The ROS parameters of a config dataclass: one per knob, nested groups as ``group.name``."""
    groups, knobs = _groups_and_knobs(config_type)
    specs = [dataclasses.replace(spec, name=prefix + name) for name, spec in knobs.items()]
    for name, group in groups.items():
        specs += param_specs(group, f"{prefix}{name}.")
    return specs


def knob_names(config_type: type) -> list[str]:
    """Dotted names of every knob (what ``param_specs`` declares)."""
    return [spec.name for spec in param_specs(config_type)]


def config_from_params(config_type: type, values: dict[str, Any], prefix: str = "", **fixed: Any) -> Any:
    """A config built from parameter values by dotted name (knobs missing from ``values`` keep their
    default); ``fixed``: fields of the top level given by the caller (internal, not parameters)."""
    groups, knobs = _groups_and_knobs(config_type)
    kwargs: dict[str, Any] = {name: values[prefix + name] for name in knobs if prefix + name in values}
    for name, group in groups.items():
        kwargs[name] = config_from_params(group, values, f"{prefix}{name}.")
    kwargs.update(fixed)
    return config_type(**kwargs)


def check_knobs(config: Any, prefix: str = "") -> None:
    """Raise ValueError naming the first knob (dotted) whose value is of the wrong type or out of bounds."""
    groups, knobs = _groups_and_knobs(type(config))
    for name, spec in knobs.items():
        try:
            spec.validate(getattr(config, name), "config")
        except ParameterValueError as error:
            reason = str(error).split(": ", 1)[1]
            raise ValueError(f"{prefix}{name}={getattr(config, name)!r}: {reason}") from None
    for name in groups:
        check_knobs(getattr(config, name), f"{prefix}{name}.")


def validated(config: Any, what: str, prefix: str = "") -> Any:
    """``config`` once its ``validate`` passed; a bad knob raises ValueError ``"<what>: <prefix><name>=..."``
    (``what``: whose parameters, e.g. ``"ground_split parameters"``)."""
    try:
        config.validate()
    except ValueError as error:
        raise ValueError(f"{what}: {prefix}{error}") from error
    return config
