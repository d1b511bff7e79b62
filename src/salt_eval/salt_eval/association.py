"""Association score S_assoc of LSTQ (protocol item 5 of :mod:`salt_eval.metrics`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from salt_eval.counting import as_int64, compact, pair_counts

__all__ = ["AssociationResult", "association_quality"]


@dataclass
class AssociationResult:
    """S_assoc of Aygun et al. 2021 over the whole sequence, overall and per class."""

    s_assoc: float  # NaN when there is no ground-truth track
    n_gt_tracks: int
    n_pred_tracks: int
    per_class: np.ndarray  # mean association quality of the tracks of each class (NaN if none)
    tracks_per_class: np.ndarray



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
    gt_class = as_int64(gt_class)
    gt_instance = as_int64(gt_instance) & 0xFFFF
    pred_track = as_int64(pred_track)
    per_class = np.full(n_classes, np.nan)
    tracks_per_class = np.zeros(n_classes, dtype=np.int64)

    # Only points on a GT track or a predicted track can contribute.
    on_gt = is_thing[gt_class] & (gt_instance > 0) & (gt_class > 0)
    relevant = (gt_class > 0) & (on_gt | (pred_track > 0))
    on_gt = on_gt[relevant]
    gt_code = np.where(on_gt, gt_class[relevant] << 16 | gt_instance[relevant], 0)
    pred_code = pred_track[relevant]
    _, frame_index = compact(as_int64(frame)[relevant])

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
