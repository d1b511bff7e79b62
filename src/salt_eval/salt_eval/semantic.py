"""Semantic oracle and per-point class IoU (protocol items 1 and 4 of :mod:`salt_eval.metrics`)."""

from __future__ import annotations

import numpy as np

from salt_eval.counting import as_int64, compact, pair_counts

__all__ = ["confusion_matrix", "iou_from_confusion", "oracle_point_classes", "per_frame_oracle_point_classes",
           "segment_oracle", "semantic_oracle"]


def semantic_oracle(pred_segment: np.ndarray, gt_class: np.ndarray,
                    n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """Majority ground-truth class of every predicted segment id over all given points.

    Returns ``(segment_ids, oracle_class)`` for the sorted non-zero ids; a segment whose
    points are all of class 0 gets class 0. Ties go to the lower class index. Vectorised:
    one count over the key ``segment_index * n_classes + class``.
    """
    segment_ids, oracle, _ = segment_oracle(np.asarray(pred_segment), as_int64(gt_class), n_classes)
    keep = segment_ids > 0
    return segment_ids[keep], oracle[keep]


def segment_oracle(pred_segment: np.ndarray, gt_class: np.ndarray,
            n_classes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(all ids incl. 0, oracle class per id, index of each point's id)."""
    segment_ids, segment_index = compact(pred_segment)
    oracle = np.zeros(segment_ids.shape[0], dtype=np.int64)
    voting = (gt_class > 0) & (as_int64(pred_segment) > 0)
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
    _, oracle, segment_index = segment_oracle(np.asarray(pred_segment), as_int64(gt_class), n_classes)
    return oracle[segment_index]


def per_frame_oracle_point_classes(frame: np.ndarray, pred_segment: np.ndarray, gt_class: np.ndarray,
                                   n_classes: int) -> np.ndarray:
    """Like :func:`oracle_point_classes` but voting per (frame, segment id): a diagnostic, not the
    protocol. Where it disagrees with the sequence oracle, ids name different things in
    different frames (ids not kept consistent over the sequence)."""
    pred_segment = as_int64(pred_segment)
    _, frame_index = compact(frame)
    segment_ids, segment_index = compact(pred_segment)
    # key 0 stays 0 only for unlabelled points, so the oracle's "id 0 = class 0" rule holds
    key = np.where(pred_segment > 0, frame_index * segment_ids.size + segment_index + 1, 0)
    _, oracle, key_index = segment_oracle(key, as_int64(gt_class), n_classes)
    return oracle[key_index]


def confusion_matrix(gt_class: np.ndarray, pred_class: np.ndarray, n_classes: int) -> np.ndarray:
    """(n_classes, n_classes) point counts, rows = ground truth, columns = prediction."""
    keys = as_int64(gt_class) * n_classes + as_int64(pred_class)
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
