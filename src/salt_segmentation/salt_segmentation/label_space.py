"""One id space for ground clusters and objects, and the final per-point labels of a frame (pure core).

SALT labels ground and objects separately (Sec. 3.4: ``Y_ground`` from fuzzy c-means on a BEV grid,
``Y_object`` from the pseudo-camera masks) and the annotator receives one segment id per point. The two
id sets share one space so they never collide:

* ``0``                      unlabelled (only before ``frame_point_labels`` has filled every point),
* ``1 .. object_id_base - 3`` ground clusters (the ground clusterer's ids 1..clusters),
* ``object_id_base - 2``     the ceiling (indoor), one stuff segment,
* ``object_id_base - 1``     ground points no cluster covers (fallback),
* ``object_id_base``         object points no segment covers (fallback),
* ``object_id_base + 1 ..``  object ids, allocated sequence-wide by ``IdAllocator`` (one per prompt).

The fallbacks are reserved ids, so a fallback never merges points into a real segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from salt_common.wire import (  # the id space is a wire contract: defined in salt_msgs/PointLabels
    FIRST_OBJECT_ID,
    NO_VOXEL,
    OBJECT_ID_BASE,
)
from salt_common.wire import MAX_SEGMENT_ID as MAX_ID

UNLABELLED = np.uint32(0)


class IdAllocator:
    """Sequence-wide object ids: every call returns ids never returned before (monotone counter)."""

    def __init__(self, first_id: int = FIRST_OBJECT_ID):
        if not 1 <= first_id <= MAX_ID:
            raise ValueError(f"first_id={first_id!r}: must be in [1, {MAX_ID}]")
        self.first_id = int(first_id)
        self._next = int(first_id)

    @property
    def next_id(self) -> int:
        return self._next

    @property
    def allocated(self) -> int:
        return self._next - self.first_id

    def allocate(self, count: int) -> np.ndarray:
        """``count`` fresh ids (uint32, increasing)."""
        count = int(count)
        if count < 0:
            raise ValueError(f"count={count}: must be >= 0")
        if self._next + count - 1 > MAX_ID:
            raise OverflowError(f"object id space exhausted ({self.allocated} ids allocated)")
        ids = np.arange(self._next, self._next + count, dtype=np.uint32)
        self._next += count
        return ids

    def allocate_one(self) -> int:
        return int(self.allocate(1)[0])


@dataclass(frozen=True)
class LabelSpace:
    """Where ground ids end and object ids begin."""

    object_id_base: int = OBJECT_ID_BASE

    def validate_ground(self, ground_ids: np.ndarray) -> np.ndarray:
        """Ground ids (0 = none; clusters, or the reserved ceiling / unclustered ids) as uint32; raises when
        one would collide with object ids."""
        ids = np.asarray(ground_ids)
        if ids.size and (int(ids.max()) >= self.object_id_base or int(ids.min()) < 0):
            raise ValueError(f"ground ids must be in [0, {self.object_id_base - 1}] "
                             f"(got {int(ids.min())}..{int(ids.max())}); raise object_id_base")
        return ids.astype(np.uint32, copy=False)

    def is_object(self, labels: np.ndarray) -> np.ndarray:
        return np.asarray(labels) >= self.object_id_base

    def is_ground(self, labels: np.ndarray) -> np.ndarray:
        labels = np.asarray(labels)
        return (labels > 0) & (labels < self.object_id_base)

    @property
    def ceiling_id(self) -> int:
        return self.object_id_base - 2

    @property
    def unclustered_ground_id(self) -> int:
        return self.object_id_base - 1

    @property
    def unsegmented_object_id(self) -> int:
        return self.object_id_base

    def allocator(self) -> IdAllocator:
        return IdAllocator(self.object_id_base + 1)


def fill_from_nearest(xyz: np.ndarray, labels: np.ndarray, subset: np.ndarray | None = None) -> np.ndarray:
    """Labels where every 0 takes the label of the nearest labelled point; with ``subset`` (bool mask)
    only within the subset (both the points filled and the points they copy from).

    Returns a copy; unchanged where no labelled point is available."""
    labels = np.array(labels, dtype=np.uint32, copy=True)
    inside = np.ones(labels.shape, dtype=bool) if subset is None else np.asarray(subset, dtype=bool)
    todo = (labels == 0) & inside
    known = (labels != 0) & inside
    if not todo.any() or not known.any():
        return labels
    xyz = np.asarray(xyz, dtype=np.float64)
    finite = np.isfinite(xyz).all(axis=1)
    source = np.flatnonzero(known & finite)
    target = np.flatnonzero(todo & finite)
    if source.size == 0 or target.size == 0:
        return labels
    _, nearest = cKDTree(xyz[source]).query(xyz[target], k=1)
    labels[target] = labels[source[nearest]]
    return labels


def fill_frame_voxels(point_voxel: np.ndarray, voxel_labels: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Voxel labels where each unlabelled voxel that a point of the frame falls in takes the label of
    the nearest labelled voxel of the frame (voxel centres stand in for the points: within half a voxel,
    and one voxel holds many points, so the search runs over far fewer items). For a node that has the
    superframe's voxels but not the points' coordinates."""
    point_voxel = np.asarray(point_voxel, dtype=np.uint32)
    voxel_labels = np.asarray(voxel_labels, dtype=np.uint32)
    if len(centres) != len(voxel_labels):
        return voxel_labels  # inconsistent input: frame_point_labels reports it
    inside = point_voxel[point_voxel != NO_VOXEL]
    used = np.zeros(len(voxel_labels), dtype=bool)
    used[inside[inside < len(voxel_labels)]] = True
    return fill_from_nearest(centres, voxel_labels, used)


def frame_point_labels(point_voxel: np.ndarray, voxel_labels: np.ndarray, ground_labels: np.ndarray,
                       xyz: np.ndarray | None = None, *, space: LabelSpace | None = None,
                       fallback_ground_id: int | None = None, fallback_object_id: int | None = None) -> np.ndarray:
    """Final segment id of every point of one frame's merged cloud.

    ``point_voxel`` (N,) uint32: the superframe's voxel of each of the centre frame's points, ``NO_VOXEL``
    for ground points; ``voxel_labels`` (V,) uint32 object ids per superframe voxel (0 = unlabelled);
    ``ground_labels`` (N,) ground cluster ids (only read where ``point_voxel`` is ``NO_VOXEL``; 0 = none).

    Every point gets a non-zero label: unlabelled points take the label of the nearest labelled point of
    their own kind (object / ground) when ``xyz`` is given (pass it: without it every such point falls
    back), then of any kind; whatever is left (no xyz, or nothing labelled in the frame) gets
    ``fallback_object_id`` / ``fallback_ground_id`` (default: the space's reserved fallback ids).
    """
    space = space or LabelSpace()
    point_voxel = np.asarray(point_voxel, dtype=np.uint32)
    voxel_labels = np.asarray(voxel_labels, dtype=np.uint32)
    ground = space.validate_ground(ground_labels)
    if ground.shape != point_voxel.shape:
        raise ValueError(f"ground_labels has {ground.size} entries, point_voxel {point_voxel.size}")
    is_object = point_voxel != NO_VOXEL
    if is_object.any() and int(point_voxel[is_object].max()) >= len(voxel_labels):
        raise ValueError(f"point_voxel refers to voxel {int(point_voxel[is_object].max())} "
                         f"but only {len(voxel_labels)} voxel labels were given")
    labels = np.where(is_object, voxel_labels[np.where(is_object, point_voxel, 0)] if len(voxel_labels)
                      else np.uint32(0), ground).astype(np.uint32)
    if xyz is not None and (labels == 0).any():
        labels = fill_from_nearest(xyz, fill_from_nearest(xyz, labels, is_object), ~is_object)
        labels = fill_from_nearest(xyz, labels)
    left = labels == 0
    if left.any():
        object_fallback = space.unsegmented_object_id if fallback_object_id is None else fallback_object_id
        ground_fallback = space.unclustered_ground_id if fallback_ground_id is None else fallback_ground_id
        labels[left & is_object] = object_fallback
        labels[left & ~is_object] = ground_fallback
    return labels
