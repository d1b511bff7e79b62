"""Panoptic and 4D panoptic metrics of a class-agnostic presegmentation (pure numpy).

Protocol (SALT paper, Sec. "Metrics and Evaluation", following the zero-shot evaluation of
SAL, Osep et al. 2024):

1. **Semantic oracle**: every predicted segment id gets the majority ground-truth class of its
   points over the *whole sequence* (points of ignored class 0 do not vote).
2. **Stuff merging**: in each frame, all predicted segments whose oracle class is a stuff class
   are merged into one segment per class (stuff may be split into many presegments).
3. **Matching** as in the semantic-kitti-api panoptic evaluation (Behley et al. 2021,
   ``PanopticEval``; Kirillov et al. CVPR 2019 for PQ): per frame and class, a predicted and a
   ground-truth segment match when IoU > 0.5 (which makes matching unique); points whose
   ground truth is class 0 are removed first; unmatched segments under ``min_points`` (50)
   points count neither as FP nor FN. Per class c, summed over frames:
   ``SQ_c = sum_TP IoU / |TP|``, ``RQ_c = |TP| / (|TP| + |FP|/2 + |FN|/2)``,
   ``PQ_c = SQ_c * RQ_c``. PQ, RQ, SQ, PQ_th, PQ_st are means over the classes present in the
   ground truth (a class with no TP, FP or FN at all, i.e. only tiny ground-truth segments and
   no prediction, has no defined PQ and is left out of the means).
4. **mIoU**: per-point IoU of the oracle classes over the whole sequence,
   ``IoU_c = TP / (TP + FP + FN)``, mean over classes present in the ground truth.
5. **LSTQ** (Aygun et al., "4D Panoptic LiDAR Segmentation", CVPR 2021):
   ``LSTQ = sqrt(S_cls * S_assoc)`` with ``S_cls`` = mIoU over the sequence and
   ``S_assoc = 1/|T| sum_t 1/|t| sum_{s: s∩t≠∅} TPA(s,t) * IoU(s,t)``, where ``t`` runs over
   ground-truth thing tracks (class, instance) over the whole sequence, ``s`` over predicted
   tracks (segment ids whose oracle class is a thing class: predicted ids *are* the tracks),
   ``TPA(s,t) = |s ∩ t|`` and ``IoU(s,t) = |s ∩ t| / |s ∪ t|``. As in the reference
   implementation, ground-truth instances under ``min_points`` points in a frame are removed
   from that frame for the association term.

6. **Annotator effort** (:func:`annotator_effort`; how much work the presegmentation leaves):
   ``clicks`` = predicted segment ids (> 0) with at least ``click_min_points`` (50) points over the
   whole sequence, all points of the id counted, class-0 points included (the annotator sees and
   names every visible segment once, whatever its ground truth); ``points_to_fix`` = % of the
   evaluated points (class > 0) whose segment's oracle class is not their own class, unlabelled
   points (id 0) included since they must be painted by hand (= 100 - point accuracy of the oracle
   classes); ``things_split`` = ground-truth thing instances ((class, instance id > 0) over the whole
   sequence) with at least two predicted ids > 0 holding >= ``split_min_share`` (20 %) of the
   instance's points each (the unlabelled part of an instance is not a part: it is already in
   points_to_fix).

Everything is vectorised over the concatenated sequence with ``np.unique`` / ``np.bincount``
on combined integer keys; there is no per-point Python loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from salt_eval.classes import ClassMap, get_class_map

SEMANTIC_MASK = 0xFFFF


@dataclass
class PanopticCounts:
    """Per-class panoptic matching counts summed over frames (index = dense class)."""

    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray
    iou_sum: np.ndarray
    #: with ``details``: the same four per (dense frame, class), shape (n_frames, n_classes)
    per_frame: dict[str, np.ndarray] | None = None
    #: with ``details``: per input point 1 = its predicted segment is matched to its ground-truth
    #: segment, 0 = not (wrong, split, merged or unlabelled), -1 = ignored (class 0)
    point_status: np.ndarray | None = None

    def quality(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(PQ, RQ, SQ, defined) per class; PQ/RQ/SQ are NaN where not defined."""
        tp = self.tp.astype(np.float64)
        denominator = tp + 0.5 * self.fp + 0.5 * self.fn
        defined = denominator > 0
        with np.errstate(invalid="ignore", divide="ignore"):
            sq = np.where(tp > 0, self.iou_sum / np.maximum(tp, 1.0), 0.0)
            rq = np.where(defined, tp / np.where(defined, denominator, 1.0), np.nan)
        sq = np.where(defined, sq, np.nan)
        return sq * rq, rq, sq, defined


@dataclass
class AssociationResult:
    """S_assoc of Aygun et al. 2021 over the whole sequence, overall and per class."""

    s_assoc: float  # NaN when there is no ground-truth track
    n_gt_tracks: int
    n_pred_tracks: int
    per_class: np.ndarray  # mean association quality of the tracks of each class (NaN if none)
    tracks_per_class: np.ndarray


@dataclass
class EvalResult:
    """All metrics of one sequence, in percent, plus the bookkeeping that explains them."""

    summary: dict[str, float | None]
    per_class: list[dict[str, Any]]
    info: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"units": "percent", "summary": self.summary, "per_class": self.per_class,
                "info": self.info, "notes": self.notes}

    def format_table(self) -> str:
        """A readable plain-text table: summary line, per-class table, protocol notes."""
        return format_result(self.to_dict())


def _as_int64(values: np.ndarray) -> np.ndarray:
    return np.asarray(values).astype(np.int64, copy=False)


def _dense_limit(n_values: int) -> int:
    """Largest value span that is compacted with a lookup table instead of a sort."""
    return min(max(4 * n_values, 1 << 20), 1 << 24)


def compact(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sorted unique values, index of every value in them)``, like ``np.unique(...,
    return_inverse=True)`` but O(n) through a lookup table when the value span is small;
    otherwise a hash-based ``np.unique`` plus ``searchsorted``."""
    values = _as_int64(values)
    if values.size == 0:
        return values[:0], np.zeros(0, dtype=np.int64)
    low = int(values.min())
    span = int(values.max()) - low + 1
    if span <= _dense_limit(values.size):
        shifted = values - low
        present = np.bincount(shifted, minlength=span) > 0
        table = np.cumsum(present) - 1
        return np.flatnonzero(present) + low, table[shifted]
    uniques = np.unique(values)
    return uniques, np.searchsorted(uniques, values)


def pair_counts(a: np.ndarray, b: np.ndarray, n_b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct pairs ``(a, b)`` of non-negative indices and how often each occurs.

    ``bincount`` over ``a * n_b + b``, in blocks of ``a`` when that span is large (a few
    passes over the keys cost less than a sort); a sort (``np.unique``) only for huge spans.
    """
    keys = _as_int64(a) * np.int64(n_b) + _as_int64(b)
    if keys.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy(), empty.copy()
    span = int(keys.max()) + 1
    limit = _dense_limit(keys.size)
    n_blocks = -(-span // limit)
    if n_blocks > 16:
        pairs, counts = np.unique(keys, return_counts=True)
        return pairs // n_b, pairs % n_b, counts.astype(np.int64)
    block = -(-span // n_blocks)
    pair_parts, count_parts = [], []
    for start in range(0, span, block):
        chunk = keys if n_blocks == 1 else keys[(keys >= start) & (keys < start + block)] - start
        counts = np.bincount(chunk, minlength=min(block, span - start))
        nonzero = np.flatnonzero(counts)
        pair_parts.append(nonzero + start)
        count_parts.append(counts[nonzero])
    pairs = np.concatenate(pair_parts)
    return pairs // n_b, pairs % n_b, np.concatenate(count_parts).astype(np.int64)


def semantic_oracle(pred_segment: np.ndarray, gt_class: np.ndarray,
                    n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """Majority ground-truth class of every predicted segment id over all given points.

    Returns ``(segment_ids, oracle_class)`` for the sorted non-zero ids; a segment whose
    points are all of class 0 gets class 0. Ties go to the lower class index. Vectorised:
    one count over the key ``segment_index * n_classes + class``.
    """
    segment_ids, oracle, _ = _oracle(np.asarray(pred_segment), _as_int64(gt_class), n_classes)
    keep = segment_ids > 0
    return segment_ids[keep], oracle[keep]


def _oracle(pred_segment: np.ndarray, gt_class: np.ndarray,
            n_classes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(all ids incl. 0, oracle class per id, index of each point's id)."""
    segment_ids, segment_index = compact(pred_segment)
    oracle = np.zeros(segment_ids.shape[0], dtype=np.int64)
    voting = (gt_class > 0) & (_as_int64(pred_segment) > 0)
    seg, cls, counts = pair_counts(segment_index[voting], gt_class[voting], n_classes)
    if seg.size:
        order = np.lexsort((cls, -counts, seg))
        seg_sorted = seg[order]
        first = np.ones(seg_sorted.shape[0], dtype=bool)
        first[1:] = seg_sorted[1:] != seg_sorted[:-1]
        oracle[seg_sorted[first]] = cls[order][first]
    oracle[segment_ids == 0] = 0
    return segment_ids, oracle, segment_index


def oracle_point_classes(pred_segment: np.ndarray, gt_class: np.ndarray,
                         n_classes: int) -> np.ndarray:
    """Per-point predicted class from the semantic oracle (0 where the segment id is 0)."""
    _, oracle, segment_index = _oracle(np.asarray(pred_segment), _as_int64(gt_class), n_classes)
    return oracle[segment_index]


def per_frame_oracle_point_classes(frame: np.ndarray, pred_segment: np.ndarray, gt_class: np.ndarray,
                                   n_classes: int) -> np.ndarray:
    """Like :func:`oracle_point_classes` but voting per (frame, segment id): a diagnostic, not the
    protocol. Where it disagrees with the sequence oracle, ids name different things in
    different frames (ids not kept consistent over the sequence)."""
    pred_segment = _as_int64(pred_segment)
    _, frame_index = compact(frame)
    segment_ids, segment_index = compact(pred_segment)
    # key 0 stays 0 only for unlabelled points, so the oracle's "id 0 = class 0" rule holds
    key = np.where(pred_segment > 0, frame_index * segment_ids.size + segment_index + 1, 0)
    _, oracle, key_index = _oracle(key, _as_int64(gt_class), n_classes)
    return oracle[key_index]


def panoptic_counts(frame: np.ndarray, gt_class: np.ndarray, gt_instance: np.ndarray,
                    pred_class: np.ndarray, pred_instance: np.ndarray, is_thing: np.ndarray,
                    min_points: int = 50, iou_threshold: float = 0.5, details: bool = False) -> PanopticCounts:
    """TP/FP/FN and summed TP IoU per class (Kirillov et al. 2019; semantic-kitti-api rules).

    Segments are per frame: ground truth ``(frame, class, instance)`` for things and
    ``(frame, class)`` for stuff; predictions ``(frame, class, instance)`` for thing classes
    and ``(frame, class)`` for stuff classes (this is the stuff merging). Points with
    ``gt_class == 0`` are dropped first, points with ``pred_class == 0`` belong to no predicted
    segment. ``iou_threshold`` must be >= 0.5 so that matches are unique. ``details`` adds
    per-frame counts and a per-point match status (for pictures).
    """
    if iou_threshold < 0.5:
        raise ValueError("iou_threshold must be >= 0.5 (unique matching)")
    n_classes = int(is_thing.shape[0])
    gt_class = _as_int64(gt_class)
    keep = gt_class > 0
    zeros = np.zeros(n_classes, dtype=np.int64)
    if not keep.any():
        return PanopticCounts(zeros, zeros.copy(), zeros.copy(), np.zeros(n_classes))
    _, frame_index = compact(_as_int64(frame)[keep])
    gc = gt_class[keep]
    pc = _as_int64(pred_class)[keep]

    # Ground-truth segment = (frame, class, instance or 0 for stuff), compacted in two steps.
    gi = np.where(is_thing[gc], _as_int64(gt_instance)[keep] & 0xFFFF, 0)
    gt_track_codes, gt_track = compact(gc << 16 | gi)
    gt_keys, gt_index = compact(frame_index * gt_track_codes.size + gt_track)
    gt_area = np.bincount(gt_index, minlength=gt_keys.size)
    gt_seg_class = gt_track_codes[gt_keys % gt_track_codes.size] >> 16

    # Predicted segment = (frame, instance) for thing classes, (frame, class) for stuff.
    in_pred = pc > 0
    instance_ids, instance_index = compact(_as_int64(pred_instance)[keep][in_pred])
    pc_in = pc[in_pred]
    n_codes = instance_ids.size + n_classes
    pred_code = np.where(is_thing[pc_in], instance_index, instance_ids.size + pc_in)
    pred_keys, pred_index_sub = compact(frame_index[in_pred] * n_codes + pred_code)
    pred_area = np.bincount(pred_index_sub, minlength=pred_keys.size)
    # class of each predicted segment: first point of it tells
    pred_seg_class = np.zeros(pred_keys.size, dtype=np.int64)
    pred_seg_class[pred_index_sub] = pc_in

    # Intersections only between segments of the same class (the api masks per class).
    same = pc_in == gc[in_pred]
    pair_pred, pair_gt_track, intersection = pair_counts(
        pred_index_sub[same], gt_track[in_pred][same], gt_track_codes.size)
    # frame of the pair = frame of the predicted segment
    pair_frame = pred_keys[pair_pred] // n_codes
    pair_gt = np.searchsorted(gt_keys, pair_frame * gt_track_codes.size + pair_gt_track)
    iou = intersection / (pred_area[pair_pred] + gt_area[pair_gt] - intersection)
    matched = iou > iou_threshold

    gt_matched = np.zeros(gt_keys.size, dtype=bool)
    gt_matched[pair_gt[matched]] = True
    pred_matched = np.zeros(pred_keys.size, dtype=bool)
    pred_matched[pair_pred[matched]] = True

    fn_seg = ~gt_matched & (gt_area >= min_points)
    fp_seg = ~pred_matched & (pred_area >= min_points)
    tp = np.bincount(gt_seg_class[pair_gt[matched]], minlength=n_classes)
    iou_sum = np.bincount(gt_seg_class[pair_gt[matched]], weights=iou[matched], minlength=n_classes)
    fn = np.bincount(gt_seg_class[fn_seg], minlength=n_classes)
    fp = np.bincount(pred_seg_class[fp_seg], minlength=n_classes)
    counts = PanopticCounts(tp.astype(np.int64), fp.astype(np.int64), fn.astype(np.int64),
                            iou_sum.astype(np.float64))
    if not details:
        return counts
    n_frames = int(frame_index.max()) + 1
    gt_frame = gt_keys // gt_track_codes.size
    pred_frame = pred_keys // n_codes

    def by_frame(frames: np.ndarray, classes: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        cells = np.bincount(frames * n_classes + classes, weights=weights, minlength=n_frames * n_classes)
        return cells.reshape(n_frames, n_classes)

    tp_gt = pair_gt[matched]
    counts.per_frame = {
        "tp": by_frame(gt_frame[tp_gt], gt_seg_class[tp_gt]),
        "iou_sum": by_frame(gt_frame[tp_gt], gt_seg_class[tp_gt], iou[matched]),
        "fn": by_frame(gt_frame[fn_seg], gt_seg_class[fn_seg]),
        "fp": by_frame(pred_frame[fp_seg], pred_seg_class[fp_seg]),
    }
    match_of_pred = np.full(pred_keys.size, -1, dtype=np.int64)
    match_of_pred[pair_pred[matched]] = pair_gt[matched]
    status_kept = np.zeros(gc.shape[0], dtype=np.int8)
    status_kept[in_pred] = (match_of_pred[pred_index_sub] == gt_index[in_pred]).astype(np.int8)
    status = np.full(gt_class.shape[0], -1, dtype=np.int8)
    status[keep] = status_kept
    counts.point_status = status
    return counts


def confusion_matrix(gt_class: np.ndarray, pred_class: np.ndarray, n_classes: int) -> np.ndarray:
    """(n_classes, n_classes) point counts, rows = ground truth, columns = prediction."""
    keys = _as_int64(gt_class) * n_classes + _as_int64(pred_class)
    return np.bincount(keys, minlength=n_classes * n_classes).reshape(n_classes, n_classes)


def iou_from_confusion(confusion: np.ndarray) -> np.ndarray:
    """Per-class IoU = TP / (TP + FP + FN), ground-truth class 0 (ignored) removed; NaN if empty.

    As in the semantic-kitti-api, predictions on ignored points are not false positives,
    and a point of class c predicted as 0 (unlabelled) is a false negative of c.
    """
    conf = confusion.astype(np.float64).copy()
    conf[0, :] = 0.0
    tp = np.diag(conf)
    fp = conf.sum(axis=0) - tp
    fn = conf.sum(axis=1) - tp
    union = tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, tp / np.where(union > 0, union, 1.0), np.nan)
    iou[0] = np.nan
    return iou


def association_quality(frame: np.ndarray, gt_class: np.ndarray, gt_instance: np.ndarray,
                        pred_track: np.ndarray, is_thing: np.ndarray,
                        min_points: int = 50) -> AssociationResult:
    """S_assoc (Aygun et al. 2021, eq. for the association score) over the whole sequence.

    ``pred_track`` is the predicted track id per point (0 = no track). Ground-truth tracks
    are thing points with an instance id > 0, keyed by (class, instance) over all frames.
    Points of class 0, and ground-truth instances under ``min_points`` points in a frame,
    are removed before counting, as in the reference implementation.
    """
    n_classes = int(is_thing.shape[0])
    gt_class = _as_int64(gt_class)
    gt_instance = _as_int64(gt_instance) & 0xFFFF
    pred_track = _as_int64(pred_track)
    per_class = np.full(n_classes, np.nan)
    tracks_per_class = np.zeros(n_classes, dtype=np.int64)

    # Only points on a GT track or a predicted track can contribute.
    on_gt = is_thing[gt_class] & (gt_instance > 0) & (gt_class > 0)
    relevant = (gt_class > 0) & (on_gt | (pred_track > 0))
    on_gt = on_gt[relevant]
    gt_code = np.where(on_gt, gt_class[relevant] << 16 | gt_instance[relevant], 0)
    pred_code = pred_track[relevant]
    _, frame_index = compact(_as_int64(frame)[relevant])

    # Drop ground-truth instances that have under min_points points in a frame.
    gt_ids_all, gt_all_index = compact(gt_code)
    frame_keys, frame_key_index = compact(frame_index * gt_ids_all.size + gt_all_index)
    size_in_frame = np.bincount(frame_key_index, minlength=frame_keys.size)[frame_key_index]
    keep = ~(on_gt & (size_in_frame < min_points))
    gt_code, pred_code = gt_code[keep], pred_code[keep]

    has_gt, has_pred = gt_code > 0, pred_code > 0
    gt_ids, gt_index_sub = compact(gt_code[has_gt])
    pred_ids, pred_index_sub = compact(pred_code[has_pred])
    if gt_ids.size == 0:
        return AssociationResult(math.nan, 0, int(pred_ids.size), per_class, tracks_per_class)
    gt_size = np.bincount(gt_index_sub, minlength=gt_ids.size).astype(np.float64)
    pred_size = np.bincount(pred_index_sub, minlength=pred_ids.size).astype(np.float64)

    gt_index = np.full(gt_code.shape[0], -1, dtype=np.int64)
    gt_index[has_gt] = gt_index_sub
    pred_index = np.full(pred_code.shape[0], -1, dtype=np.int64)
    pred_index[has_pred] = pred_index_sub
    both = has_gt & has_pred
    pair_pred, pair_gt, tpa = pair_counts(pred_index[both], gt_index[both], gt_ids.size)
    tpa = tpa.astype(np.float64)
    tpa_iou = tpa * tpa / (pred_size[pair_pred] + gt_size[pair_gt] - tpa)
    per_track = np.bincount(pair_gt, weights=tpa_iou, minlength=gt_ids.size) / gt_size

    track_class = gt_ids >> 16
    tracks_per_class = np.bincount(track_class, minlength=n_classes).astype(np.int64)
    sums = np.bincount(track_class, weights=per_track, minlength=n_classes)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_class = np.where(tracks_per_class > 0, sums / np.maximum(tracks_per_class, 1), np.nan)
    return AssociationResult(float(per_track.mean()), int(gt_ids.size), int(pred_ids.size),
                             per_class, tracks_per_class)


@dataclass
class EffortResult:
    """Annotator-effort figures of one sequence (see :func:`annotator_effort`)."""

    clicks: int
    n_evaluated: int
    n_to_fix: int
    to_fix_per_class: np.ndarray  # points to fix per ground-truth class (index = dense class)
    points_per_class: np.ndarray  # evaluated points per ground-truth class
    things_split: int
    gt_thing_instances: int
    #: with ``pred_is_ground``: points to fix in ground segments / object segments / unlabelled
    to_fix_in_ground: int | None = None
    to_fix_in_objects: int | None = None
    to_fix_unlabelled: int = 0

    @property
    def to_fix_share(self) -> float:
        return self.n_to_fix / self.n_evaluated if self.n_evaluated else math.nan

    @property
    def split_share(self) -> float:
        return self.things_split / self.gt_thing_instances if self.gt_thing_instances else math.nan


def annotator_effort(pred_segment: np.ndarray, gt_class: np.ndarray, gt_instance: np.ndarray,
                     pred_class: np.ndarray, is_thing: np.ndarray, click_min_points: int = 50,
                     split_min_share: float = 0.2, pred_is_ground: np.ndarray | None = None,
                     segment_index: np.ndarray | None = None, n_segments: int | None = None) -> EffortResult:
    """Clicks, points to fix and split thing instances (module docstring, item 6).

    ``gt_class`` is the dense class after the class map (0 = ignored), ``pred_class`` the per-point
    oracle class (0 where the id is 0). ``segment_index`` / ``n_segments`` (index of every point's
    id in the sorted ids, number of ids) may be passed when already computed. ``pred_is_ground``
    (per point: its predicted segment is a ground segment) splits the points to fix into ground
    segments, object segments and unlabelled points (id 0, whatever ``pred_is_ground`` says there).
    """
    pred_segment = _as_int64(pred_segment)
    gt_class = _as_int64(gt_class)
    n_classes = int(is_thing.shape[0])
    if segment_index is None or n_segments is None:
        segment_ids, segment_index = compact(pred_segment)
        n_segments = int(segment_ids.size)
    labelled = pred_segment > 0

    # Clicks: every id > 0 with enough points, all its points counted (class 0 included).
    size = np.bincount(segment_index[labelled], minlength=n_segments)
    clicks = int((size >= click_min_points).sum())

    # Points to fix: evaluated points whose oracle class is not theirs (id 0 has class 0: always).
    evaluated = gt_class > 0
    to_fix = evaluated & (_as_int64(pred_class) != gt_class)
    points_per_class = np.bincount(gt_class[evaluated], minlength=n_classes)
    to_fix_per_class = np.bincount(gt_class[to_fix], minlength=n_classes)

    # Split things: (class, instance) over the sequence, parts = ids > 0 with >= split_min_share.
    on_instance = evaluated & is_thing[gt_class] & (_as_int64(gt_instance) > 0)
    instance_ids, instance_index = compact(gt_class[on_instance] << 16 | (_as_int64(gt_instance)[on_instance] & 0xFFFF))
    instance_size = np.bincount(instance_index, minlength=instance_ids.size)
    part = labelled[on_instance]
    pair_instance, _, shared = pair_counts(instance_index[part], segment_index[on_instance][part], n_segments)
    big = shared / np.maximum(instance_size[pair_instance], 1) >= split_min_share
    parts = np.bincount(pair_instance[big], minlength=instance_ids.size)
    things_split = int((parts >= 2).sum())

    result = EffortResult(clicks=clicks, n_evaluated=int(evaluated.sum()), n_to_fix=int(to_fix.sum()),
                          to_fix_per_class=to_fix_per_class, points_per_class=points_per_class,
                          things_split=things_split, gt_thing_instances=int(instance_ids.size),
                          to_fix_unlabelled=int((to_fix & ~labelled).sum()))
    if pred_is_ground is not None:
        ground = np.asarray(pred_is_ground, dtype=bool)
        if ground.shape != pred_segment.shape:
            raise ValueError(f"pred_is_ground must be aligned with pred_segment, got {ground.shape}")
        fix_labelled = to_fix & labelled
        result.to_fix_in_ground = int((fix_labelled & ground).sum())
        result.to_fix_in_objects = int((fix_labelled & ~ground).sum())
    return result


def _mean(values: np.ndarray, mask: np.ndarray) -> float:
    chosen = values[mask & np.isfinite(values)]
    return float(chosen.mean()) if chosen.size else math.nan


def _pct(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else round(100.0 * float(value), 4)


def evaluate_sequence(frame: np.ndarray, gt_label: np.ndarray, pred_segment: np.ndarray,
                      class_map: ClassMap | str | None = None, min_points: int = 50,
                      iou_threshold: float = 0.5, click_min_points: int = 50, split_min_share: float = 0.2,
                      pred_is_ground: np.ndarray | None = None) -> EvalResult:
    """Score a presegmentation against ground truth with the SALT/SAL zero-shot protocol.

    ``frame`` (frame index per point), ``gt_label`` (SemanticKITTI uint32: raw semantic id in
    the lower 16 bits, instance in the upper 16) and ``pred_segment`` (uint32 segment id,
    0 = unlabelled) are aligned per point over the whole sequence. See the module docstring
    for the formulas. ``click_min_points``, ``split_min_share`` and the optional per-point
    ``pred_is_ground`` (the point's predicted segment is a ground segment) are for the
    annotator-effort figures (:func:`annotator_effort`).
    """
    if isinstance(class_map, str) or class_map is None:
        class_map = get_class_map(class_map or "salt")
    frame = np.asarray(frame)
    gt_label = np.asarray(gt_label).astype(np.uint32, copy=False)
    pred_segment = np.asarray(pred_segment).astype(np.uint32, copy=False)
    if not (frame.shape == gt_label.shape == pred_segment.shape) or frame.ndim != 1:
        raise ValueError(f"frame, gt_label, pred_segment must be aligned 1-D arrays, got "
                         f"{frame.shape}, {gt_label.shape}, {pred_segment.shape}")
    n_classes = class_map.n_classes
    is_thing = class_map.is_thing
    raw_semantic = gt_label & SEMANTIC_MASK
    gt_class = class_map.map_raw(raw_semantic).astype(np.int64)
    gt_instance = (gt_label >> 16).astype(np.int64)

    segment_ids, oracle, segment_index = _oracle(pred_segment, gt_class, n_classes)
    pred_class = oracle[segment_index]
    frame_class = per_frame_oracle_point_classes(frame, pred_segment, gt_class, n_classes)
    evaluated = gt_class > 0
    n_evaluated = int(evaluated.sum())
    disagreement = float((frame_class != pred_class)[evaluated].sum()) / max(n_evaluated, 1)
    counts = panoptic_counts(frame, gt_class, gt_instance, pred_class, pred_segment, is_thing,
                             min_points=min_points, iou_threshold=iou_threshold)
    pq, rq, sq, defined = counts.quality()

    confusion = confusion_matrix(gt_class, pred_class, n_classes)
    iou = iou_from_confusion(confusion)
    gt_points = confusion.sum(axis=1)
    present = gt_points > 0
    present[0] = False
    in_pq = present & defined
    things, stuff = in_pq & is_thing, in_pq & ~is_thing

    pred_track = np.where(is_thing[pred_class], pred_segment.astype(np.int64), 0)
    assoc = association_quality(frame, gt_class, gt_instance, pred_track, is_thing,
                                min_points=min_points)
    effort = annotator_effort(pred_segment, gt_class, gt_instance, pred_class, is_thing,
                              click_min_points=click_min_points, split_min_share=split_min_share,
                              pred_is_ground=pred_is_ground, segment_index=segment_index,
                              n_segments=int(segment_ids.size))
    with np.errstate(invalid="ignore", divide="ignore"):
        to_fix_share = effort.to_fix_per_class / np.maximum(effort.points_per_class, 1)
    s_cls = _mean(iou, present)
    lstq = math.sqrt(assoc.s_assoc * s_cls) if math.isfinite(assoc.s_assoc) and math.isfinite(s_cls) else math.nan

    summary = {
        "PQ": _pct(_mean(pq, in_pq)), "RQ": _pct(_mean(rq, in_pq)), "SQ": _pct(_mean(sq, in_pq)),
        "PQ_th": _pct(_mean(pq, things)), "RQ_th": _pct(_mean(rq, things)),
        "SQ_th": _pct(_mean(sq, things)),
        "PQ_st": _pct(_mean(pq, stuff)), "RQ_st": _pct(_mean(rq, stuff)),
        "SQ_st": _pct(_mean(sq, stuff)),
        "mIoU": _pct(s_cls), "LSTQ": _pct(lstq), "S_assoc": _pct(assoc.s_assoc), "S_cls": _pct(s_cls),
        # annotator effort: clicks and things_split are counts, points_to_fix a percentage
        "clicks": effort.clicks, "points_to_fix": _pct(effort.to_fix_share), "things_split": effort.things_split,
    }
    per_class = []
    for c in range(1, n_classes):
        if not present[c] and counts.fp[c] == 0:
            continue
        per_class.append({
            "class": class_map.names[c], "index": c, "thing": bool(is_thing[c]),
            "present_in_gt": bool(present[c]),
            "PQ": _pct(pq[c]), "RQ": _pct(rq[c]), "SQ": _pct(sq[c]), "IoU": _pct(iou[c]),
            "TP": int(counts.tp[c]), "FP": int(counts.fp[c]), "FN": int(counts.fn[c]),
            "S_assoc": _pct(assoc.per_class[c]), "gt_tracks": int(assoc.tracks_per_class[c]),
            "gt_points": int(gt_points[c]),
            "to_fix_pct": _pct(to_fix_share[c]) if present[c] else None,
        })
    labelled = pred_segment > 0
    info = {
        "class_map": class_map.name,
        "frames": int(compact(frame)[0].size),
        "points": int(frame.shape[0]),
        "evaluated_points": int((gt_class > 0).sum()),
        "ignored_points": int((gt_class == 0).sum()),
        "unlabelled_pred_points": int((~labelled).sum()),
        "pred_segments": int((segment_ids > 0).sum()),
        "pred_thing_tracks": assoc.n_pred_tracks,
        "gt_thing_tracks": assoc.n_gt_tracks,
        "classes_in_mean": [class_map.names[c] for c in np.flatnonzero(in_pq)],
        "classes_present_in_gt": [class_map.names[c] for c in np.flatnonzero(present)],
        "unmapped_raw_ids": class_map.unmapped_raw_ids(raw_semantic),
        # share of evaluated points whose per-frame majority class differs from the sequence one
        "oracle_frame_disagreement_pct": round(100.0 * disagreement, 3),
        "min_points": int(min_points),
        "iou_threshold": float(iou_threshold),
        "click_min_points": int(click_min_points),
        "split_min_share": float(split_min_share),
        "points_to_fix": effort.n_to_fix,
        "points_to_fix_unlabelled_pct": _pct(effort.to_fix_unlabelled / effort.n_evaluated
                                             if effort.n_evaluated else math.nan),
        "gt_thing_instances": effort.gt_thing_instances,
        "things_split_pct": _pct(effort.split_share),
    }
    if effort.to_fix_in_ground is not None and effort.to_fix_in_objects is not None:
        denominator = effort.n_evaluated if effort.n_evaluated else math.nan
        info["points_to_fix_in_ground_pct"] = _pct(effort.to_fix_in_ground / denominator)
        info["points_to_fix_in_objects_pct"] = _pct(effort.to_fix_in_objects / denominator)
    notes = [
        ("Zero-shot protocol (SALT / SAL): semantic oracle (each predicted segment id takes the "
        "majority ground-truth class of its points over the whole sequence) and stuff merging "
        "(segments of a stuff class merged into one per class per frame)."),
        (f"Matching as in semantic-kitti-api: IoU > {iou_threshold:g} per frame and class, "
        f"segments under {min_points} points are not counted as FP/FN, class 0 (unlabeled) ignored."),
        (f"Means over the classes present in the ground truth, not over all classes of the map: mIoU over "
         f"{int(present.sum())}, PQ/RQ/SQ/PQ_th/PQ_st over the {int(in_pq.sum())} of them with a defined PQ "
         "(a class with no TP, FP or FN, i.e. only segments under the size limit, is left out)."),
        ("LSTQ = sqrt(S_cls * S_assoc) over the whole sequence (Aygun et al. 2021), predicted segment "
        "ids of thing classes as tracks; S_cls = mIoU."),
        (f"Annotator effort: clicks = segment ids with >= {click_min_points} points over the sequence (class-0 "
         "points included); points to fix = % of the evaluated points whose segment's oracle class is not "
         "theirs, unlabelled points included; things split = ground-truth thing instances over the sequence "
         f"with >= 2 predicted ids holding >= {100 * split_min_share:g} % of their points each."),
    ]
    if disagreement > 0.05:
        notes.append(f"{100 * disagreement:.1f} % of the evaluated points belong to segment ids whose majority "
                     "class differs between frames: the ids are not consistent over the sequence (ids reused "
                     "per frame?), which the whole-sequence oracle penalises.")
    if info["unmapped_raw_ids"]:
        notes.append(f"Raw ids not in the class map were ignored: {info['unmapped_raw_ids']}.")
    return EvalResult(summary=summary, per_class=per_class, info=info, notes=notes)


SUMMARY_COLUMNS = ("PQ", "RQ", "SQ", "PQ_th", "PQ_st", "mIoU", "LSTQ", "S_assoc", "S_cls")
CLASS_COLUMNS = ("PQ", "RQ", "SQ", "IoU", "S_assoc", "TP", "FP", "FN", "gt_points", "to_fix_pct")
#: column headers where they differ from the key
CLASS_HEADERS = {"to_fix_pct": "to fix %"}
#: annotator-effort figures: (header, "summary" or "info", key); counts except the percentages
EFFORT_COLUMNS = (
    ("clicks", "summary", "clicks"),
    ("to fix %", "summary", "points_to_fix"),
    ("in ground", "info", "points_to_fix_in_ground_pct"),
    ("in objects", "info", "points_to_fix_in_objects_pct"),
    ("unlabelled", "info", "points_to_fix_unlabelled_pct"),
    ("split", "summary", "things_split"),
    ("split %", "info", "things_split_pct"),
    ("instances", "info", "gt_thing_instances"),
)


def effort_cells(result: dict[str, Any]) -> list[tuple[str, Any]]:
    """(header, value) of the annotator-effort figures present in a result dict (old eval.json: none;
    the ground / objects split only where the caller knew which segments are ground)."""
    if "clicks" not in result["summary"]:
        return []
    return [(header, result[where].get(key)) for header, where, key in EFFORT_COLUMNS
            if key in result[where] or where == "summary"]


def _cell(value: Any, width: int) -> str:
    if value is None:
        return "-".rjust(width)
    if isinstance(value, float):
        return f"{value:.1f}".rjust(width)
    return str(value).rjust(width)


def format_result(result: dict[str, Any]) -> str:
    """Plain-text table of an :meth:`EvalResult.to_dict` (also used on a loaded eval.json)."""
    info, summary = result["info"], result["summary"]
    lines = [
        (f"frames {info['frames']}, points {info['points']:,} (evaluated {info['evaluated_points']:,}, "
        f"class 0 ignored {info['ignored_points']:,}), predicted segments {info['pred_segments']:,}, "
        f"unlabelled predicted points {info['unlabelled_pred_points']:,}"),
        "",
        " ".join(name.rjust(7) for name in SUMMARY_COLUMNS),
        " ".join(_cell(summary.get(name), 7) for name in SUMMARY_COLUMNS),
    ]
    effort = effort_cells(result)
    if effort:
        lines += ["", "annotator effort (to fix % / in ground / in objects / unlabelled: % of evaluated points)",
                  " ".join(header.rjust(10) for header, _ in effort),
                  " ".join(_cell(value, 10) for _, value in effort)]
    lines += [
        "",
        "class".ljust(16) + "type ".rjust(6) + "".join(CLASS_HEADERS.get(name, name).rjust(10)
                                                       for name in CLASS_COLUMNS),
    ]
    for row in result["per_class"]:
        kind = "thing" if row["thing"] else "stuff"
        if not row["present_in_gt"]:
            kind += "*"
        lines.append(row["class"].ljust(16) + kind.rjust(6)
                     + "".join(_cell(row.get(name), 10) for name in CLASS_COLUMNS))
    lines.append("")
    lines.extend(f"note: {note}" for note in result.get("notes", []))
    if any(not row["present_in_gt"] for row in result["per_class"]):
        lines.append("note: * = class not in the ground truth (only false positives); not in the means.")
    return "\n".join(lines)
