"""A stage's config dataclass is the one source of its parameters: defaults, descriptions, bounds."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from salt_common.config import check_knobs, config_from_params, knob, knob_names, param_specs


@dataclass
class Inner:
    eps_m: float = knob(0.6, "neighbourhood radius, m", min_value=0.01, max_value=10.0)
    backend: str = knob("grid", "which DBSCAN", choices=("grid", "sklearn"))


@dataclass
class Outer:
    window_frames: int = knob(10, "frames per window", min_value=1, max_value=100)
    topics: list = knob(["/a"], "input topics")
    inner: Inner = field(default_factory=Inner)
    derived_cells: int = 7  # internal: not a parameter

    def validate(self) -> None:
        check_knobs(self)


def test_specs_carry_the_fields_default_doc_and_bounds_with_nested_names():
    specs = {spec.name: spec for spec in param_specs(Outer)}
    assert list(specs) == ["window_frames", "topics", "inner.eps_m", "inner.backend"] == knob_names(Outer)
    assert specs["inner.eps_m"].default == 0.6 and specs["inner.eps_m"].max_value == 10.0
    assert specs["inner.backend"].choices == ("grid", "sklearn")
    assert "derived_cells" not in specs


def test_config_from_values_by_dotted_name_keeps_other_defaults():
    config = config_from_params(Outer, {"inner.eps_m": 1.2, "window_frames": 3}, derived_cells=9)
    assert config == Outer(window_frames=3, inner=Inner(eps_m=1.2), derived_cells=9)
    assert Outer().topics is not Outer().topics  # list defaults are not shared


def test_bounds_are_checked_the_same_way_in_python():
    Outer().validate()
    with pytest.raises(ValueError, match=r"inner\.eps_m=20\.0: 20\.0 is above the maximum 10\.0"):
        Outer(inner=Inner(eps_m=20.0)).validate()
    with pytest.raises(ValueError, match=r"inner\.backend='x': 'x' is not one of"):
        Outer(inner=Inner(backend="x")).validate()
    with pytest.raises(ValueError, match=r"window_frames=2\.5: expected int"):
        Outer(window_frames=2.5).validate()
