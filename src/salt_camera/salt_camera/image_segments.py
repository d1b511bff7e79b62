"""Weights-free segmentation of a real RGB image into regions: Felzenszwalb-Huttenlocher graph segmentation.

The default camera segmentation of the camera mode (the paper uses SAM; this needs no weights): the
image is downsampled to at most ``max_width_px`` columns, smoothed (Gaussian, ``sigma_px``), converted to
CIE Lab (perceptual colour distances), and its 8-connected pixel graph is segmented with the
Felzenszwalb-Huttenlocher criterion (an edge joins two regions when its colour difference is below both
regions' internal difference + ``scale / size``); regions under ``min_region_px`` pixels are then merged
into their most similar neighbour, and neighbouring regions whose mean colours are closer than
``merge_colour_distance`` are merged (closest first). The union-find runs in numba (compiled once, cached on disk).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba
import numpy as np

from salt_common.config import check_knobs, knob

__all__ = ["ImageSegmentConfig", "image_lab", "segment_image", "segment_lab"]


@dataclass
class ImageSegmentConfig:
    """Parameters of :func:`segment_image` (ROS: ``camera.segments.<name>``); pixels of the downsampled image."""

    max_width_px: int = knob(400, "the image is downsampled to at most this many columns first (speed; "
                             "1920 -> 400: 4.8x)", min_value=16, max_value=8192)
    sigma_px: float = knob(0.8, "Gaussian smoothing before the pixel graph is built (px)", min_value=0.0,
                           max_value=10.0)
    scale: float = knob(300.0, "Felzenszwalb k: larger gives larger regions (Lab distance x pixels)",
                        min_value=1e-6, max_value=1e6)
    min_region_px: int = knob(60, "regions under this many (downsampled) pixels join a neighbour", min_value=1,
                              max_value=1_000_000)
    # the graph criterion alone leaves a noisy uniform surface in interleaved pieces
    merge_colour_distance: float = knob(6.0, "neighbouring regions whose mean colours are closer than this "
                                        "(CIE Lab) are merged, nearest first", min_value=0.0, max_value=100.0)
    connectivity: int = knob(8, "pixel graph: 4 (half the edges, faster) or 8 neighbours", choices=(4, 8))
    output_full_resolution: bool = True  # the id image at the input's size (else at the downsampled size)

    def validate(self) -> None:
        check_knobs(self)


@numba.njit(cache=True)
def _find(parent: np.ndarray, a: int) -> int:
    root = a
    while parent[root] != root:
        root = parent[root]
    while parent[a] != root:  # path compression
        nxt = parent[a]
        parent[a] = root
        a = nxt
    return root


@numba.njit(cache=True)
def _felzenszwalb(n: int, src: np.ndarray, dst: np.ndarray, weight: np.ndarray, order: np.ndarray,
                  scale: float, min_size: int) -> np.ndarray:
    parent = np.arange(n)
    size = np.ones(n, dtype=np.int64)
    threshold = np.full(n, scale, dtype=np.float64)
    for i in range(order.size):
        e = order[i]
        a = _find(parent, src[e])
        b = _find(parent, dst[e])
        if a != b:
            w = weight[e]
            if w <= threshold[a] and w <= threshold[b]:
                if size[a] < size[b]:
                    a, b = b, a
                parent[b] = a
                size[a] += size[b]
                threshold[a] = w + scale / size[a]
    for i in range(order.size):  # small regions into their most similar neighbour (edges by weight)
        e = order[i]
        a = _find(parent, src[e])
        b = _find(parent, dst[e])
        if a != b and (size[a] < min_size or size[b] < min_size):
            if size[a] < size[b]:
                a, b = b, a
            parent[b] = a
            size[a] += size[b]
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = _find(parent, i)
    return out


@numba.njit(cache=True)
def _merge_similar(labels: np.ndarray, n_regions: int, colour: np.ndarray, pair_a: np.ndarray, pair_b: np.ndarray,
                   max_distance: float) -> np.ndarray:
    """Greedy merging of neighbouring regions by mean colour: repeatedly the closest pair of neighbours (by
    the means of the regions *as merged so far*), while closer than ``max_distance``; one pass over the
    pairs sorted by their initial distance, re-checked on the merged means."""
    parent = np.arange(n_regions)
    size = np.zeros(n_regions, dtype=np.float64)
    mean = np.zeros((n_regions, 3), dtype=np.float64)
    for i in range(labels.size):
        r = labels[i]
        size[r] += 1.0
        for c in range(3):
            mean[r, c] += colour[i, c]
    for r in range(n_regions):
        for c in range(3):
            mean[r, c] /= max(size[r], 1.0)
    distance = np.empty(pair_a.size)
    for i in range(pair_a.size):
        d = 0.0
        for c in range(3):
            d += (mean[pair_a[i], c] - mean[pair_b[i], c]) ** 2
        distance[i] = np.sqrt(d)
    order = np.argsort(distance)
    for i in order:
        if distance[i] > max_distance:
            break
        a = _find(parent, pair_a[i])
        b = _find(parent, pair_b[i])
        if a == b:
            continue
        d = 0.0
        for c in range(3):
            d += (mean[a, c] - mean[b, c]) ** 2
        if np.sqrt(d) > max_distance:
            continue
        if size[a] < size[b]:
            a, b = b, a
        total = size[a] + size[b]
        for c in range(3):
            mean[a, c] = (mean[a, c] * size[a] + mean[b, c] * size[b]) / total
        size[a] = total
        parent[b] = a
    out = np.empty(labels.size, dtype=np.int64)
    for i in range(labels.size):
        out[i] = _find(parent, labels[i])
    return out


def _edges(lab: np.ndarray, connectivity: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h, w = lab.shape[:2]
    index = np.arange(h * w, dtype=np.int64).reshape(h, w)
    src, dst, weight = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1))[:2 if connectivity == 4 else 4]:
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = index[r0:r1, c0:c1]
        b = index[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        diff = lab[r0:r1, c0:c1] - lab[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        src.append(a.ravel())
        dst.append(b.ravel())
        weight.append(np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)).ravel())
    return np.concatenate(src), np.concatenate(dst), np.concatenate(weight)


def image_lab(image: np.ndarray, config: ImageSegmentConfig | None = None, bgr: bool = False) -> np.ndarray:
    """(h, w, 3) float32 CIE Lab (L 0..100, a and b offset by +128) of the downsampled, smoothed RGB (or BGR,
    or grey) uint8 ``image``: what :func:`segment_lab` segments, and the colours the refinement compares."""
    config = config or ImageSegmentConfig()
    config.validate()
    image = np.asarray(image)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    full_h, full_w = image.shape[:2]
    small = image[:, :, :3]
    if full_w > config.max_width_px:
        factor = config.max_width_px / full_w
        small = cv2.resize(small, (config.max_width_px, max(1, round(full_h * factor))),
                           interpolation=cv2.INTER_AREA)
    if config.sigma_px > 0:
        small = cv2.GaussianBlur(small, (0, 0), config.sigma_px)
    # 8-bit Lab (a table look-up, fast): L is stored as L * 255 / 100, a and b with +128; back to Lab units
    lab = cv2.cvtColor(np.ascontiguousarray(small), cv2.COLOR_BGR2Lab if bgr else cv2.COLOR_RGB2Lab)
    return lab.astype(np.float32) * np.array([100.0 / 255.0, 1.0, 1.0], dtype=np.float32)


def segment_lab(lab: np.ndarray, config: ImageSegmentConfig | None = None,
                full_hw: tuple[int, int] | None = None) -> np.ndarray:
    """HxW int32 region ids 0..n-1 of a Lab image from :func:`image_lab`; with ``output_full_resolution`` and
    ``full_hw`` (the original image's height, width) scaled back to that size."""
    config = config or ImageSegmentConfig()
    config.validate()
    h, w = lab.shape[:2]
    full_h, full_w = full_hw or (h, w)
    src, dst, weight = _edges(lab, config.connectivity)
    # the edge order on weights quantised to 1/64 Lab unit: a stable sort of uint16 is a radix sort (O(n))
    order = np.argsort(np.minimum(weight * 64.0, 65535.0).astype(np.uint16), kind="stable")
    roots = _felzenszwalb(h * w, src, dst, weight, order, float(config.scale), int(config.min_region_px))
    _, labels = np.unique(roots, return_inverse=True)
    if config.merge_colour_distance > 0:
        across = labels[src] != labels[dst]
        a, b = labels[src[across]], labels[dst[across]]
        pairs = np.unique(np.minimum(a, b) * (int(labels.max()) + 1) + np.maximum(a, b))
        n_regions = int(labels.max()) + 1
        merged = _merge_similar(labels, n_regions, lab.reshape(-1, 3), pairs // n_regions, pairs % n_regions,
                                float(config.merge_colour_distance))
        _, labels = np.unique(merged, return_inverse=True)
    labels = labels.reshape(h, w).astype(np.int32)
    if config.output_full_resolution and (h, w) != (full_h, full_w):
        rows = np.minimum(np.arange(full_h) * h // full_h, h - 1)
        cols = np.minimum(np.arange(full_w) * w // full_w, w - 1)
        labels = labels[rows[:, None], cols[None, :]]
    return labels


def segment_image(image: np.ndarray, config: ImageSegmentConfig | None = None, bgr: bool = False) -> np.ndarray:
    """HxW int32 region ids 0..n-1 of an RGB (or, ``bgr=True``, BGR as cv2.imread gives) uint8 image
    (grey images are accepted too)."""
    image = np.asarray(image)
    return segment_lab(image_lab(image, config, bgr), config, image.shape[:2])
