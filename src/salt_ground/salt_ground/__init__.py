"""Ground split (Patchwork++) and ground ids: regions that stop at class borders, or the paper's fuzzy c-means.

The stage cores (pure: no rclpy), importable from the package; each is loaded on first use, so importing
one module of the package does not import the others."""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "GroundClusterConfig": "ground_cluster",
    "GroundClusterStage": "ground_stages",
    "GroundClusterer": "ground_cluster",
    "GroundRegionConfig": "ground_regions",
    "GroundRegions": "ground_regions",
    "GroundSplitConfig": "ground_split",
    "GroundSplitStage": "ground_stages",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
