"""Consistent ids over time: 4D NMS (SALT Sec. 3.4, Eq. ter) and inter-frame smoothing (pure core).

The temporal equivalence ratio of two ids over their common lifespan

    Psi(id1, id2) = sum_{f in F1 u F2} EQ(Mask_id1^f, Mask_id2^f) / (min(F1max, F2max) - max(F1min, F2min) + 1)

where EQ is the 3D NMS merging condition at frame f (``superframe_fusion.nms_3d``'s pairs; the paper writes
the span without the +1; counting frames inclusively keeps Psi in [0, 1] and defined for a one-frame
overlap). Pairs with Psi > 0.7 are merged for the whole sequence; merges are transitive (union-find: a~b and
b~c put a, b, c under one id, not whichever merge came last). Then *inter-frame smoothing*: a segment whose
id is new in frame t inherits the id of an unmatched segment of frame t-1 whose box centre is < 2 m away and
whose box has a per-axis size ratio > 0.8 (boxes in the odometry frame).

``TemporalFusion`` is the streaming form: superframes go in in frame order, the final labels of frame t
come out once frame t + window has arrived (bounded latency); statistics of ids not seen for a window
are dropped, so memory stays flat on long runs.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from salt_segmentation.superframe_fusion import Boxes, FrameSegmentation, FusionConfig, label_boxes
from salt_segmentation.voxel_graph import pack_keys, voxel_keys

__all__ = [
    "FinalFrame",
    "TemporalFusion",
    "UnionFind",
    "matched_by_overlap",
    "matched_by_smoothing",
    "psi",
]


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
