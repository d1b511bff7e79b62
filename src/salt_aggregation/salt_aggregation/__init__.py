"""Odometry (KISS-ICP with the IMU prior, multi-LiDAR merge), keyframes and superframes (SALT Sec. 3.2).

The stage cores (pure: no rclpy), importable from the package; each is loaded on first use, so importing
one module of the package does not import the others."""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "FrameSynchroniser": "sync",
    "KeyframeConfig": "keyframes",
    "KeyframeSelector": "keyframes",
    "OdometryConfig": "odometry",
    "OdometryFrame": "odometry_stage",
    "OdometryStage": "odometry_stage",
    "Superframe": "superframe",
    "SuperframeBuilder": "superframe",
    "SuperframeConfig": "superframe",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
