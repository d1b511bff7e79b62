"""The segmentation stage's core around ``ZeroShotSegmentation`` (pure core, no rclpy): its config from
parameter values, and the pipeline's finished frames as one segment id per point of the merged cloud.

The segmentation node joins its three inputs by frame index and calls this; the composed runner
(``salt_bringup.composed``) hands the same inputs over in memory and calls the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from salt_common.config import config_from_params
from salt_common.wire import NO_VOXEL
from salt_segmentation.label_space import fill_frame_voxels, frame_point_labels
from salt_segmentation.pipeline import PipelineConfig, ZeroShotSegmentation

__all__ = ["FrameMeta", "LabelledFrame", "SegmentationStage", "fallback_labels", "pipeline_config"]


def pipeline_config(params: dict[str, Any], node_name: str = "segmentation") -> PipelineConfig:
    """The stage's config from the declared parameters; a bad value is refused naming its ROS parameter."""
    config: PipelineConfig = config_from_params(PipelineConfig, params)
    if config.backend == "sam2" and not config.sam2.checkpoint and not config.sam2.allow_random_weights:
        raise ValueError(f"parameter '{node_name}.sam2.checkpoint' is empty: backend 'sam2' needs a checkpoint (no "
                         "weights ship or download here); use backend 'watershed' without one")
    try:
        config.validate()  # the config's own checks, reported with the ROS parameter's (dotted) name
    except ValueError as error:
        raise ValueError(f"parameter '{node_name}.{str(error).split('=', 1)[0]}': {error}") from None
    return config


@dataclass
class FrameMeta:
    """What the labels of a frame need once the pipeline has finished it."""

    header: Any  # the caller's own: the node's std_msgs/Header of the centre frame, the composed runner's stamp
    frame_index: int
    point_voxel: np.ndarray
    ground: np.ndarray
    centres: np.ndarray  # superframe voxel centres: unlabelled voxels take their nearest labelled one


@dataclass
class LabelledFrame:
    frame_index: int
    header: Any
    labels: np.ndarray  # (N,) uint32 segment id per point of the merged cloud


def fallback_labels(point_voxel: np.ndarray | None, ground: np.ndarray | None) -> np.ndarray:
    """Labels of a frame the segmentation could not finish: its ground ids, objects 0."""
    n = len(ground) if ground is not None else len(point_voxel)
    labels = np.asarray(ground, dtype=np.uint32).copy() if ground is not None else np.zeros(n, np.uint32)
    if point_voxel is not None and len(point_voxel) == n:
        labels[np.asarray(point_voxel, dtype=np.uint32) != NO_VOXEL] = 0
    return labels


class SegmentationStage:
    """``pipeline.push(SuperframeInput with a FrameMeta)`` gives finished frames; ``labelled`` turns them into
    point labels. A frame whose segmentation raised is ``mark_failed``: its fallback labels went out then."""

    def __init__(self, config: PipelineConfig, fill_unlabelled_voxels: bool = True) -> None:
        self.pipeline = ZeroShotSegmentation(config)
        self.fill_unlabelled_voxels = fill_unlabelled_voxels
        self.failed_frames: set[int] = set()

    def mark_failed(self, frame_index: int) -> None:
        self.failed_frames.add(int(frame_index))

    def labelled(self, finals: list[Any]) -> list[LabelledFrame]:
        out = []
        for final in finals:
            if final.frame_index in self.failed_frames:
                continue  # its fallback labels went out when it failed
            meta: FrameMeta = final.meta
            voxel_labels = final.voxel_labels
            if self.fill_unlabelled_voxels:
                voxel_labels = fill_frame_voxels(meta.point_voxel, voxel_labels, meta.centres)
            labels = frame_point_labels(meta.point_voxel, voxel_labels, meta.ground)
            out.append(LabelledFrame(meta.frame_index, meta.header, labels))
        return out

    def flush(self) -> list[LabelledFrame]:
        return self.labelled(self.pipeline.flush())
