"""Image segments from a promptable segmenter (SAM2 with a checkpoint), prompted by the LiDAR segments.

The weights-free default (``image_segments``, Felzenszwalb in Lab) follows colour edges; on real images a
promptable model follows objects. Each LiDAR segment (object, or ground region) with enough points seen in
the image is one prompt: its seen points' pixels nearest the segment's median pixel are the positive
points. The masks that come back are painted into one segment image, the larger ones first, so a small
object in front of a large one keeps its own mask; pixels no mask covers are -1 (their points keep their
LiDAR labels). The refinement then reads this image as it reads the Felzenszwalb one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from salt_common.config import check_knobs, knob

from .association import Association

if TYPE_CHECKING:
    from salt_segmentation.segmenter_base import Segmenter

__all__ = ["PromptConfig", "masks_to_segments", "prompted_image_segments", "segment_prompts"]


@dataclass
class PromptConfig:
    """How the LiDAR segments prompt the image segmenter (ROS: ``camera.prompts.<name>``)."""

    min_points: int = knob(30, "a LiDAR segment with at least this many points seen in the image is prompted",
                           min_value=1, max_value=1_000_000)
    points_per_prompt: int = knob(3, "positive pixels per prompt: the segment's seen points nearest its median "
                                  "pixel", min_value=1, max_value=64)
    ground: bool = knob(True, "prompt the ground regions too (else objects only)")

    def validate(self) -> None:
        check_knobs(self)


def segment_prompts(pixel_rc: np.ndarray, labels: np.ndarray, seen: np.ndarray, is_ground: np.ndarray,
                    config: PromptConfig) -> tuple[np.ndarray, list[np.ndarray]]:
    """(segment ids (K,), per id its positive pixels (n, 2) as (x = column, y = row), SAM's order) of the LiDAR
    segments (``labels`` > 0) with ``config.min_points`` points ``seen``; ``pixel_rc`` (N, 2) row, column."""
    keep = seen & (labels > 0) & (config.ground | ~is_ground)
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        return np.zeros(0, np.uint32), []
    ids, inverse, counts = np.unique(labels[idx], return_inverse=True, return_counts=True)
    order = np.argsort(inverse, kind="stable")  # the seen points grouped by segment
    starts = np.concatenate([[0], np.cumsum(counts)])
    out_ids, out_pixels = [], []
    for k in np.flatnonzero(counts >= config.min_points):  # per segment (tens a frame), not per point
        members = idx[order[starts[k]:starts[k + 1]]]
        rc = pixel_rc[members].astype(np.float64)
        distance = np.abs(rc - np.median(rc, axis=0)).sum(axis=1)
        nearest = members[np.argsort(distance, kind="stable")[:config.points_per_prompt]]
        out_ids.append(ids[k])
        out_pixels.append(pixel_rc[nearest][:, ::-1].astype(np.int32))
    return np.asarray(out_ids, dtype=np.uint32), out_pixels


def masks_to_segments(masks: dict[int, np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32 segment image of the masks (one segment 0..K-1 per non-empty mask, in the masks' id
    order): the larger masks painted first, the smaller on top; -1 where no mask is."""
    out = np.full(shape, -1, dtype=np.int32)
    items = [(object_id, np.asarray(mask, dtype=bool)) for object_id, mask in sorted(masks.items())]
    items = [(object_id, mask) for object_id, mask in items if mask.shape == tuple(shape) and mask.any()]
    areas = [int(mask.sum()) for _, mask in items]
    for segment in sorted(range(len(items)), key=lambda k: -areas[k]):
        out[items[segment][1]] = segment
    return out


def prompted_image_segments(image_rgb: np.ndarray, association: Association, labels: np.ndarray,
                            is_ground: np.ndarray, bounds: tuple[int, int, int, int], segmenter: Segmenter,
                            config: PromptConfig) -> np.ndarray:
    """(h, w) int32 segment image of the crop ``image_rgb`` (the part ``bounds`` = (row0, row1, col0, col1) of
    the camera image) from ``segmenter`` prompted by the LiDAR segments seen there; all -1 without prompts."""
    from salt_segmentation.prompts import FramePrompt
    from salt_segmentation.segmenter_base import SegmenterFrame

    r0, r1, c0, c1 = bounds
    rc = association.pixel_rc.astype(np.int64) - [r0, c0]
    inside = association.visible & (rc[:, 0] >= 0) & (rc[:, 0] < r1 - r0) & (rc[:, 1] >= 0) & (rc[:, 1] < c1 - c0)
    ids, pixels = segment_prompts(rc, labels, inside, is_ground, config)
    shape = (r1 - r0, c1 - c0)
    if ids.size == 0:
        return np.full(shape, -1, dtype=np.int32)
    prompts = [FramePrompt(int(object_id), positive, np.zeros((0, 2), np.int32))
               for object_id, positive in zip(ids, pixels, strict=True)]
    frame = SegmenterFrame(np.ascontiguousarray(image_rgb, dtype=np.uint8), np.ones(shape, np.float32))
    masks = segmenter.segment([frame], [prompts])[0]
    return masks_to_segments(masks, shape)
