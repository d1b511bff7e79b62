"""Labels for every frame between heavy passes: a world-frame voxel memory of object ids (pure core).

The live profile (``salt label --profile live``) runs the paper's heavy chain (superframe, pseudo-camera
renders, promptable segmentation, 4D NMS) on some frames only; every frame is labelled at once from
what the heavy passes and the earlier frames left in a world-frame voxel map:

1. each object point's voxel (world frame) is looked up: a known voxel gives its id;
2. the frame's unknown voxels form 26-connected components; a component touching known voxels (of
   this frame or remembered) takes the id most of its touching voxels hold: the object grew into view,
   or moved on by less than a voxel's reach since the last frame (so a moving thing is followed from
   frame to frame by overlap); any other component gets a provisional id of its own when it has at
   least ``provisional_min_voxels`` voxels (else the unsegmented-object id, and it stays unknown);
3. the frame's voxels are written back with their ids and the frame they were seen in; voxels unseen
   for ``forget_after_frames`` frames are forgotten (a moved car's old place; memory stays bounded);
4. a heavy pass's voxel labels replace the map's where they fall. Its ids are its own (the heavy
   chain's 4D NMS keeps them over time) and are aliased to output ids: a heavy segment whose voxels the
   map holds mostly under one id keeps that id (the provisional segment becomes the final one without
   an id switch); a heavy id met before keeps its alias; any other gets a fresh output id.

The map owns the output id space (``allocate``): provisional and aliased ids never collide.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from salt_common.config import check_knobs, knob
from salt_segmentation.voxel_graph import first_per_group, half_offsets, label_components, pack_keys, pack_offset

__all__ = ["LiveMapConfig", "LiveObjectMap"]

_NEIGHBOUR_DELTAS = np.array([pack_offset(o) for o in half_offsets(1)], dtype=np.int64)
_NEIGHBOUR_DELTAS = np.concatenate([_NEIGHBOUR_DELTAS, -_NEIGHBOUR_DELTAS])  # all 26 neighbours


@dataclass
class LiveMapConfig:
    """The world voxel map of the live profile (ROS: ``segmentation.live.<name>``)."""

    voxel_size_m: float = knob(0.2, "edge of the map's world-frame voxels, m", min_value=0.02, max_value=2.0)
    forget_after_frames: int = knob(50, "a voxel unseen for this many frames is forgotten (a moved thing's "
                                    "old place; bounds the memory)", min_value=1, max_value=100000)
    provisional_min_voxels: int = knob(3, "an unknown component that touches no known voxel gets a "
                                       "provisional id from this many voxels", min_value=1)
    adopt_share: float = knob(0.5, "a heavy segment keeps the map's id that holds at least this share of "
                              "its known voxels", min_value=0.0, max_value=1.0)

    def validate(self) -> None:
        check_knobs(self)


class LiveObjectMap:
    """World voxel -> object id, updated per frame (``label_points``) and per heavy pass (``apply_heavy``)."""

    def __init__(self, config: LiveMapConfig | None = None,
                 allocate: Callable[[int], np.ndarray] | None = None, unsegmented_id: int = 0) -> None:
        self.config = config or LiveMapConfig()
        self.config.validate()
        self._allocate = allocate or _counter(1)
        self.unsegmented_id = np.uint32(unsegmented_id)
        self._keys = np.zeros(0, np.int64)  # sorted packed voxel keys
        self._ids = np.zeros(0, np.uint32)
        self._seen = np.zeros(0, np.int64)  # frame each voxel was last seen in
        self._alias: dict[int, int] = {}  # heavy id -> output id
        self.stats = {"provisional": 0, "adopted": 0, "aliased_fresh": 0, "forgotten": 0}

    def __len__(self) -> int:
        return int(self._keys.size)

    # ---- the map -----------------------------------------------------------------------------
    def _keys_of(self, world_xyz: np.ndarray) -> np.ndarray:
        voxels = np.floor(np.asarray(world_xyz, dtype=np.float64) / self.config.voxel_size_m).astype(np.int64)
        return pack_keys(voxels.reshape(-1, 3))

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """Id of each packed key (0 where the map does not know the voxel)."""
        if self._keys.size == 0:
            return np.zeros(len(keys), np.uint32)
        at = np.minimum(np.searchsorted(self._keys, keys), self._keys.size - 1)
        return np.where(self._keys[at] == keys, self._ids[at], np.uint32(0)).astype(np.uint32)

    def _write(self, keys: np.ndarray, ids: np.ndarray, frame_index: int) -> None:
        """Set the ids of sorted unique ``keys`` (new voxels inserted, known ones overwritten)."""
        if keys.size == 0:
            return
        known = np.zeros(keys.size, bool)
        at = np.zeros(keys.size, np.int64)
        if self._keys.size:
            at = np.minimum(np.searchsorted(self._keys, keys), self._keys.size - 1)
            known = self._keys[at] == keys
        self._ids[at[known]] = ids[known]
        self._seen[at[known]] = frame_index
        new = ~known
        if new.any():  # keys are sorted and unique: one linear merge, no sort of the whole map
            at_new = np.searchsorted(self._keys, keys[new])
            self._keys = np.insert(self._keys, at_new, keys[new])
            self._ids = np.insert(self._ids, at_new, ids[new])
            self._seen = np.insert(self._seen, at_new, frame_index)

    def _forget(self, frame_index: int) -> None:
        keep = self._seen > frame_index - self.config.forget_after_frames
        if not keep.all():
            self.stats["forgotten"] += int((~keep).sum())
            self._keys, self._ids, self._seen = self._keys[keep], self._ids[keep], self._seen[keep]

    # ---- every frame -------------------------------------------------------------------------
    def label_points(self, frame_index: int, world_xyz: np.ndarray) -> np.ndarray:
        """Object id of each point (uint32; the unsegmented id for points of tiny unknown components)."""
        world_xyz = np.asarray(world_xyz, dtype=np.float64).reshape(-1, 3)
        if len(world_xyz) == 0:
            return np.zeros(0, np.uint32)
        packed = self._keys_of(world_xyz)
        keys, first, inverse = np.unique(packed, return_index=True, return_inverse=True)
        ids = self.lookup(keys)
        unknown = np.flatnonzero(ids == 0)
        if unknown.size:
            voxels = np.floor(world_xyz[first[unknown]] / self.config.voxel_size_m).astype(np.int64)
            ids[unknown] = self._label_unknown(keys[unknown], voxels)
        labelled = ids != self.unsegmented_id
        self._write(keys[labelled], ids[labelled], frame_index)
        if frame_index % 10 == 0:  # forgetting sorts nothing: a pass every tenth frame is enough
            self._forget(frame_index)
        return ids[inverse.reshape(-1)]

    def _label_unknown(self, keys: np.ndarray, voxels: np.ndarray) -> np.ndarray:
        """Ids of a frame's unknown voxels (step 2 of the module docstring)."""
        component = label_components(voxels, np.zeros(len(keys), np.int64), half_offsets(1))
        n_components = int(component.max()) + 1
        neighbour_ids = self.lookup((keys[:, None] + _NEIGHBOUR_DELTAS[None, :]).reshape(-1))
        neighbour_component = np.repeat(component, _NEIGHBOUR_DELTAS.size)
        touching = neighbour_ids != 0
        out = np.zeros(n_components, np.uint32)
        if touching.any():
            pair, votes = np.unique((neighbour_component[touching].astype(np.int64) << 32)
                                    | neighbour_ids[touching].astype(np.int64), return_counts=True)
            owner = pair >> 32
            best = first_per_group(owner, -votes)
            out[owner[best]] = (pair[best] & 0xFFFFFFFF).astype(np.uint32)
        size = np.bincount(component, minlength=n_components)
        fresh = np.flatnonzero((out == 0) & (size >= self.config.provisional_min_voxels))
        out[fresh] = np.asarray(self._allocate(fresh.size), dtype=np.uint32)
        self.stats["provisional"] += int(fresh.size)
        out[out == 0] = self.unsegmented_id
        return out[component]

    # ---- a heavy pass --------------------------------------------------------------------------
    def apply_heavy(self, frame_index: int, world_centres: np.ndarray, voxel_ids: np.ndarray) -> None:
        """Write a heavy pass's voxel labels (world voxel centres, heavy ids; 0 and the unsegmented id
        are left out) into the map under their output ids (step 4 of the module docstring)."""
        voxel_ids = np.asarray(voxel_ids, dtype=np.uint32).reshape(-1)
        valid = (voxel_ids != 0) & (voxel_ids != self.unsegmented_id)
        if not valid.any():
            return
        packed = self._keys_of(np.asarray(world_centres, dtype=np.float64).reshape(-1, 3)[valid])
        keys, first = np.unique(packed, return_index=True)
        self._write(keys, self._aliases(voxel_ids[valid][first], self.lookup(keys)), frame_index)

    def _aliases(self, heavy: np.ndarray, mapped: np.ndarray) -> np.ndarray:
        """Output id of each voxel from its heavy id and the id the map holds for it (0: unknown)."""
        segments, segment = np.unique(heavy, return_inverse=True)
        out = np.zeros(segments.size, np.uint32)
        for i, heavy_id in enumerate(segments.tolist()):
            if heavy_id in self._alias:
                out[i] = self._alias[heavy_id]
        # an output id goes to one segment of this pass: to the heavy id that already holds it (present
        # here), else to the new segment that votes for it most; ids of earlier passes' segments absent now
        # are free to be taken over (the same object under the next window's fresh heavy id)
        taken = set(out[out != 0].tolist())
        new = np.flatnonzero(out == 0)
        known = mapped != 0
        if new.size and known.any():
            # votes of each new heavy segment for the map ids its voxels hold; biggest votes first
            pair, votes = np.unique((segment[known].astype(np.int64) << 32) | mapped[known].astype(np.int64),
                                    return_counts=True)
            owner, candidate = pair >> 32, (pair & 0xFFFFFFFF).astype(np.uint32)
            known_count = np.bincount(segment[known], minlength=segments.size)
            is_new = np.isin(owner, new)
            for e in np.argsort(-votes, kind="stable").tolist():
                i, id_ = int(owner[e]), int(candidate[e])
                if (not is_new[e] or out[i] != 0 or id_ in taken
                        or votes[e] < self.config.adopt_share * known_count[i]):
                    continue
                out[i] = id_
                taken.add(id_)
                self.stats["adopted"] += 1
        fresh = np.flatnonzero(out == 0)
        out[fresh] = np.asarray(self._allocate(fresh.size), dtype=np.uint32)
        self.stats["aliased_fresh"] += int(fresh.size)
        for i in new.tolist():
            self._alias[int(segments[i])] = int(out[i])
        return out[segment]


def _counter(first: int) -> Callable[[int], np.ndarray]:
    state = {"next": first}

    def allocate(count: int) -> np.ndarray:
        ids = np.arange(state["next"], state["next"] + count, dtype=np.uint32)
        state["next"] += count
        return ids

    return allocate
