"""Panoptic matching and quality, PQ / RQ / SQ per class (protocol items 2 and 3 of
:mod:`salt_eval.metrics`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from salt_eval.counting import as_int64, compact, pair_counts

__all__ = ["PanopticCounts", "panoptic_counts"]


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
    gt_class = as_int64(gt_class)
    keep = gt_class > 0
    zeros = np.zeros(n_classes, dtype=np.int64)
    if not keep.any():
        return PanopticCounts(zeros, zeros.copy(), zeros.copy(), np.zeros(n_classes))
    _, frame_index = compact(as_int64(frame)[keep])
    gc = gt_class[keep]
    pc = as_int64(pred_class)[keep]

    # Ground-truth segment = (frame, class, instance or 0 for stuff), compacted in two steps.
    gi = np.where(is_thing[gc], as_int64(gt_instance)[keep] & 0xFFFF, 0)
    gt_track_codes, gt_track = compact(gc << 16 | gi)
    gt_keys, gt_index = compact(frame_index * gt_track_codes.size + gt_track)
    gt_area = np.bincount(gt_index, minlength=gt_keys.size)
    gt_seg_class = gt_track_codes[gt_keys % gt_track_codes.size] >> 16

    # Predicted segment = (frame, instance) for thing classes, (frame, class) for stuff.
    in_pred = pc > 0
    instance_ids, instance_index = compact(as_int64(pred_instance)[keep][in_pred])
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
