"""From 2D masks to consistent 4D voxel labels (SALT Algorithm 2, Eq. ter and inter-frame smoothing; pure core).

Per superframe (Algorithm 2, Appendix B):

1. *Unprojection*: every mask pixel votes for the voxel it shows (the renderer's voxel index map); a voxel
   takes the object with the most votes over all cameras.
2. *Region growth*: voxels of the same id that touch (26-neighbourhood, or a few voxels of tolerance)
   form voxel clusters.
3. For each cluster: 3.1 *bleeding reduction* -- an id found in several clusters keeps the cluster nearest
   its prompt (the mask bled onto something else); 3.2 *3D NMS* on the ids' axis-aligned boxes -- two ids
   whose boxes overlap (IoU > 0.5, or one box (nearly) inside the other) are the same object, the smaller
   is merged into the larger; 3.3 *label growth* -- unlabelled voxels (hidden from every camera) take the
   most frequent label among their nearest labelled neighbours within a radius.

Over time (Sec. 3.4, Eq. ter): the temporal equivalence ratio of two ids over their common lifespan

    Psi(id1, id2) = sum_{f in F1 u F2} EQ(Mask_id1^f, Mask_id2^f) / (min(F1max, F2max) - max(F1min, F2min) + 1)

where EQ is the 3D NMS merging condition at frame f (the paper writes the span without the +1; counting
frames inclusively keeps Psi in [0, 1] and defined for a one-frame overlap). Pairs with Psi > 0.7 are
merged for the whole sequence; merges are transitive (union-find: a~b and b~c put a, b, c under one id,
not whichever merge came last). Then *inter-frame smoothing*: a segment whose id is new in frame t
inherits the id of an unmatched segment of frame t-1 whose box centre is < 2 m away and whose box has a
per-axis size ratio > 0.8 (boxes in the odometry frame).

``TemporalFusion`` is the streaming form: superframes go in in frame order, the final labels of frame t
come out once frame t + window has arrived (bounded latency); statistics of ids not seen for a window
are dropped, so memory stays flat on long runs.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from salt_common.config import check_knobs, knob
from salt_common.wire import NO_VOXEL
from salt_segmentation.segmenters import mask_pixels
from salt_segmentation.voxel_graph import (
    group_extents,
    grow_lattice_labels,
    label_components,
    pack_keys,
    vote_labels,
)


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
# Small vectorised helpers


def _first_per_group(group: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Index of the element with the smallest ``key`` for each distinct ``group`` value (sorted by group)."""
    order = np.lexsort((key, group))
    first = np.ones(order.size, dtype=bool)
    first[1:] = group[order[1:]] != group[order[:-1]]
    return order[first]


def voxel_keys(centres: np.ndarray, voxel_size: float) -> np.ndarray:
    """Integer voxel coordinates of voxel centres (centre = (key + 0.5) * size)."""
    return np.floor(np.asarray(centres, dtype=np.float64) / voxel_size).astype(np.int64)


def _half_offsets(radius: int) -> np.ndarray:
    r = range(-radius, radius + 1)
    return np.array([(x, y, z) for x in r for y in r for z in r if (x, y, z) > (0, 0, 0)], dtype=np.int64)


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
    out[sel] = label_components(np.asarray(keys, dtype=np.int64)[sel], labels[sel], _half_offsets(radius))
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
            best = _first_per_group(pair_comp, -votes)
            seg_ids, seg_size = np.unique(labels[known], return_counts=True)
            target = pair_label[best]
            target_size = seg_size[np.searchsorted(seg_ids, target)]
            absorb = size[pair_comp[best]] <= target_size
            join[pair_comp[best][absorb]] = target[absorb].astype(np.uint32)
    fresh_mask = (join == 0) & (size >= min_voxels)
    join[fresh_mask] = np.asarray(new_ids(int(fresh_mask.sum())), dtype=np.uint32)
    labels[sel] = join[compact]
    return labels


# --------------------------------------------------------------------------------------------------
# Union-find and the temporal part


class UnionFind:
    """Disjoint sets of ids; the representative of a set is its smallest (earliest allocated) id, so the
    id an object was first labelled with survives merges."""

    def __init__(self) -> None:
        self.parent: dict[int, int] = {}

    def find(self, item: int) -> int:
        root = item
        while self.parent.get(root, root) != root:
            root = self.parent[root]
        while item != root:  # path compression
            nxt = self.parent[item]
            self.parent[item] = root
            item = nxt
        return root

    def union(self, a: int, b: int) -> int:
        ra, rb = self.find(int(a)), self.find(int(b))
        if ra == rb:
            return ra
        root, child = min(ra, rb), max(ra, rb)
        self.parent[child] = root
        self.parent.setdefault(root, root)
        return root

    def roots(self, ids: np.ndarray) -> np.ndarray:
        """Representative of each id (vectorised over distinct ids)."""
        ids = np.asarray(ids, dtype=np.uint32)
        if not self.parent or ids.size == 0:
            return ids.copy()
        distinct, inverse = np.unique(ids, return_inverse=True)
        mapped = np.array([self.find(int(i)) for i in distinct], dtype=np.uint32)
        return mapped[inverse.reshape(ids.shape)]

    def keep_only(self, alive: set[int]) -> None:
        """Forget every id except ``alive`` ones (each left pointing straight at its root)."""
        roots = {i: self.find(i) for i in alive if i in self.parent}
        self.parent = {i: r for i, r in roots.items() if i != r}
        for r in set(self.parent.values()):
            self.parent[r] = r


def psi(eq_frames: int, first_a: int, last_a: int, first_b: int, last_b: int) -> float:
    """Eq. ter: frames meeting EQ over the frames of the common lifespan (inclusive count; 0 if disjoint)."""
    common = min(last_a, last_b) - max(first_a, first_b) + 1
    return eq_frames / common if common > 0 else 0.0


def matched_by_smoothing(current: Boxes, previous: Boxes, distance_m: float, size_ratio: float
                         ) -> list[tuple[int, int]]:
    """Inter-frame smoothing matches (current id, previous id): segments whose id is new in this frame and
    segments of the previous frame whose id is gone, with box centres < ``distance_m`` apart and every
    per-axis size ratio (min / max) > ``size_ratio``; one-to-one, nearest pairs first."""
    new = np.flatnonzero(~np.isin(current.ids, previous.ids))
    gone = np.flatnonzero(~np.isin(previous.ids, current.ids))
    if new.size == 0 or gone.size == 0:
        return []
    rows, cols = _smoothing_pairs(np.ascontiguousarray(current.centre[new]), np.ascontiguousarray(current.size[new]),
                                  np.ascontiguousarray(previous.centre[gone]),
                                  np.ascontiguousarray(previous.size[gone]), float(distance_m), float(size_ratio))
    return [(int(current.ids[new[r]]), int(previous.ids[gone[c]])) for r, c in zip(rows, cols, strict=True)]


@njit(cache=True, nogil=True)
def _smoothing_pairs(centre_a: np.ndarray, size_a: np.ndarray, centre_b: np.ndarray, size_b: np.ndarray,
                     distance_m: float, size_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy one-to-one matching of boxes a to boxes b: the pairs meeting the smoothing condition, taken
    nearest first (equal distances in row-major order), each box once. One pass over the pairs, no
    (A, B, 3) arrays (~300 x 300 boxes per frame)."""
    n_a, n_b = centre_a.shape[0], centre_b.shape[0]
    pair_a = np.empty(n_a * n_b, dtype=np.int64)
    pair_b = np.empty(n_a * n_b, dtype=np.int64)
    pair_d = np.empty(n_a * n_b, dtype=np.float64)
    n = 0
    for i in range(n_a):
        for j in range(n_b):
            dx = centre_a[i, 0] - centre_b[j, 0]
            dy = centre_a[i, 1] - centre_b[j, 1]
            dz = centre_a[i, 2] - centre_b[j, 2]
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            if not d < distance_m:
                continue
            similar = True
            for axis in range(3):
                sa, sb = size_a[i, axis], size_b[j, axis]
                big = max(sa, sb)
                ratio = min(sa, sb) / big if big > 0 else 1.0
                if not ratio > size_ratio:
                    similar = False
                    break
            if similar:
                pair_a[n], pair_b[n], pair_d[n] = i, j, d
                n += 1
    order = np.argsort(pair_d[:n], kind="mergesort")
    used_a = np.zeros(n_a, dtype=np.bool_)
    used_b = np.zeros(n_b, dtype=np.bool_)
    rows = np.empty(min(n_a, n_b), dtype=np.int64)
    cols = np.empty(min(n_a, n_b), dtype=np.int64)
    m = 0
    for k in order:
        i, j = pair_a[k], pair_b[k]
        if used_a[i] or used_b[j]:
            continue
        used_a[i] = True
        used_b[j] = True
        rows[m], cols[m] = i, j
        m += 1
    return rows[:m], cols[:m]


def matched_by_overlap(current_ids: np.ndarray, current_keys: np.ndarray, previous_ids: np.ndarray,
                       previous_keys: np.ndarray, fraction: float) -> list[tuple[int, int]]:
    """Overlap smoothing matches (current id, previous id): per labelled voxel its packed odometry-frame voxel
    key and id, in both frames. A current segment whose id is absent from the previous frame is matched to
    the previous segment (whose id is absent from the current frame) holding more than ``fraction`` of its
    voxels; one-to-one, largest overlaps first."""
    if current_ids.size == 0 or previous_ids.size == 0 or fraction <= 0.0:
        return []
    order = np.argsort(previous_keys, kind="stable")
    sorted_keys, sorted_ids = previous_keys[order], previous_ids[order]
    pos = np.minimum(np.searchsorted(sorted_keys, current_keys), sorted_keys.size - 1)
    hit = sorted_keys[pos] == current_keys
    cur_present = np.unique(current_ids)
    prev_present = np.unique(previous_ids)
    new = ~np.isin(current_ids, prev_present)
    gone = ~np.isin(sorted_ids[pos], cur_present)
    use = hit & new & gone
    if not use.any():
        return []
    key, count = np.unique((current_ids[use].astype(np.int64) << 32) | sorted_ids[pos[use]].astype(np.int64),
                           return_counts=True)
    cur, prev = key >> 32, key & 0xFFFFFFFF
    size_ids, sizes = np.unique(current_ids, return_counts=True)
    share = count / sizes[np.searchsorted(size_ids, cur)]
    rank = np.argsort(-share, kind="stable")
    used_cur, used_prev, out = set(), set(), []
    for i in rank:
        if share[i] <= fraction:
            break
        c, p = int(cur[i]), int(prev[i])
        if c in used_cur or p in used_prev:
            continue
        used_cur.add(c)
        used_prev.add(p)
        out.append((c, p))
    return out


@dataclass
class FinalFrame:
    frame_index: int
    voxel_labels: np.ndarray  # (V,) uint32 final object id per voxel (0 = unlabelled)
    meta: Any = None


@dataclass
class _Buffered:
    frame_index: int
    labels: np.ndarray
    centres: np.ndarray
    pose: np.ndarray
    voxel_size: float
    meta: Any
    ids: list[int]  # distinct ids of ``labels`` (the pruning keeps them alive while buffered)


@dataclass
class _Life:
    first: int
    last: int


class TemporalFusion:
    """Streaming 4D NMS (Eq. ter) + inter-frame smoothing with bounded latency (see module docstring).

    ``push`` superframes in increasing frame order; it returns the frames that became final. Frame t is
    final when frame t + ``window_frames`` has been pushed (or at ``flush``). Merges found later never
    rewrite frames already emitted."""

    def __init__(self, config: FusionConfig | None = None):
        self.config = config or FusionConfig()
        self.config.validate()
        self.union = UnionFind()
        self._buffer: deque[_Buffered] = deque()
        self._life: dict[int, _Life] = {}
        self._eq: dict[tuple[int, int], int] = {}
        self._previous: Boxes | None = None
        self._previous_index: int | None = None
        self._previous_voxels: tuple[np.ndarray, np.ndarray] | None = None  # (ids, packed odometry voxel keys)
        self._last_pushed: int | None = None

    @property
    def state_size(self) -> dict[str, int]:
        """Sizes of the bounded state (for memory checks)."""
        return {"buffered_frames": len(self._buffer), "ids": len(self._life), "pairs": len(self._eq),
                "union_find": len(self.union.parent)}

    def push(self, frame_index: int, segmentation: FrameSegmentation, centres: np.ndarray, pose: np.ndarray,
             voxel_size: float, meta: Any = None) -> list[FinalFrame]:
        frame_index = int(frame_index)
        if self._last_pushed is not None and frame_index <= self._last_pushed:
            raise ValueError(f"frame {frame_index} pushed after frame {self._last_pushed}: frames must come in order")
        self._last_pushed = frame_index
        labelled = np.unique(segmentation.labels)
        present = np.union1d(segmentation.present_ids, labelled[labelled != 0])
        for object_id in present.tolist():
            life = self._life.get(object_id)
            if life is None:
                self._life[object_id] = _Life(frame_index, frame_index)
            else:
                life.last = frame_index
        for a, b in np.asarray(segmentation.eq_pairs, dtype=np.int64).reshape(-1, 2).tolist():
            key = (min(a, b), max(a, b))
            self._eq[key] = self._eq.get(key, 0) + 1
        self._buffer.append(_Buffered(frame_index, np.asarray(segmentation.labels, dtype=np.uint32),
                                      np.asarray(centres, dtype=np.float32), np.asarray(pose, dtype=np.float64),
                                      float(voxel_size), meta, labelled.tolist()))
        out = []
        while self._buffer and self._buffer[0].frame_index + self.config.window_frames <= frame_index:
            out.append(self._emit())
        return out

    def flush(self) -> list[FinalFrame]:
        out = []
        while self._buffer:
            out.append(self._emit())
        return out

    def _merge_4d(self) -> None:
        """Union every tracked pair with Psi > threshold (over the lifespans known so far)."""
        cfg = self.config
        for (a, b), count in self._eq.items():
            la, lb = self._life.get(a), self._life.get(b)
            if la is None or lb is None:
                continue
            common = min(la.last, lb.last) - max(la.first, lb.first) + 1
            if common >= cfg.min_common_frames and psi(count, la.first, la.last, lb.first, lb.last) > cfg.psi_threshold:
                self.union.union(a, b)

    def _emit(self) -> FinalFrame:
        cfg = self.config
        frame = self._buffer.popleft()
        if cfg.use_4d_nms:
            self._merge_4d()
        labels = frame.labels.copy()
        nz = labels != 0
        labels[nz] = self.union.roots(labels[nz])
        world = frame.centres.astype(np.float64) @ frame.pose[:3, :3].T + frame.pose[:3, 3]
        boxes = label_boxes(labels, world, 0.5 * frame.voxel_size)
        consecutive = self._previous_index is not None and frame.frame_index - self._previous_index <= 1
        world_keys = pack_keys(voxel_keys(world[nz], frame.voxel_size))
        if cfg.use_smoothing and self._previous is not None and consecutive:
            matches = matched_by_smoothing(boxes, self._previous, cfg.smoothing_distance_m, cfg.smoothing_size_ratio)
            for current_id, previous_id in matches:
                self.union.union(current_id, previous_id)
            if matches:
                labels[nz] = self.union.roots(labels[nz])
            if self._previous_voxels is not None and cfg.overlap_fraction > 0.0:
                overlap = matched_by_overlap(labels[nz], world_keys, *self._previous_voxels, cfg.overlap_fraction)
                for current_id, previous_id in overlap:
                    self.union.union(current_id, previous_id)
                if overlap:
                    labels[nz] = self.union.roots(labels[nz])
                matches += overlap
            if matches:
                boxes = label_boxes(labels, world, 0.5 * frame.voxel_size)
        self._previous, self._previous_index = boxes, frame.frame_index
        self._previous_voxels = (labels[nz].copy(), world_keys)
        self._prune(frame.frame_index)
        return FinalFrame(frame.frame_index, labels, frame.meta)

    def _prune(self, emitted_index: int) -> None:
        """Drop ids unseen for more than a window before the frame just emitted (they cannot meet EQ with
        any id of a future frame) and the pairs and union-find entries only they used."""
        horizon = emitted_index - max(self.config.window_frames, 1)
        dead = [i for i, life in self._life.items() if life.last < horizon]
        if not dead:
            return
        for i in dead:
            del self._life[i]
        self._eq = {k: v for k, v in self._eq.items() if k[0] in self._life and k[1] in self._life}
        alive = set(self._life)
        for buffered in self._buffer:
            alive.update(buffered.ids)
        if self._previous is not None:
            alive.update(self._previous.ids.tolist())
        self.union.keep_only(alive)
