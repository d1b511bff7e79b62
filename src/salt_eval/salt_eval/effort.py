"""Annotator effort: clicks, points to fix, split things (protocol item 6 of :mod:`salt_eval.metrics`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from salt_eval.counting import as_int64, compact, pair_counts

__all__ = ["EffortResult", "annotator_effort"]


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
    """Clicks, points to fix and split thing instances (:mod:`salt_eval.metrics`, item 6).

    ``gt_class`` is the dense class after the class map (0 = ignored), ``pred_class`` the per-point
    oracle class (0 where the id is 0). ``segment_index`` / ``n_segments`` (index of every point's
    id in the sorted ids, number of ids) may be passed when already computed. ``pred_is_ground``
    (per point: its predicted segment is a ground segment) splits the points to fix into ground
    segments, object segments and unlabelled points (id 0, whatever ``pred_is_ground`` says there).
    """
    pred_segment = as_int64(pred_segment)
    gt_class = as_int64(gt_class)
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
    to_fix = evaluated & (as_int64(pred_class) != gt_class)
    points_per_class = np.bincount(gt_class[evaluated], minlength=n_classes)
    to_fix_per_class = np.bincount(gt_class[to_fix], minlength=n_classes)

    # Split things: (class, instance) over the sequence, parts = ids > 0 with >= split_min_share.
    on_instance = evaluated & is_thing[gt_class] & (as_int64(gt_instance) > 0)
    instance_ids, instance_index = compact(gt_class[on_instance] << 16 | (as_int64(gt_instance)[on_instance] & 0xFFFF))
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
