"""From 2D masks to voxel labels, per superframe (SALT Algorithm 2, Appendix B; pure core).

1. *Unprojection*: every mask pixel votes for the voxel it shows (the renderer's voxel index map); a voxel
   takes the object with the most votes over all cameras.
2. *Region growth*: voxels of the same id that touch (26-neighbourhood, or a few voxels of tolerance)
   form voxel clusters.
3. For each cluster: 3.1 *bleeding reduction* -- an id found in several clusters keeps the cluster nearest
   its prompt (the mask bled onto something else); 3.2 *3D NMS* on the ids' axis-aligned boxes -- two ids
   whose boxes overlap (IoU > 0.5, or one box (nearly) inside the other) are the same object, the smaller
   is merged into the larger; 3.3 *label growth* -- unlabelled voxels (hidden from every camera) take the
   most frequent label among their nearest labelled neighbours within a radius.

Not part of Algorithm 2: ``label_leftover_clusters`` gives voxels no mask reached a segment of their own.
``FusionConfig`` holds the knobs of both halves of the fusion (this one and ``temporal_fusion``'s 4D NMS
and smoothing): one parameter group, ``segmentation.fusion.*``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from salt_common.config import check_knobs, knob
from salt_common.wire import NO_VOXEL
from salt_segmentation.segmenter_base import mask_pixels
from salt_segmentation.voxel_graph import (
    first_per_group,
    group_extents,
    grow_lattice_labels,
    half_offsets,
    label_components,
    vote_labels,
    voxel_keys,
)

__all__ = [
    "ABLATIONS",
    "Boxes",
    "FrameSegmentation",
    "FusionConfig",
    "ablation_config",
    "box_overlaps",
    "grow_labels",
    "label_boxes",
    "label_leftover_clusters",
    "nms_3d",
    "reduce_bleeding",
    "same_label_components",
    "segment_superframe",
    "unproject_masks",
]

@dataclass
class FusionConfig:
    # Algorithm 2
    connectivity_voxels: int = knob(2, "region growth: same-id voxels within this many voxel steps (per axis) are "
                                    "connected; 2 bridges the one-voxel gaps where a voxel owns no pixel",
                                    min_value=1, max_value=5)
    min_cluster_voxels: int = knob(1, "smaller same-id clusters are dropped (their voxels become unlabelled)",
                                   min_value=1)
    use_3d_nms: bool = knob(True, "3D NMS on boxes (Algorithm 2)")
    nms_iou: float = knob(0.5, "3D NMS IoU threshold", min_value=0.0, max_value=1.0)
    nms_containment: float = knob(0.9, "3D NMS: intersection / smaller box volume >= this (in (0, 1]) counts as "
                                  "overlap (contained)", min_value=0.0, max_value=1.0)
    growth_radius_m: float = knob(0.5, "label growth: labelled neighbours within this radius vote, m", min_value=0.0)
    growth_neighbours: int = knob(8, "label growth: labelled neighbours that vote", min_value=1)
    growth_iterations: int = knob(4, "label growth reaches up to iterations x radius into hidden voxels",
                                  min_value=0)
    # Eq. ter and smoothing
    use_4d_nms: bool = knob(True, "4D NMS (Eq. ter)")
    psi_threshold: float = knob(0.7, "4D NMS temporal equivalence ratio threshold", min_value=0.0, max_value=1.0)
    min_common_frames: int = knob(1, "4D NMS needs at least this many frames of common lifespan", min_value=1)
    use_smoothing: bool = knob(True, "inter-frame smoothing")
    smoothing_distance_m: float = knob(2.0, "smoothing: largest box-centre distance, m", min_value=0.0,
                                       max_value=100.0)
    smoothing_size_ratio: float = knob(0.8, "smoothing: smallest per-axis box size ratio", min_value=0.0,
                                       max_value=1.0)
    # not in the paper: keeps ids through keyframe changes where partial views change the box size, and gives
    # fresh-id leftover clusters a stable id
    overlap_fraction: float = knob(0.7, "smoothing extension: a segment whose id is new in frame t also inherits "
                                   "the id of the previous frame's segment covering more than this fraction of "
                                   "its voxels (odometry frame, one-to-one); 0 disables it; off with "
                                   "use_smoothing", min_value=0.0, max_value=1.0)
    window_frames: int = knob(10, "frames after which a frame's labels are final (latency; state older than this "
                              "is dropped)", min_value=1, max_value=1000)

    def validate(self) -> None:
        check_knobs(self)
        if self.nms_containment <= 0.0:
            raise ValueError(f"nms_containment={self.nms_containment!r}: must be in (0, 1]")


ABLATIONS: dict[str, dict[str, bool]] = {
    # the paper's Table "4dnms"
    "salt": {"use_4d_nms": True, "use_smoothing": True},
    "3d_nms_only": {"use_4d_nms": False, "use_smoothing": False},
    "4d_nms_without_smoothing": {"use_4d_nms": True, "use_smoothing": False},
    "no_4d_nms": {"use_4d_nms": False, "use_smoothing": True},  # 3D NMS + smoothing
}


def ablation_config(name: str, **overrides: Any) -> FusionConfig:
    if name not in ABLATIONS:
        raise ValueError(f"unknown ablation {name!r}; one of {sorted(ABLATIONS)}")
    return FusionConfig(**{**ABLATIONS[name], **overrides})


# --------------------------------------------------------------------------------------------------
# Boxes


@dataclass
class Boxes:
    """Axis-aligned boxes of labelled voxel sets: ``ids`` (K,), ``lo``/``hi`` (K, 3) voxel extents, voxel
    ``count`` (K,)."""

    ids: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    count: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)

    @property
    def size(self) -> np.ndarray:
        return self.hi - self.lo


def label_boxes(labels: np.ndarray, points: np.ndarray, half_extent: float = 0.0) -> Boxes:
    """Boxes of the voxels of each non-zero label (points (V, 3), boxes padded by ``half_extent``)."""
    labels = np.asarray(labels)
    sel = np.flatnonzero(labels != 0)
    ids, compact = np.unique(labels[sel], return_inverse=True)
    k = ids.size
    pts = np.asarray(points, dtype=np.float64)[sel]
    lo, hi = group_extents(compact, pts, k)
    return Boxes(ids.astype(np.uint32), lo - half_extent, hi + half_extent,
                 np.bincount(compact, minlength=k))


def box_overlaps(boxes: Boxes, iou: float, containment: float) -> np.ndarray:
    """(K, K) bool, symmetric, false on the diagonal: the 3D NMS merging condition EQ of each pair --
    IoU > ``iou`` or intersection / smaller volume >= ``containment`` (a box inside another)."""
    lo, hi = boxes.lo, boxes.hi
    inter = np.clip(np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None]), 0.0, None).prod(axis=2)
    volume = np.clip(hi - lo, 0.0, None).prod(axis=1)
    union = volume[:, None] + volume[None] - inter
    smaller = np.minimum(volume[:, None], volume[None])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio_iou = np.where(union > 0, inter / union, 0.0)
        ratio_in = np.where(smaller > 0, inter / smaller, 0.0)
    overlap = (ratio_iou > iou) | (ratio_in >= containment)
    np.fill_diagonal(overlap, False)
    return overlap


# --------------------------------------------------------------------------------------------------
# Algorithm 2


def unproject_masks(camera_masks: Sequence[tuple[Mapping[int, np.ndarray], np.ndarray]], n_voxels: int) -> np.ndarray:
    """Step 1: (masks, voxel index map) per camera -> object id per voxel (0 = no vote). Each mask pixel
    votes for the voxel it shows; the id with most votes wins (ties: the smaller id)."""
    voxel_parts, id_parts = [], []
    for masks, voxel_index in camera_masks:
        if not masks:
            continue
        shape = np.shape(voxel_index)
        index = np.asarray(voxel_index, dtype=np.uint32).ravel()
        for object_id, mask in masks.items():
            if np.shape(mask) != shape:
                raise ValueError(f"mask of object {object_id} is {np.shape(mask)}, its voxel index map {shape}")
        # all masks of a camera in one gather (the watershed's masks carry their pixels: no image scan)
        pixels = [mask_pixels(mask) for mask in masks.values()]
        hit = index[np.concatenate(pixels)]
        object_ids = np.repeat(np.fromiter(masks.keys(), dtype=np.int64, count=len(masks)),
                               [len(p) for p in pixels])
        on_voxel = hit != NO_VOXEL
        voxel_parts.append(hit[on_voxel].astype(np.int64))
        id_parts.append(object_ids[on_voxel])
    labels = np.zeros(n_voxels, dtype=np.uint32)
    if not voxel_parts:
        return labels
    voxel = np.concatenate(voxel_parts)
    ids = np.concatenate(id_parts)
    if voxel.size == 0:
        return labels
    if int(voxel.max()) >= n_voxels:
        raise ValueError(f"voxel index {int(voxel.max())} out of range for {n_voxels} voxels")
    # counting sort by voxel and a per-voxel mode (numba): O(votes), no global sort of ~1M votes
    return vote_labels(voxel, ids, n_voxels).astype(np.uint32)


def same_label_components(keys: np.ndarray, labels: np.ndarray, radius: int = 1) -> np.ndarray:
    """Step 2: connected components among voxels of the same non-zero label (neighbours within ``radius``
    voxel steps per axis). Component id per voxel, -1 for unlabelled voxels."""
    labels = np.asarray(labels)
    sel = np.flatnonzero(labels != 0)
    out = np.full(labels.size, -1, dtype=np.int64)
    n = sel.size
    if n == 0:
        return out
    # numba merge walk + union-find (voxel_graph); same numbering as scipy's connected_components
    out[sel] = label_components(np.asarray(keys, dtype=np.int64)[sel], labels[sel], half_offsets(radius))
    return out


def reduce_bleeding(labels: np.ndarray, components: np.ndarray, centres: np.ndarray,
                    prompt_points: Mapping[int, np.ndarray] | None = None, min_cluster_voxels: int = 1
                    ) -> np.ndarray:
    """Step 3.1: an id found in several clusters keeps the cluster nearest its prompt point (the largest
    when the id has no prompt here); its other clusters and clusters under ``min_cluster_voxels`` become
    unlabelled. Returns new labels."""
    labels = np.array(labels, dtype=np.uint32, copy=True)
    sel = np.flatnonzero(components >= 0)
    if sel.size == 0:
        return labels
    comp_ids, comp = np.unique(components[sel], return_inverse=True)
    n_comp = comp_ids.size
    size = np.bincount(comp, minlength=n_comp)
    comp_label = np.zeros(n_comp, dtype=np.int64)
    comp_label[comp] = labels[sel]
    # distance of every voxel to its id's prompt (inf when the id has no prompt)
    prompt_points = prompt_points or {}
    distance = np.full(sel.size, np.inf)
    if prompt_points:
        known = np.array(sorted(prompt_points), dtype=np.int64)
        where = np.array([prompt_points[int(i)] for i in known], dtype=np.float64).reshape(-1, 3)
        pos = np.minimum(np.searchsorted(known, labels[sel].astype(np.int64)), known.size - 1)
        has = known[pos] == labels[sel]
        distance[has] = np.linalg.norm(np.asarray(centres, dtype=np.float64)[sel[has]] - where[pos[has]], axis=1)
    comp_distance, _ = group_extents(comp, distance, n_comp)
    big = size >= min_cluster_voxels
    # per label: the big cluster nearest the prompt, then the largest
    candidates = np.flatnonzero(big)
    keep = np.zeros(n_comp, dtype=bool)
    if candidates.size:
        rank = np.lexsort((-size[candidates], comp_distance[candidates], comp_label[candidates]))
        ordered = candidates[rank]
        first = np.ones(ordered.size, dtype=bool)
        first[1:] = comp_label[ordered[1:]] != comp_label[ordered[:-1]]
        keep[ordered[first]] = True
    labels[sel[~keep[comp]]] = 0
    return labels


def nms_3d(labels: np.ndarray, centres: np.ndarray, voxel_size: float, iou: float, containment: float
           ) -> tuple[np.ndarray, np.ndarray, dict[int, int]]:
    """Step 3.2: box 3D NMS as label merging. Returns (labels with merged ids replaced, EQ pairs (E, 2)
    uint32 with id1 < id2 -- every pair meeting the merging condition, the evidence of Eq. ter --, and
    merged id -> keeper id). Greedy, largest segment first: it keeps its id and absorbs every remaining
    segment it overlaps."""
    boxes = label_boxes(labels, centres, 0.5 * voxel_size)
    k = boxes.ids.size
    if k < 2:
        return np.asarray(labels, dtype=np.uint32).copy(), np.zeros((0, 2), np.uint32), {}
    overlap = box_overlaps(boxes, iou, containment)
    a, b = np.nonzero(np.triu(overlap, 1))
    pairs = np.sort(np.stack([boxes.ids[a], boxes.ids[b]], axis=1), axis=1).astype(np.uint32)
    order = np.lexsort((boxes.ids, -boxes.count))
    owner = np.arange(k)
    done = np.zeros(k, dtype=bool)
    for i in order:  # per-object loop over a (K, K) matrix
        if done[i]:
            continue
        done[i] = True
        absorbed = overlap[i] & ~done
        owner[absorbed] = i
        done |= absorbed
    merged = {int(boxes.ids[j]): int(boxes.ids[owner[j]]) for j in np.flatnonzero(owner != np.arange(k))}
    lookup = boxes.ids[owner]
    out = np.asarray(labels, dtype=np.uint32).copy()
    nz = out != 0
    out[nz] = lookup[np.searchsorted(boxes.ids, out[nz])]
    return out, pairs, merged


def grow_labels(labels: np.ndarray, centres: np.ndarray, radius: float, neighbours: int = 8,
                iterations: int = 4) -> np.ndarray:
    """Step 3.3: every unlabelled voxel with labelled voxels within ``radius`` takes the most frequent
    label among its ``neighbours`` nearest labelled ones (ties: the nearest). Repeated ``iterations``
    times, so labels spread into hidden parts of objects but not across gaps wider than the radius.
    Each round only looks at unlabelled voxels near the voxels labelled in the round before. For any
    points; voxels of one grid use ``voxel_graph.grow_lattice_labels`` (same rule, faster)."""
    labels = np.array(labels, dtype=np.uint32, copy=True)
    pts = np.asarray(centres, dtype=np.float64)
    frontier = np.flatnonzero(labels != 0)
    known_tree = None  # the first round's frontier is every labelled voxel: one tree serves both queries
    for _ in range(iterations):
        todo = np.flatnonzero(labels == 0)
        if frontier.size == 0 or todo.size == 0 or radius <= 0:
            break
        known = np.flatnonzero(labels != 0)
        frontier_tree = cKDTree(pts[frontier])
        known_tree = frontier_tree if known_tree is None else cKDTree(pts[known])
        near, _ = frontier_tree.query(pts[todo], k=1, distance_upper_bound=radius)
        todo = todo[np.isfinite(near)]
        if todo.size == 0:
            break
        k = min(neighbours, known.size)
        dist, idx = known_tree.query(pts[todo], k=k, distance_upper_bound=radius)
        dist, idx = dist.reshape(todo.size, k), idx.reshape(todo.size, k)
        found = np.isfinite(dist)
        votes = np.where(found, labels[known[np.minimum(idx, known.size - 1)]], 0).astype(np.int64)
        # mode per row: count equal entries (k x k per row, k small); columns are sorted by distance,
        # so argmax's first maximum is the nearest of the most frequent labels
        same = (votes[:, :, None] == votes[:, None, :]) & found[:, None, :]
        count = np.where(found, same.sum(axis=2), 0)
        winner = votes[np.arange(todo.size), np.argmax(count, axis=1)]
        changed = winner != 0
        if not changed.any():
            break
        labels[todo[changed]] = winner[changed].astype(np.uint32)
        frontier = todo[changed]
    return labels


@dataclass
class FrameSegmentation:
    """Algorithm 2's output for one superframe."""

    labels: np.ndarray  # (V,) uint32 object id per voxel (0 = unlabelled)
    eq_pairs: np.ndarray  # (E, 2) uint32, id1 < id2: pairs meeting the 3D NMS merging condition here
    present_ids: np.ndarray  # (P,) uint32 ids present in this superframe before 3D NMS merged any
    merged: dict[int, int] = field(default_factory=dict)  # 3D NMS: merged id -> keeper id


def segment_superframe(centres: np.ndarray, voxel_size: float,
                       camera_masks: Sequence[tuple[Mapping[int, np.ndarray], np.ndarray]],
                       prompt_points: Mapping[int, np.ndarray] | None = None,
                       config: FusionConfig | None = None) -> FrameSegmentation:
    """Algorithm 2 on one superframe: voxel ``centres`` (V, 3) in its base frame, the masks and voxel index
    map of each pseudo-camera, and each object's prompt point in this base frame (bleeding reduction)."""
    config = config or FusionConfig()
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    labels = unproject_masks(camera_masks, len(centres))
    keys = voxel_keys(centres, voxel_size)
    components = same_label_components(keys, labels, config.connectivity_voxels)
    labels = reduce_bleeding(labels, components, centres, prompt_points, config.min_cluster_voxels)
    present = np.unique(labels[labels != 0]).astype(np.uint32)
    pairs = np.zeros((0, 2), np.uint32)
    merged: dict[int, int] = {}
    if config.use_3d_nms:
        labels, pairs, merged = nms_3d(labels, centres, voxel_size, config.nms_iou, config.nms_containment)
    # superframe voxels lie on one grid: the lattice growth (fixed neighbour offsets, ~3x faster than
    # grow_labels' k-d trees; the same rule, equidistant neighbours in a fixed order)
    labels = grow_lattice_labels(labels, keys, config.growth_radius_m / voxel_size, config.growth_neighbours,
                                 config.growth_iterations)
    return FrameSegmentation(labels, pairs, present, merged)


def label_leftover_clusters(labels: np.ndarray, centres: np.ndarray, voxel_size: float, new_ids: Any,
                            min_voxels: int = 5, radius: int = 1) -> np.ndarray:
    """Not part of Algorithm 2: voxels no mask reached (no prompt, or hidden and beyond label growth) are
    grouped into connected clusters. A cluster touching a labelled segment no smaller than itself is the
    hidden rest of that segment and joins it (the label most of its touching voxels see); any other cluster
    of at least ``min_voxels`` gets a fresh id from ``new_ids(count)`` (e.g. ``IdAllocator.allocate``), so an
    unprompted object becomes a segment of its own instead of being absorbed by a neighbour. Temporal
    smoothing then links the fresh ids over frames."""
    labels = np.array(labels, dtype=np.uint32, copy=True)
    free = labels == 0
    if not free.any():
        return labels
    pts = np.asarray(centres, dtype=np.float64)
    comp = same_label_components(voxel_keys(pts, voxel_size), free.astype(np.uint32), radius)
    sel = np.flatnonzero(free)
    ids, compact = np.unique(comp[sel], return_inverse=True)
    n_comp = ids.size
    size = np.bincount(compact, minlength=n_comp)
    join = np.zeros(n_comp, dtype=np.uint32)
    known = np.flatnonzero(~free)
    if known.size:
        # the labelled voxel touching each free voxel (26-neighbourhood: within sqrt(3) voxels)
        dist, idx = cKDTree(pts[known]).query(pts[sel], k=1, distance_upper_bound=1.01 * np.sqrt(3) * radius
                                              * voxel_size)
        touching = np.isfinite(dist)
        if touching.any():
            touch_label = labels[known[idx[touching]]].astype(np.int64)
            key, votes = np.unique((compact[touching].astype(np.int64) << 32) | touch_label, return_counts=True)
            pair_comp, pair_label = key >> 32, key & 0xFFFFFFFF
            best = first_per_group(pair_comp, -votes)
            seg_ids, seg_size = np.unique(labels[known], return_counts=True)
            target = pair_label[best]
            target_size = seg_size[np.searchsorted(seg_ids, target)]
            absorb = size[pair_comp[best]] <= target_size
            join[pair_comp[best][absorb]] = target[absorb].astype(np.uint32)
    fresh_mask = (join == 0) & (size >= min_voxels)
    join[fresh_mask] = np.asarray(new_ids(int(fresh_mask.sum())), dtype=np.uint32)
    labels[sel] = join[compact]
    return labels
