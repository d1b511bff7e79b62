"""LiDAR points -> pixels of one camera image, with occlusion handling (a splatted, coarse depth buffer).

A LiDAR scan is sparse in a camera image (64 beams over 1200 rows: gaps of many pixels between the
rows), so a per-pixel z-buffer would let far points "see through" the gaps between near ones. The depth
buffer is therefore kept on a grid of ``cell_px`` x ``cell_px`` pixels: each cell holds the smallest
depth of the points that fall in it (``np.minimum.at``), then that minimum is spread over the
``splat_px`` neighbouring cells (a grey-scale erosion, i.e. a minimum filter). A point is visible when
its depth is within ``depth_tolerance_m + depth_tolerance_rel * depth`` of its cell's buffered depth:
the relative part lets a surface seen at a grazing angle (the ground far away) keep its points.
Points outside every image (or hidden) keep ``visible = False`` and are left to the LiDAR-only path.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .camera_model import CameraModel

__all__ = ["Association", "associate", "point_segments", "point_values", "visible_bounds"]


@dataclass
class Association:
    """Per point of the cloud: its pixel (row, col) in the image (0, 0 where not visible), whether it is
    visible in the image (in front, inside, not hidden), and its depth along the optical axis (NaN behind)."""

    pixel_rc: np.ndarray  # (N, 2) int32
    visible: np.ndarray  # (N,) bool
    depth_m: np.ndarray  # (N,) float32
    image_hw: tuple[int, int] = (0, 0)  # the camera image's (height, width)

    @property
    def n_visible(self) -> int:
        return int(self.visible.sum())


def associate(points_lidar: np.ndarray, T_cam_from_lidar: np.ndarray, model: CameraModel,
              depth_tolerance_m: float = 0.5, splat_px: int = 8, cell_px: int = 4,
              depth_tolerance_rel: float = 0.05) -> Association:
    """Project ``points_lidar`` (N, 3), LiDAR frame, into ``model``'s image through ``T_cam_from_lidar``
    (4x4) and hide the points that lie behind nearer ones.

    ``splat_px``: radius (pixels) over which a point occludes the points behind it (rounded up to whole
    cells of ``cell_px`` pixels); 0 disables the occlusion test (every projected point is visible).
    """
    pts = np.asarray(points_lidar, dtype=np.float64).reshape(-1, 3)
    n = pts.shape[0]
    T = np.asarray(T_cam_from_lidar, dtype=np.float64)
    # x' = R x + t column by column (a (N, 3) @ (3, 3) product goes to a multi-threaded BLAS that spins)
    cam = np.empty_like(pts)
    for i in range(3):
        cam[:, i] = T[i, 0] * pts[:, 0] + T[i, 1] * pts[:, 1] + T[i, 2] * pts[:, 2] + T[i, 3]
    depth = cam[:, 2].astype(np.float32)
    # only the points in front are projected; (0, 0, 0) is a LiDAR's "no return"
    front = np.flatnonzero((cam[:, 2] > model.min_depth_m) & np.isfinite(cam).all(axis=1)
                           & (np.abs(pts).sum(axis=1) > 0))
    uv = np.full((n, 2), np.nan)
    inside = np.zeros(n, dtype=bool)
    uv[front], inside[front] = model.project(cam[front])
    pixel_rc = np.zeros((n, 2), dtype=np.int32)
    idx = np.flatnonzero(inside)
    rows = np.clip(uv[idx, 1].astype(np.int32), 0, model.height - 1)
    cols = np.clip(uv[idx, 0].astype(np.int32), 0, model.width - 1)
    pixel_rc[idx, 0] = rows
    pixel_rc[idx, 1] = cols
    visible = inside.copy()
    if splat_px > 0 and idx.size:
        cell = max(1, int(cell_px))
        gh, gw = (model.height + cell - 1) // cell, (model.width + cell - 1) // cell
        flat = (rows // cell) * gw + cols // cell
        buffer = np.full(gh * gw, np.inf, dtype=np.float32)
        np.minimum.at(buffer, flat, depth[idx])
        radius = max(1, -(-int(splat_px) // cell))  # cells, rounded up
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        grid = buffer.reshape(gh, gw)
        grid = np.where(np.isfinite(grid), grid, np.float32(3e38)).astype(np.float32)
        nearest = cv2.erode(grid, kernel, borderType=cv2.BORDER_REPLICATE).ravel()
        d = depth[idx]
        visible[idx] = d <= nearest[flat] + depth_tolerance_m + depth_tolerance_rel * d
    depth = np.where(cam[:, 2] > 0, depth, np.float32(np.nan)).astype(np.float32)
    return Association(pixel_rc=pixel_rc, visible=visible, depth_m=depth, image_hw=(model.height, model.width))


def visible_bounds(association: Association, margin_px: int = 16) -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1): the part of the image the visible points cover, widened by ``margin_px``
    (segmenting only that part skips the sky above the LiDAR's highest beam); the whole image when no point
    is visible."""
    h, w = association.image_hw
    idx = np.flatnonzero(association.visible)
    if idx.size == 0:
        return 0, h, 0, w
    rc = association.pixel_rc[idx]
    return (max(0, int(rc[:, 0].min()) - margin_px), min(h, int(rc[:, 0].max()) + 1 + margin_px),
            max(0, int(rc[:, 1].min()) - margin_px), min(w, int(rc[:, 1].max()) + 1 + margin_px))


def point_values(association: Association, values: np.ndarray, bounds: tuple[int, int, int, int] | None = None,
                 fill: float = -1) -> np.ndarray:
    """``values`` (an (h, w) or (h, w, C) image covering ``bounds`` of the camera image, possibly at a lower
    resolution) at each point's pixel: (N,) or (N, C) of ``values``' dtype, ``fill`` where the point is not
    visible or outside ``bounds`` (row0, row1, col0, col1; default the whole image)."""
    h, w = values.shape[:2]
    out = np.full((association.visible.shape[0], *values.shape[2:]), fill, dtype=values.dtype)
    full_h, full_w = association.image_hw if association.image_hw[0] > 0 else (h, w)
    r0, r1, c0, c1 = bounds if bounds is not None else (0, full_h, 0, full_w)
    rc = association.pixel_rc.astype(np.int64)
    idx = np.flatnonzero(association.visible & (rc[:, 0] >= r0) & (rc[:, 0] < r1) & (rc[:, 1] >= c0)
                         & (rc[:, 1] < c1))
    if idx.size == 0:
        return out
    rows = np.minimum((rc[idx, 0] - r0) * h // (r1 - r0), h - 1)
    cols = np.minimum((rc[idx, 1] - c0) * w // (c1 - c0), w - 1)
    out[idx] = values[rows, cols]
    return out


def point_segments(association: Association, segment_image: np.ndarray,
                   bounds: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """(N,) int32: the image segment of each point (``segment_image`` at its pixel), -1 where the point is
    not visible. ``segment_image`` may be smaller than the camera image (segmented at a lower
    resolution): the pixels are scaled to it. ``bounds`` (row0, row1, col0, col1): the part of the image
    that ``segment_image`` covers (:func:`visible_bounds`; default the whole image); points outside it get -1."""
    return point_values(association, np.asarray(segment_image).astype(np.int32, copy=False), bounds, fill=-1)
