"""Declared, described and validated ROS parameters.

``ParamSpec`` lists are pure data (testable without ROS); ``declare_parameters``
declares them on a node with descriptions and ranges and refuses a bad value at
start with the parameter's name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


class ParameterValueError(ValueError):
    """A parameter out of range or of the wrong type; the message names it."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[Any, ...] = field(default_factory=tuple)

    def validate(self, value: Any, node_name: str = "?") -> Any:
        where = f"parameter '{node_name}.{self.name}'"
        expected = type(self.default)
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(self.default, list):
            if not isinstance(value, (list, tuple)):
                raise ParameterValueError(f"{where}: expected a list, got {type(value).__name__} {value!r}")
            value = list(value)
        elif not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
            raise ParameterValueError(
                f"{where}: expected {expected.__name__}, got {type(value).__name__} {value!r}")
        numbers = value if isinstance(value, list) else [value]
        for number in numbers:
            if isinstance(number, (int, float)) and not isinstance(number, bool):
                if self.min_value is not None and number < self.min_value:
                    raise ParameterValueError(f"{where}: {number} is below the minimum {self.min_value}")
                if self.max_value is not None and number > self.max_value:
                    raise ParameterValueError(f"{where}: {number} is above the maximum {self.max_value}")
        if self.choices and value not in self.choices:
            raise ParameterValueError(f"{where}: {value!r} is not one of {list(self.choices)}")
        return value


def declare_parameters(node: Any, specs: list[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node`` and return the validated values by name."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException, ParameterException, ParameterUninitializedException
    from rclpy.parameter import Parameter

    values: dict[str, Any] = {}
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description, dynamic_typing=True)
        if spec.choices:
            descriptor.additional_constraints = f"one of {list(spec.choices)}"
        if isinstance(spec.default, float) and spec.min_value is not None and spec.max_value is not None:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(spec.min_value), to_value=float(spec.max_value))]
        elif (isinstance(spec.default, int) and not isinstance(spec.default, bool)
              and spec.min_value is not None and spec.max_value is not None):
            descriptor.integer_range = [IntegerRange(
                from_value=int(spec.min_value), to_value=int(spec.max_value))]
        default = spec.default
        if isinstance(default, list) and not default:
            default = Parameter.Type.STRING_ARRAY  # an empty list has no type of its own ...
            descriptor.dynamic_typing = False  # ... and rclpy refuses a typed declaration with dynamic typing
        try:
            node.declare_parameter(spec.name, default, descriptor)
        except (InvalidParameterTypeException, ParameterException) as error:
            raise ParameterValueError(f"parameter '{node.get_name()}.{spec.name}': {error}") from error
        try:
            raw = node.get_parameter(spec.name).value
        except ParameterUninitializedException:  # a typed empty-list default that nobody overrode
            raw = []
        if raw is None and isinstance(spec.default, list):
            raw = []
        values[spec.name] = spec.validate(raw, node.get_name())
    return values


#: parameters rclpy declares on every node by itself
ROS_OWN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})


def refuse_unknown_parameters(node: Any) -> None:
    """Raise ParameterValueError when the parameter file (or overrides) gives ``node`` a parameter it never
    declared: rclpy ignores those without a word, so a misspelt ``fine_eps`` for ``fine_eps_m`` would run
    with the default. Call once the node has declared everything; names the nearest declared parameter."""
    _refuse_unknown(set(node._parameter_overrides), set(node._parameters), node.get_name())


def _refuse_unknown(given: set[str], declared: set[str], node_name: str) -> None:
    """ParameterValueError naming each given name that is not declared (and not rcl's own), with the nearest."""
    import difflib

    unknown = sorted(given - declared - ROS_OWN_PARAMETERS)
    if unknown:
        hints = []
        for name in unknown:
            near = difflib.get_close_matches(name, sorted(declared), n=1, cutoff=0.5)
            hints.append(f"'{node_name}.{name}'" + (f" (did you mean '{near[0]}'?)" if near else ""))
        raise ParameterValueError(f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(hints)}: "
                                  f"not a parameter of node '{node_name}'")


def flatten_groups(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested maps of a parameter file (``fusion: {use_4d_nms: false}``) as dotted names, as rcl reads them."""
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat.update(flatten_groups(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def values_from_mapping(specs: list[ParamSpec], given: dict[str, Any], node_name: str,
                        ignored: frozenset[str] = frozenset()) -> dict[str, Any]:
    """What ``declare_parameters`` + ``refuse_unknown_parameters`` give a node, without ROS: every spec's
    validated value (the default when not given); a name no spec declares (and not in ``ignored``) is
    refused with the nearest declared one."""
    flat = flatten_groups(given)
    _refuse_unknown(set(flat) - ignored, {spec.name for spec in specs}, node_name)
    return {spec.name: spec.validate(flat.get(spec.name, spec.default), node_name) for spec in specs}
