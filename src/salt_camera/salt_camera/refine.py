"""Camera refinement of a frame's LiDAR-only presegment labels (SALT Sec. 3.4, the camera mode).

Input: the LiDAR path's labels of one scan (``salt_msgs/PointLabels`` encoding "segment_id": ground ids
below OBJECT_ID_BASE, 999 unclustered ground, 1000 unsegmented object, objects from 1001), which points
are ground, and the image segment each point falls in (-1 where the point is not visible in any image:
those points keep their label). One id space with the LiDAR path: new ids are taken above the largest
id in use (objects) or from the free ground ids (ground), never one that exists.

Ground ("associated ground points are grouped by map location into subsets like superpixels"): the
visible ground points are grouped into subsets = (image segment, bird's-eye tile of ``tile_m``); a
subset whose points mostly (``ground_min_share``) lie in one LiDAR ground region moves its other points
into that region: the region borders follow the image's colour edges (a puddle's rim, a path's edge)
where the intensity-based LiDAR regions cut across them. Where an image segment lies inside a ground
region but is a part of it of its own (``ground_split_min_points`` visible points, at most
``ground_split_max_share`` of the region's visible points), it can be made a region of its own
(``split_ground``; off by default: a new region is a click).

Objects ("for associated points in L_object, we split the unsegmented part"): the visible points of
UNSEGMENTED_OBJECT_ID are grouped by image segment (cut where their depths jump by ``split_depth_gap_m``)
and get one new object segment per group of ``min_new_segment_points``; a LiDAR object segment whose
visible points fall into image segments at clearly different depths (their 10-90 % depth intervals
``split_depth_gap_m`` apart, each part with ``split_min_points`` points and ``split_min_share`` of the
segment) is split there (a person in front of a bush that the 3D clustering joined); its points outside
the image follow the nearest part (3D). Image segments at the same depth (a car's windows, body and
wheels) never split a segment. Optional (``merge_objects``, off): object segments that one image segment
covers at one depth and that touch in 3D are merged.

Colour (``point_colour``: the CIE Lab of each seen point's pixel): ``ground_colour_sigma`` weights each
region's vote in a subset by how close the region's mean colour is to the subset's (on by default);
``ground_to_objects_m`` (off) lets seen ground points next to an object segment in its image segment join
it where their colour is that object's rather than their region's. On the real off-road scan (RELLIS-3D)
neither gains more than 0.05 PQ: its remaining errors within the camera's view (mud ridges labelled
puddle, a puddle strip labelled terrain, the grass-bush border) do not follow the image's colours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from salt_common.config import check_knobs, knob
from salt_common.wire import (
    CEILING_ID,
    FIRST_OBJECT_ID,
    MAX_SEGMENT_ID,
    OBJECT_ID_BASE,
    UNCLUSTERED_GROUND_ID,
    UNSEGMENTED_OBJECT_ID,
)

__all__ = ["RefineConfig", "RefineStats", "ground_subsets", "refine_labels"]


@dataclass
class RefineConfig:
    """Parameters of :func:`refine_labels` (ROS: ``camera.refine.<name>``)."""

    # ground
    refine_ground: bool = knob(True, "ground subsets (image segment x map tile) join the LiDAR region holding "
                               "most of them")
    tile_m: float = knob(2.0, "bird's-eye tile of the ground subsets (m)", min_value=0.05, max_value=100.0)
    ground_min_share: float = knob(0.5, "a subset joins the region that holds at least this share of it",
                                   min_value=0.01, max_value=1.0)
    ground_min_subset_points: int = knob(5, "smaller subsets are left as they are", min_value=1,
                                         max_value=1_000_000)
    split_ground: bool = knob(False, "image segments inside a ground region may become regions of their own "
                              "(off: on the real off-road scan it cost 98 clicks for 76)")
    ground_split_min_points: int = knob(80, "points of a ground region split off", min_value=1,
                                        max_value=10_000_000)
    ground_split_max_share: float = knob(0.5, "largest share of its region a split-off part may hold",
                                         min_value=0.01, max_value=1.0)
    # colour (needs the points' image colours, else it does nothing)
    ground_colour_sigma: float = knob(10.0, "> 0: a region's vote in a subset is weighted by exp(-d^2 / 2 sigma^2), "
                                      "d the Lab distance between the subset's and the region's mean colours "
                                      "(0: a plain majority; 10 vs 0: real off-road scan PQ +0.04, simulated day "
                                      "drive +0.13)", min_value=0.0, max_value=1000.0)
    colour_lightness_weight: float = knob(1.0, "weight of Lab's L against a and b in the colour distances "
                                          "(2 lost 0.3 PQ on the real off-road scan: shading, reflections)",
                                          min_value=0.0, max_value=10.0)
    ground_to_objects_m: float = knob(0.0, "> 0: a seen ground point this close (m) to a seen point of an object "
                                      "segment in its image segment joins that object when its colour is nearer the "
                                      "object's than its region's (a bush's base the ground fit took; 0: off, "
                                      "0.2 gained 0.02 PQ on the real off-road scan and moves ground to objects)",
                                      min_value=0.0, max_value=5.0)
    ground_to_objects_margin: float = knob(3.0, "... nearer by at least this (Lab distance)", min_value=0.0,
                                           max_value=100.0)
    # objects
    refine_objects: bool = knob(True, "image segments split object segments and segment the unsegmented points")
    min_new_segment_points: int = knob(20, "an unsegmented image group gets a segment from this many points",
                                       min_value=1, max_value=1_000_000)
    split_min_points: int = knob(30, "each part of a split object segment has at least this many visible points",
                                 min_value=1, max_value=1_000_000)
    split_min_share: float = knob(0.15, "... and this share of the segment's visible points", min_value=0.0,
                                  max_value=0.99)
    split_depth_gap_m: float = knob(1.0, "parts whose depth intervals are closer than this stay together (m)",
                                    min_value=0.0, max_value=100.0)
    split_follow_radius_m: float = knob(1.0, "points no camera sees further than this from every part keep the "
                                        "old id (m)", min_value=0.0, max_value=100.0)
    # merging (off by default: unchecked on per-point labels): object segments that share an image segment
    # (each with merge_min_share of its visible points in it), at overlapping depths, touching in 3D
    merge_objects: bool = knob(False, "merge touching object segments one image segment covers at one depth")
    merge_min_points: int = knob(10, "visible points of a segment to merge", min_value=1, max_value=1_000_000)
    merge_min_share: float = knob(0.3, "share of each segment's visible points in the shared image segment",
                                  min_value=0.0, max_value=1.0)
    merge_touch_m: float = knob(0.6, "largest 3D gap between merged segments (m)", min_value=0.0, max_value=10.0)

    def validate(self) -> None:
        check_knobs(self)


@dataclass
class RefineStats:
    """What one :func:`refine_labels` call changed."""

    ground_points_moved: int = 0
    ground_regions_added: int = 0
    objects_split: int = 0
    objects_merged: int = 0
    object_segments_added: int = 0
    unsegmented_points_labelled: int = 0
    ground_points_to_objects: int = 0
    points_changed: int = 0


class _IdSource:
    """New object ids above every id in use; new ground ids from the free ones below CEILING_ID."""

    def __init__(self, labels: np.ndarray) -> None:
        used = np.unique(labels)
        self._next_object = max(int(used.max(initial=0)) + 1, FIRST_OBJECT_ID)
        ground_used = np.zeros(CEILING_ID, dtype=bool)
        ground_used[used[used < CEILING_ID].astype(np.int64)] = True
        ground_used[0] = True
        self._free_ground = list(np.flatnonzero(~ground_used)[::-1])

    def object_id(self) -> int:
        if self._next_object > MAX_SEGMENT_ID:
            raise OverflowError("no object id left")
        value = self._next_object
        self._next_object += 1
        return value

    def ground_id(self) -> int | None:
        return int(self._free_ground.pop()) if self._free_ground else None


def _group(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(unique keys, inverse, counts) of an int64 key array."""
    return np.unique(keys, return_inverse=True, return_counts=True)


def _mean_colours(keys: np.ndarray, colour: np.ndarray, n: int, known: np.ndarray | None = None) -> np.ndarray:
    """(n, 3) mean of ``colour`` (M, 3) per key 0..n-1 of ``keys`` (M,) over the rows ``known`` (default all;
    the others must hold 0); NaN rows for keys without such points."""
    count = np.bincount(keys, weights=None if known is None else known.astype(np.float64), minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.stack([np.bincount(keys, weights=colour[:, k], minlength=n) for k in range(3)], axis=1) \
            / count[:, None]


def ground_subsets(points: np.ndarray, is_ground: np.ndarray, point_segment: np.ndarray, tile_m: float = 2.0,
                   ) -> np.ndarray:
    """(N,) int64: the superpixel-like subset of each associated ground point (its image segment x its
    bird's-eye tile of ``tile_m``), numbered 0..n-1; -1 for points that are not ground or not seen. The
    units the ground refinement votes on (and what a ground clustering can take as its initial groups)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    point_segment = np.asarray(point_segment).astype(np.int64, copy=False)
    out = np.full(pts.shape[0], -1, dtype=np.int64)
    idx = np.flatnonzero(np.asarray(is_ground, dtype=bool) & (point_segment >= 0))
    if idx.size == 0:
        return out
    tiles = np.floor(pts[idx, :2] / tile_m).astype(np.int64)
    tiles -= tiles.min(axis=0)
    tile_key = tiles[:, 0] * (int(tiles[:, 1].max()) + 1) + tiles[:, 1]
    _, out[idx] = np.unique(point_segment[idx] * (int(tile_key.max()) + 1) + tile_key, return_inverse=True)
    return out


def _refine_ground(points: np.ndarray, labels: np.ndarray, out: np.ndarray, is_ground: np.ndarray,
                   point_segment: np.ndarray, config: RefineConfig, ids: _IdSource, stats: RefineStats,
                   colour: np.ndarray | None = None) -> None:
    region_point = is_ground & (labels > 0) & (labels < OBJECT_ID_BASE) & (labels != CEILING_ID)
    subsets = ground_subsets(points, region_point, point_segment, config.tile_m)
    idx = np.flatnonzero(subsets >= 0)
    if idx.size == 0:
        return
    _, subset, subset_size = _group(subsets[idx])
    region = labels[idx].astype(np.int64)
    # (subset, region) pair counts; the unclustered fallback never wins a vote
    pair_key = subset * OBJECT_ID_BASE + region
    pairs, pair_inverse, pair_count = _group(pair_key)
    pair_subset, pair_region = pairs // OBJECT_ID_BASE, pairs % OBJECT_ID_BASE
    votes = np.where(pair_region == UNCLUSTERED_GROUND_ID, 0, pair_count).astype(np.float64)
    total = subset_size.astype(np.float64)
    if colour is not None and config.ground_colour_sigma > 0:
        # a region whose colour is far from the subset's counts less: a subset of puddle inside a grass region
        # can go to the puddle region next to it when that one holds a part of the subset too
        c = colour[idx].astype(np.float64) * np.array([config.colour_lightness_weight, 1.0, 1.0])
        known = np.isfinite(c).all(axis=1)  # seen points without a colour do not shift the means
        c[~known] = 0.0
        subset_colour = _mean_colours(subset, c, subset_size.size, known)
        regions, region_of = np.unique(region, return_inverse=True)
        region_colour = _mean_colours(region_of, c, regions.size, known)
        d = np.linalg.norm(subset_colour[pair_subset] - region_colour[np.searchsorted(regions, pair_region)], axis=1)
        weight = np.nan_to_num(np.exp(-0.5 * (d / config.ground_colour_sigma) ** 2), nan=1.0)  # no colour: 1
        votes *= weight
        total = np.bincount(pair_subset, weights=pair_count * weight, minlength=subset_size.size)
    order = np.lexsort((-votes, pair_subset))  # per subset, the largest vote first
    first = np.ones(order.size, dtype=bool)
    first[1:] = pair_subset[order][1:] != pair_subset[order][:-1]
    best = order[first]
    winner = np.zeros(subset_size.size, dtype=np.int64)
    winner_votes = np.zeros(subset_size.size, dtype=np.float64)
    winner[pair_subset[best]] = pair_region[best]
    winner_votes[pair_subset[best]] = votes[best]
    accept = (subset_size >= config.ground_min_subset_points) & \
        (winner_votes >= config.ground_min_share * total) & (winner_votes > 0)
    if config.split_ground:
        _split_ground(idx, region, subset, subset_size, pair_inverse, pair_count, pair_subset, pair_region,
                      accept, winner, config, ids, stats)
    moved = accept[subset] & (winner[subset] != region)
    out[idx[moved]] = winner[subset][moved].astype(np.uint32)
    stats.ground_points_moved += int(moved.sum())


def _split_ground(idx, region, subset, subset_size, pair_inverse, pair_count, pair_subset, pair_region,
                  accept, winner, config, ids, stats) -> None:
    """Image subsets that hold enough of a region's visible points, but not most of them, become regions."""
    regions, region_inverse, region_size = _group(region)
    share = subset_size / region_size[np.searchsorted(regions, winner)].clip(min=1)
    candidate = accept & (subset_size >= config.ground_split_min_points) & (share <= config.ground_split_max_share)
    for s in np.flatnonzero(candidate):
        new = ids.ground_id()
        if new is None:
            break
        winner[s] = new
        stats.ground_regions_added += 1


def _refine_objects(points: np.ndarray, labels: np.ndarray, out: np.ndarray, is_ground: np.ndarray,
                    point_segment: np.ndarray, depth_m: np.ndarray | None, config: RefineConfig, ids: _IdSource,
                    stats: RefineStats) -> None:
    objects = ~is_ground & (labels >= OBJECT_ID_BASE)
    visible = point_segment >= 0
    depth = np.linalg.norm(points, axis=1) if depth_m is None else np.nan_to_num(depth_m, nan=0.0)
    # 1. the unsegmented part: one new segment per image segment with enough points
    unseg = np.flatnonzero(objects & visible & (labels == UNSEGMENTED_OBJECT_ID))
    if unseg.size:
        # per image segment, cut where the sorted depths jump by more than split_depth_gap_m (one image
        # segment can cover a near thing and a far one of the same colour)
        order = np.lexsort((depth[unseg], point_segment[unseg]))
        unseg = unseg[order]
        seg_of, d = point_segment[unseg], depth[unseg]
        cut = np.r_[True, (seg_of[1:] != seg_of[:-1]) | (np.diff(d) > config.split_depth_gap_m)]
        starts = np.flatnonzero(cut)
        ends = np.r_[starts[1:], unseg.size]
        for start, end in zip(starts, ends, strict=True):
            if end - start >= config.min_new_segment_points:
                out[unseg[start:end]] = ids.object_id()
                stats.object_segments_added += 1
                stats.unsegmented_points_labelled += int(end - start)
    # 2. LiDAR segments that image segments at different depths cut
    seg_idx = np.flatnonzero(objects & visible & (labels > UNSEGMENTED_OBJECT_ID))
    if seg_idx.size == 0:
        return
    order = np.argsort(labels[seg_idx], kind="stable")
    seg_idx = seg_idx[order]
    seg_labels = labels[seg_idx]
    starts = np.flatnonzero(np.r_[True, seg_labels[1:] != seg_labels[:-1]])
    ends = np.r_[starts[1:], seg_idx.size]
    for start, end in zip(starts, ends, strict=True):
        if end - start < 2 * config.split_min_points:
            continue
        members = seg_idx[start:end]
        parts = _depth_parts(members, point_segment, depth, config)
        if parts is None:
            continue
        _apply_split(points, labels, out, int(seg_labels[start]), members, parts, config, ids, stats)


def _depth_parts(members: np.ndarray, point_segment: np.ndarray, depth: np.ndarray,
                 config: RefineConfig) -> np.ndarray | None:
    """Per member point a part index (image segments joined when their median depths are close), -1 for
    points of image segments too small to count; None when the segment stays whole."""
    image_segs, inverse, counts = _group(point_segment[members].astype(np.int64))
    big = counts >= max(config.split_min_points // 2, 1)
    if big.sum() < 2:
        return None
    # each image segment's depth interval (10th..90th percentile); intervals that overlap or lie closer than
    # split_depth_gap_m join one part (1-D single linkage): a part is a surface at a depth of its own
    low = np.full(image_segs.size, np.nan)
    high = np.full(image_segs.size, np.nan)
    for k in np.flatnonzero(big):
        low[k], high[k] = np.percentile(depth[members[inverse == k]], (10, 90))
    big_k = np.flatnonzero(big)
    by_depth = big_k[np.argsort(low[big_k])]
    part_of = np.full(image_segs.size, -1, dtype=np.int64)
    part, reach = 0, -np.inf
    for i, k in enumerate(by_depth):
        if i and low[k] - reach > config.split_depth_gap_m:
            part += 1
        reach = max(reach, high[k])
        part_of[k] = part
    if part == 0:
        return None
    point_part = part_of[inverse]
    sizes = np.bincount(point_part[point_part >= 0], minlength=part + 1)
    ok = (sizes >= config.split_min_points) & (sizes >= config.split_min_share * members.size)
    if ok.sum() < 2:
        return None
    # parts too small to stand alone go with the nearest (in depth) part that does
    keep = np.flatnonzero(ok)
    centre = np.array([np.median(depth[members[point_part == p]]) for p in range(part + 1)])
    remap = np.array([keep[np.argmin(np.abs(centre[keep] - centre[p]))] for p in range(part + 1)])
    point_part = np.where(point_part >= 0, remap[np.maximum(point_part, 0)], -1)
    return point_part


def _apply_split(points: np.ndarray, labels: np.ndarray, out: np.ndarray, segment_id: int, members: np.ndarray,
                 parts: np.ndarray, config: RefineConfig, ids: _IdSource, stats: RefineStats) -> None:
    seeds = members[parts >= 0]
    seed_part = parts[parts >= 0]
    whole = np.flatnonzero(labels == segment_id)
    tree = cKDTree(points[seeds])
    dist, nearest = tree.query(points[whole], k=1, distance_upper_bound=config.split_follow_radius_m)
    found = np.isfinite(dist)
    point_part = np.full(whole.size, -1, dtype=np.int64)
    point_part[found] = seed_part[nearest[found]]
    counts = np.bincount(point_part[point_part >= 0])
    largest = int(np.argmax(counts))  # keeps the old id (with the points no part reaches)
    for p in np.unique(point_part[point_part >= 0]):
        if p == largest:
            continue
        out[whole[point_part == p]] = ids.object_id()
        stats.object_segments_added += 1
    stats.objects_split += 1


def _merge_objects(points: np.ndarray, out: np.ndarray, point_segment: np.ndarray, depth_m: np.ndarray | None,
                   config: RefineConfig, stats: RefineStats) -> None:
    """Object segments that one image segment covers at one depth and that touch in 3D become one (the
    smallest id of them stays)."""
    depth = np.linalg.norm(points, axis=1) if depth_m is None else np.nan_to_num(depth_m, nan=0.0)
    idx = np.flatnonzero((out > UNSEGMENTED_OBJECT_ID) & (point_segment >= 0))
    if idx.size == 0:
        return
    segs, seg_visible = np.unique(out[idx], return_counts=True)
    visible_of = dict(zip(segs.tolist(), seg_visible.tolist(), strict=True))
    key = out[idx].astype(np.int64) * (int(point_segment.max()) + 1) + point_segment[idx]
    keys, inverse, counts = _group(key)
    key_label, key_image = keys // (int(point_segment.max()) + 1), keys % (int(point_segment.max()) + 1)
    parent: dict[int, int] = {}

    def find(x: int) -> int:
        while parent.get(x, x) != x:
            x = parent[x]
        return x

    trees: dict[int, cKDTree] = {}
    for image_seg in np.unique(key_image):
        cand = [c for c in np.flatnonzero(key_image == image_seg)
                if counts[c] >= config.merge_min_points
                and counts[c] >= config.merge_min_share * visible_of[int(key_label[c])]]
        if len(cand) < 2:
            continue
        spans = [(int(key_label[c]), *np.percentile(depth[idx[inverse == c]], (10, 90))) for c in cand]
        for i in range(len(spans)):
            for j in range(i + 1, len(spans)):
                (a, lo_a, hi_a), (b, lo_b, hi_b) = spans[i], spans[j]
                if lo_b - hi_a > config.split_depth_gap_m or lo_a - hi_b > config.split_depth_gap_m:
                    continue
                root_a, root_b = find(a), find(b)
                if root_a == root_b:
                    continue
                if a not in trees:
                    trees[a] = cKDTree(points[out == a])
                dist, _ = trees[a].query(points[out == b], k=1, distance_upper_bound=config.merge_touch_m)
                if np.isfinite(dist).any():
                    parent[max(root_a, root_b)] = min(root_a, root_b)
                    stats.objects_merged += 1
    if parent:
        ids = np.unique(out[out > UNSEGMENTED_OBJECT_ID])
        roots = np.array([find(int(i)) for i in ids], dtype=np.uint32)
        moved = np.flatnonzero(out > UNSEGMENTED_OBJECT_ID)
        out[moved] = roots[np.searchsorted(ids, out[moved])]


def _ground_to_objects(points: np.ndarray, out: np.ndarray, is_ground: np.ndarray, point_segment: np.ndarray,
                       colour: np.ndarray, config: RefineConfig, stats: RefineStats) -> None:
    """Seen ground points next to (``ground_to_objects_m``) a seen point of an object segment in the same image
    segment join that object where their colour is nearer the object's mean colour than their ground
    region's (by ``ground_to_objects_margin``): the base of a bush that the ground fit took."""
    seen = np.flatnonzero(point_segment >= 0)
    seen = seen[np.isfinite(colour[seen]).all(axis=1)]
    ground = seen[is_ground[seen] & (out[seen] > 0) & (out[seen] < OBJECT_ID_BASE)]
    objects = seen[~is_ground[seen] & (out[seen] > UNSEGMENTED_OBJECT_ID)]
    if ground.size == 0 or objects.size == 0:
        return
    # the image segment as a 4th coordinate far apart: a neighbour must lie in the point's image segment
    far = 10.0 * (float(np.ptp(points, axis=0).max()) + config.ground_to_objects_m + 1.0)
    tree = cKDTree(np.c_[points[objects], point_segment[objects] * far])
    dist, nearest = tree.query(np.c_[points[ground], point_segment[ground] * far], k=1,
                               distance_upper_bound=config.ground_to_objects_m)
    found = np.isfinite(dist)
    if not found.any():
        return
    ground, target = ground[found], out[objects[nearest[found]]]
    scale = np.array([config.colour_lightness_weight, 1.0, 1.0])
    both = seen[out[seen] > 0]  # the ground regions' and the objects' seen points
    ids, inverse = np.unique(out[both], return_inverse=True)
    mean = _mean_colours(inverse, colour[both] * scale, ids.size)
    c = colour[ground] * scale
    to_object = np.linalg.norm(c - mean[np.searchsorted(ids, target)], axis=1)
    to_region = np.linalg.norm(c - mean[np.searchsorted(ids, out[ground])], axis=1)
    join = to_object + config.ground_to_objects_margin < to_region
    out[ground[join]] = target[join]
    stats.ground_points_to_objects += int(join.sum())


def refine_labels(points: np.ndarray, labels: np.ndarray, is_ground: np.ndarray, point_segment: np.ndarray,
                  config: RefineConfig | None = None, depth_m: np.ndarray | None = None,
                  stats: RefineStats | None = None, point_colour: np.ndarray | None = None) -> np.ndarray:
    """New labels (N,) uint32 of one scan: ``labels`` (N,) (LiDAR-only presegment ids), ``is_ground`` (N,),
    ``point_segment`` (N,) int32 (image segment per point, -1 where not visible), ``points`` (N, 3) in the
    LiDAR frame. ``depth_m``: the points' depth in the camera (Association.depth_m); default the range.
    ``stats``: filled with what changed. ``point_colour``: (N, 3) CIE Lab of each point's pixel (NaN where not
    seen; :func:`salt_camera.image_segments.image_lab`), for the colour knobs (without it they do nothing)."""
    config = config or RefineConfig()
    config.validate()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    labels = np.asarray(labels).astype(np.uint32, copy=False)
    is_ground = np.asarray(is_ground, dtype=bool)
    point_segment = np.asarray(point_segment).astype(np.int64, copy=False)
    if not (pts.shape[0] == labels.shape[0] == is_ground.shape[0] == point_segment.shape[0]):
        raise ValueError(f"points {pts.shape}, labels {labels.shape}, is_ground {is_ground.shape} and "
                         f"point_segment {point_segment.shape} must have one row per point")
    colour = None
    if point_colour is not None:
        colour = np.asarray(point_colour).reshape(-1, 3)  # only the seen rows are read (and cast)
        if colour.shape[0] != pts.shape[0]:
            raise ValueError(f"point_colour {colour.shape} must have one row per point ({pts.shape[0]})")
    stats = stats if stats is not None else RefineStats()
    out = labels.copy()
    ids = _IdSource(labels)
    if config.refine_ground:
        _refine_ground(pts, labels, out, is_ground, point_segment, config, ids, stats,
                       colour if config.ground_colour_sigma > 0 else None)
    if config.refine_objects:
        _refine_objects(pts, labels, out, is_ground, point_segment, depth_m, config, ids, stats)
    if colour is not None and config.ground_to_objects_m > 0:
        _ground_to_objects(pts, out, is_ground, point_segment, colour, config, stats)
    if config.merge_objects:
        _merge_objects(pts, out, point_segment, depth_m, config, stats)
    stats.points_changed = int((out != labels).sum())
    return out
