"""The weights-free default segmenter: marker-based watershed (SALT Appendix B stand-in; pure core).

``WatershedSegmenter``: ``cv2.watershed`` over the pseudo-image, seeded by the prompts. LiDAR gaps are
filled first (morphological closing of the valid mask, nearest-valid fill of depth and colour, median
blur); the flooding image carries the pseudo-colour and a depth-discontinuity barrier, and each mask is
further cut to the depth-connected region of its seeds, so objects do not bleed across depth edges. Masks
are restricted to valid (rendered) pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from salt_common.config import check_knobs, knob
from salt_segmentation.prompts import FramePrompt
from salt_segmentation.segmenter_base import Masks, SegmenterFrame, SparseMask, check_inputs
from salt_segmentation.watershed_kernels import draw_markers, prepare_watershed, seed_mask_pixels

__all__ = ["BACKGROUND", "WatershedConfig", "WatershedSegmenter", "depth_edges", "fill_gaps", "prepare_frame"]

BACKGROUND = 1  # watershed marker label of empty space and negative clicks; objects are 2..


@dataclass
class WatershedConfig:
    close_px: int = knob(5, "closing kernel over the valid mask: LiDAR gaps narrower than this (px) are filled",
                         min_value=0, max_value=101)
    median_px: int = knob(5, "median blur of the gap-filled colour image (0 or 1 = off, else odd in [3, 31])",
                          min_value=0, max_value=31)
    depth_edge_abs_m: float = knob(0.5, "neighbours whose depths differ by > abs + rel * depth are a depth "
                                   "discontinuity: abs, m", min_value=0.0)
    depth_edge_rel: float = knob(0.05, "depth discontinuity: rel (per metre of depth)", min_value=0.0)
    seed_radius_px: int = knob(2, "prompts become discs of this radius in the marker image", min_value=0,
                               max_value=50)
    cut_at_depth_edges: bool = knob(True, "keep only the depth-connected region of a mask's seeds")
    min_mask_px: int = knob(1, "smaller masks are dropped", min_value=1)

    def validate(self) -> None:
        check_knobs(self)
        if self.median_px not in (0, 1) and (self.median_px % 2 == 0 or self.median_px < 3):
            raise ValueError(f"median_px={self.median_px!r}: must be 0, 1 or odd in [3, 31]")


def fill_gaps(rgb: np.ndarray, depth: np.ndarray, valid: np.ndarray, close_px: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(filled region, depth, rgb): the valid mask closed with a ``close_px`` ellipse; inside it, empty
    pixels take depth and colour of their nearest valid pixel. The nearest pixel comes from OpenCV's
    labelled distance transform (5x5 chamfer, ~4x faster than scipy's exact one; the gaps are a few
    pixels wide, where the two agree up to ties)."""
    region = _closed_region(valid, close_px)
    depth_f = np.where(valid, depth, 0.0).astype(np.float32)
    rgb_f = np.where(valid[..., None], rgb, 0).astype(np.uint8)
    gaps = np.flatnonzero(region & ~valid)
    if not valid.any() or not len(gaps):
        return region, depth_f, rgb_f
    nearest = np.flatnonzero(valid.ravel())[_nearest_valid_labels(valid).ravel()[gaps] - 1]
    depth_f.ravel()[gaps] = np.asarray(depth, dtype=np.float32).ravel()[nearest]
    rgb_f.reshape(-1, rgb_f.shape[-1])[gaps] = np.asarray(rgb).reshape(-1, rgb.shape[-1])[nearest]
    return region, depth_f, rgb_f


def _closed_region(valid: np.ndarray, close_px: int) -> np.ndarray:
    """The valid mask closed with a ``close_px`` ellipse (LiDAR gaps narrower than that filled)."""
    region = valid.copy()
    if close_px >= 2 and valid.any():
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_px, close_px))
        region |= cv2.morphologyEx(valid.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
    return region


def _nearest_valid_labels(valid: np.ndarray) -> np.ndarray:
    """Per pixel, the 1-based raster rank of its nearest valid pixel (OpenCV's DIST_LABEL_PIXEL: the
    zero pixels of the input are the features, numbered 1.. in raster order)."""
    _, labels = cv2.distanceTransformWithLabels((~valid).astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    return labels


def depth_edges(depth: np.ndarray, region: np.ndarray, abs_m: float, rel: float) -> np.ndarray:
    """Pixels on the *far* side of a depth discontinuity with a 4-neighbour (the near side keeps its
    pixels, so a thin occluder in front is not erased), and region pixels next to empty space."""
    edge = np.zeros(depth.shape, dtype=bool)
    # (first, second) neighbour pairs as views: rows r / r + 1, then columns c / c + 1
    for a, b, both, edge_a, edge_b in (
            (depth[:-1], depth[1:], region[:-1] & region[1:], edge[:-1], edge[1:]),
            (depth[:, :-1], depth[:, 1:], region[:, :-1] & region[:, 1:], edge[:, :-1], edge[:, 1:])):
        jump = both & (np.abs(a - b) > abs_m + rel * np.minimum(a, b))
        edge_a |= jump & (a > b)
        edge_b |= jump & (b > a)
    return edge


def prepare_frame(rgb: np.ndarray, depth: np.ndarray, valid: np.ndarray, config: WatershedConfig,
                  backend: str = "numba") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(region, gap-filled rgb, barrier, cut, markers) of one frame: the filled region (``fill_gaps``),
    barrier 255 at depth edges (``depth_edges``) and outside the region, cut = region minus edges as
    uint8 (its 4-connected parts are the depth-connected surfaces), markers = BACKGROUND outside the
    region. ``backend`` "numba" (one compiled pass, ``watershed_kernels``) or "numpy" (the reference):
    identical results."""
    if backend == "numpy":
        region, depth_f, rgb_f = fill_gaps(rgb, depth, valid, config.close_px)
        edge = depth_edges(depth_f, region, config.depth_edge_abs_m, config.depth_edge_rel)
        barrier = np.where(edge | ~region, 255, 0).astype(np.uint8)
        markers = np.where(region, 0, BACKGROUND).astype(np.int32)
        return region, rgb_f, barrier, (region & ~edge).astype(np.uint8), markers
    if backend != "numba":
        raise ValueError(f"backend={backend!r}: must be 'numba' or 'numpy'")
    region = _closed_region(valid, config.close_px)
    # no gap pixel reads the labels when there is no gap: skip the distance transform then
    nearest_label = _nearest_valid_labels(valid) if (region & ~valid).any() else np.zeros(valid.shape, np.int32)
    _, rgb_f, barrier, cut, markers = prepare_watershed(
        np.ascontiguousarray(rgb), np.ascontiguousarray(depth, dtype=np.float32), valid, region, nearest_label,
        config.depth_edge_abs_m, config.depth_edge_rel, BACKGROUND)
    return region, rgb_f, barrier, cut, markers


def _sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique`` by one sort (the union of an object's mask pieces): numpy's hash-based unique
    costs ~50 us a call more on small arrays."""
    values = np.sort(values, axis=None)
    if values.size < 2:
        return values
    keep = np.empty(values.size, dtype=bool)
    keep[0] = True
    np.not_equal(values[1:], values[:-1], out=keep[1:])
    return values[keep]


def _is_sorted(values: np.ndarray) -> bool:
    return values.size < 2 or bool((values[1:] > values[:-1]).all())


def _disc_offsets(radius: int) -> tuple[np.ndarray, np.ndarray]:
    r = np.arange(-radius, radius + 1)
    dr, dc = np.meshgrid(r, r, indexing="ij")
    inside = dr**2 + dc**2 <= radius**2
    return dr[inside], dc[inside]


class WatershedSegmenter:
    """Marker-based watershed, per frame (no temporal model: the 4D-consistent prompts carry the ids)."""

    def __init__(self, config: WatershedConfig | None = None):
        self.config = config or WatershedConfig()
        self.config.validate()

    def segment(self, frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]) -> list[Masks]:
        return [{object_id: mask.dense() for object_id, mask in masks.items()}
                for masks in self.segment_sparse(frames, prompts)]

    def segment_sparse(self, frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]
                       ) -> list[dict[int, SparseMask]]:
        """``segment`` with each mask as its pixels (``SparseMask``): what unprojection reads, without
        a full boolean image per object (~370 per superframe)."""
        check_inputs(frames, prompts)
        return [self.segment_frame_sparse(frame, frame_prompts)
                for frame, frame_prompts in zip(frames, prompts, strict=True)]

    def segment_frame(self, frame: SegmenterFrame, prompts: Sequence[FramePrompt]) -> Masks:
        return {object_id: mask.dense() for object_id, mask in self.segment_frame_sparse(frame, prompts).items()}

    def segment_frame_sparse(self, frame: SegmenterFrame, prompts: Sequence[FramePrompt]) -> dict[int, SparseMask]:
        cfg = self.config
        rgb = np.asarray(frame.rgb, dtype=np.uint8)
        depth = np.asarray(frame.depth, dtype=np.float32)
        valid = frame.valid & (depth > 0)
        height, width = depth.shape
        if not prompts or not valid.any():
            return {}
        region, rgb_f, barrier, cut, markers = prepare_frame(rgb, depth, valid, cfg)
        # Flooding image: cv2.watershed floods by the largest channel difference between neighbours, so a
        # 255 step at depth edges and at empty space makes them the last pixels any basin crosses.
        if cfg.median_px >= 3:
            rgb_f = cv2.medianBlur(rgb_f, cfg.median_px)
        image = cv2.merge([cv2.cvtColor(rgb_f, cv2.COLOR_RGB2GRAY), barrier, barrier])
        dr, dc = _disc_offsets(cfg.seed_radius_px)
        negatives = [np.asarray(p.negative, dtype=np.int64).reshape(-1, 2) for p in prompts]
        positives = [np.asarray(p.positive, dtype=np.int64).reshape(-1, 2) for p in prompts]
        positive_starts = np.zeros(len(prompts) + 1, dtype=np.int64)
        np.cumsum([len(p) for p in positives], out=positive_starts[1:])
        seed_prompt, seed_starts, seed_rows, seed_cols = draw_markers(
            markers, np.ascontiguousarray(region), np.concatenate(negatives), np.concatenate(positives),
            positive_starts, dr.astype(np.int64), dc.astype(np.int64), BACKGROUND)
        if not seed_prompt.size:
            return {}
        basins = cv2.watershed(image, markers)
        # watershed lines (-1) between two basins: give them to a neighbouring basin (3x3 max)
        lines = basins == -1
        if lines.any():  # basin ids are small integers: exact in float32, which OpenCV dilates fast
            grown = cv2.dilate(basins.astype(np.float32), np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
            basins = np.where(lines, grown.astype(np.int32), basins)

        if cfg.cut_at_depth_edges:
            # 4-connected parts (ndimage.label's default); the numbering does not matter, only the sets
            n_parts, parts = cv2.connectedComponents(cut, connectivity=4)
            n_parts -= 1  # label 0 is the background
        else:
            parts, n_parts = region.astype(np.int32), 1
        # An object's mask: the basins its seeds ended in (a duplicate prompt whose marker another
        # overwrote gets that one's mask: 3D / 4D NMS see the duplicate), cut to the depth-connected
        # parts holding its seeds; all seeds in one compiled pass (watershed_kernels.seed_mask_pixels).
        pixels, starts = seed_mask_pixels(
            np.ascontiguousarray(basins, dtype=np.int32), np.ascontiguousarray(parts, dtype=np.int32),
            np.ascontiguousarray(valid), int(n_parts), seed_starts, seed_rows, seed_cols, int(cfg.min_mask_px),
            BACKGROUND)
        pixels_of: dict[int, list[np.ndarray]] = {}
        for s, p in enumerate(seed_prompt):
            if starts[s + 1] > starts[s]:
                pixels_of.setdefault(int(prompts[p].object_id), []).append(pixels[starts[s]:starts[s + 1]])
        # one basin's pixels are in raster order already; several basins (or seeds) need a sort
        return {object_id: SparseMask((height, width), pieces[0] if len(pieces) == 1 and _is_sorted(pieces[0])
                                      else _sorted_unique(np.concatenate(pieces)))
                for object_id, pieces in pixels_of.items()}
