"""SALT-ROS data alignment core (SALT Sec. 3.3, Algorithm 1, Appendix B), importable without rclpy.

Modules: ``render`` (voxel hull renderer and point splat), ``pseudo_colour`` (Eq. hsi with batch
statistics), ``rig`` (co-visible pseudo-camera rig, BEV / origin-view ablations), ``optimise``
(Eq. t / Eq. r greedy batched search), ``texture_distance`` (frequency statistics and the texture
distance h), ``metric_net`` + ``metric_cli`` (deep fast clustering metric network, ``salt train-metric``),
``synthetic`` (synthetic superframes for tests and benchmarks).

The stage cores (pure: no rclpy), importable from the package; each is loaded on first use, so importing
one module of the package does not import the others."""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "PseudoCameraConfig": "pseudo_camera",
    "PseudoCameraStage": "pseudo_camera",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
