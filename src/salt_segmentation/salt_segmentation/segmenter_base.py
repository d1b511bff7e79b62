"""The promptable segmenter interface and its frame and mask types (SALT Sec. 3.4; pure core, no rclpy).

``segment(frames, prompts)``: the frames of one pseudo-camera (a video, in frame order) and, per frame,
the prompts of that frame (``FramePrompt``: object id, positive and negative pixels) -> per frame a dict
``{object_id: bool mask (H, W)}``. Masks of different objects may overlap; fusion resolves that in 3D.

The backends: ``watershed.WatershedSegmenter`` (default, weights-free) and ``sam2_backend.Sam2Segmenter``;
``segmenter_pool`` builds one from its config (``make_segmenter``) and runs several videos on a process pool.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from salt_common.wire import NO_VOXEL
from salt_segmentation.prompts import FramePrompt

__all__ = ["Masks", "PixelMask", "Segmenter", "SegmenterFrame", "SparseMask", "check_inputs", "mask_pixels"]


@dataclass
class SegmenterFrame:
    """One pseudo-image: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 (0 = empty) and the per-pixel
    ``voxel_index`` (H, W) uint32 (``NO_VOXEL`` = empty; optional, depth alone decides validity)."""

    rgb: np.ndarray
    depth: np.ndarray
    voxel_index: np.ndarray | None = None

    @property
    def valid(self) -> np.ndarray:
        if self.voxel_index is not None:
            return np.asarray(self.voxel_index) != NO_VOXEL
        return np.asarray(self.depth) > 0


Masks = dict[int, np.ndarray]


class PixelMask(np.ndarray):
    """A boolean mask (H, W) that also carries its pixels as sorted flat indices, so a consumer that
    only needs the pixels (unprojection: ~40 masks x 8 images per frame) reads those instead of
    scanning the whole image per mask. Any array derived from it (a slice, ``mask & other``) is a
    plain mask again: ``pixels`` is None there."""

    pixels: np.ndarray | None

    @classmethod
    def from_pixels(cls, shape: tuple[int, int], pixels: np.ndarray) -> PixelMask:
        mask = np.zeros(shape, dtype=bool)
        mask.ravel()[pixels] = True
        out = mask.view(cls)
        out.pixels = pixels
        return out

    def __array_finalize__(self, obj: object) -> None:
        self.pixels = None


@dataclass(frozen=True)
class SparseMask:
    """A mask as its pixels only: ``shape`` (H, W) and sorted flat ``pixels``. ``dense()`` (or
    ``np.asarray``) gives the boolean image, a ``PixelMask`` that keeps the pixels."""

    shape: tuple[int, int]
    pixels: np.ndarray

    def dense(self) -> PixelMask:
        return PixelMask.from_pixels(self.shape, self.pixels)

    def __array__(self, dtype: object = None, copy: object = None) -> np.ndarray:
        mask = np.asarray(self.dense())
        return mask if dtype is None else mask.astype(dtype)


def mask_pixels(mask: np.ndarray | SparseMask) -> np.ndarray:
    """Flat indices of a mask's pixels in raster order (what ``index[mask]`` visits)."""
    pixels = getattr(mask, "pixels", None)
    return pixels if pixels is not None else np.flatnonzero(np.asarray(mask, dtype=bool))


class Segmenter(Protocol):
    def segment(self, frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]) -> list[Masks]:
        ...


def check_inputs(frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]) -> None:
    """A segmenter's arguments: one prompt list per frame, (H, W, 3) uint8 images with depth (and voxel
    index) maps of the same size; raises ``ValueError`` naming the frame otherwise."""
    if len(frames) != len(prompts):
        raise ValueError(f"{len(frames)} frames but prompts for {len(prompts)} frames")
    for index, frame in enumerate(frames):
        rgb = np.asarray(frame.rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"frame {index}: rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
        if np.asarray(frame.depth).shape != rgb.shape[:2]:
            raise ValueError(f"frame {index}: depth {np.asarray(frame.depth).shape} != image {rgb.shape[:2]}")
        if frame.voxel_index is not None and np.asarray(frame.voxel_index).shape != rgb.shape[:2]:
            raise ValueError(f"frame {index}: voxel_index shape != image {rgb.shape[:2]}")
