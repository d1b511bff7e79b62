"""The procedural scenarios (urban, urban_real, indoor, campus), each built from a seed.

``urban`` is the easy street (classes kept apart); ``urban_real`` (scene_real.py) is the
realistic one, where classes touch as on real streets and the sensor is imperfect.
"""

from __future__ import annotations

import numpy as np

from salt_sim.scene import Scene
from salt_sim.scene_campus import campus
from salt_sim.scene_indoor import indoor
from salt_sim.scene_real import urban_real
from salt_sim.scene_urban import urban

__all__ = ["SCENARIOS", "build_scene"]

SCENARIOS = ("urban", "urban_real", "indoor", "campus")
_SCENARIO_CODE = {"urban": 1, "indoor": 2, "campus": 3, "urban_real": 4}


def build_scene(name: str, seed: int) -> Scene:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")
    rng = np.random.default_rng([int(seed), _SCENARIO_CODE[name]])
    return {"urban": urban, "urban_real": urban_real, "indoor": indoor, "campus": campus}[name](rng, seed)
