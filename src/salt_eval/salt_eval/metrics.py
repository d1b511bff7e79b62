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

6. **Annotator effort** (:func:`salt_eval.effort.annotator_effort`; how much work the presegmentation leaves):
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

This module runs the protocol (:func:`evaluate_sequence`); its parts live in
:mod:`salt_eval.semantic` (1, 4), :mod:`salt_eval.panoptic` (2, 3), :mod:`salt_eval.association` (5),
:mod:`salt_eval.effort` (6), the key counting in :mod:`salt_eval.counting` and the result type and
its table in :mod:`salt_eval.result`.
"""

from __future__ import annotations

import math

import numpy as np

from salt_eval.association import association_quality
from salt_eval.classes import ClassMap, get_class_map
from salt_eval.counting import compact
from salt_eval.effort import annotator_effort
from salt_eval.panoptic import panoptic_counts
from salt_eval.result import EvalResult
from salt_eval.semantic import confusion_matrix, iou_from_confusion, per_frame_oracle_point_classes, segment_oracle

__all__ = ["SEMANTIC_MASK", "evaluate_sequence"]

SEMANTIC_MASK = 0xFFFF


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

    segment_ids, oracle, segment_index = segment_oracle(pred_segment, gt_class, n_classes)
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
