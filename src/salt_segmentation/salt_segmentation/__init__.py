"""Zero-shot 4D segmentation (SALT Sec. 3.4): prompts, promptable segmenters (watershed, SAM2),
Algorithm 2, 4D NMS; the live profile's voxel map; the baseline labeler.

The stage cores (pure: no rclpy), importable from the package; each is loaded on first use, so importing
one module of the package does not import the others."""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "LabelSpace": "label_space",
    "LiveMapConfig": "live_map",
    "LiveObjectMap": "live_map",
    "PipelineConfig": "pipeline",
    "SegmentationStage": "segmentation_stage",
    "ZeroShotSegmentation": "pipeline",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
