"""Superframes: object points of neighbouring frames, moved into the centre frame and
voxelised (SALT Sec. 3.2; pure core).

The superframe of frame i holds the object points of frames i - h .. i + h
(h = floor(sn / 2)), moved into the base frame of frame i with the odometry poses, in
voxels of ``voxel_size_m`` (max intensity and point count per voxel). It keeps, for every
member frame, the voxel of each of that frame's points, so labels found on voxels can be
carried back to every original point.

``SuperframeBuilder`` is the streaming form: the superframe of frame t is complete when
frame t + h has arrived; ``flush`` emits the tail with shorter windows. It buffers at most
sn frames of object points.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from salt_aggregation.keyframes import KeyframeConfig, KeyframeSelector
from salt_common.config import knob
from salt_common.wire import NO_VOXEL


@dataclass
class SuperframeConfig(KeyframeConfig):
    """The superframe stage's parameters: the keyframe rule's (``KeyframeConfig``: window_frames = sn,
    the superframe of i spans i +/- floor(sn / 2)) and the voxel size."""

    voxel_size_m: float = knob(0.2, "voxel edge, m", min_value=0.01, max_value=10.0)

    @property
    def half_window(self) -> int:
        return self.window_frames // 2


@dataclass
class Voxels:
    """Voxelised points: integer keys, centres, max intensity, counts, and point -> voxel."""

    keys: np.ndarray  # (V, 3) int64 voxel coordinates (floor(p / size))
    centres: np.ndarray  # (V, 3) float32, metres
    intensity: np.ndarray  # (V,) float32, max over the voxel's points
    count: np.ndarray  # (V,) uint32
    point_voxel: np.ndarray  # (N,) uint32 voxel index of each input point


def voxelise(xyz: np.ndarray, intensity: np.ndarray, voxel_size_m: float, transposed: bool = False) -> Voxels:
    """Voxel grid of points (N, 3), or (3, N) with ``transposed``, sorted by voxel key;
    vectorised (one sort of packed keys)."""
    xyz_t = np.asarray(xyz) if transposed else np.asarray(xyz).T
    n = xyz_t.shape[1]
    if n == 0:
        empty = np.zeros(0, dtype=np.uint32)
        return Voxels(np.zeros((0, 3), np.int64), np.zeros((0, 3), np.float32), np.zeros(0, np.float32),
                      empty, empty)
    # (3, N) layout: per-axis reductions over contiguous rows are ~10x faster than axis-0
    # reductions of an (N, 3) array
    # computed in the input's precision: float32 is exact enough within a superframe
    # (hundreds of metres), float64 input keeps kilometre-scale clouds exact
    xyz_t = np.ascontiguousarray(xyz_t, dtype=np.float64 if xyz_t.dtype == np.float64 else np.float32)
    scaled = xyz_t / xyz_t.dtype.type(voxel_size_m)
    np.floor(scaled, out=scaled)
    low = scaled.min(axis=1).astype(np.int64)  # float reductions: one pass over 4-byte values
    span = scaled.max(axis=1).astype(np.int64) - low
    cells = scaled.astype(np.int64)
    cells -= low[:, None]
    bits = [max(int(v).bit_length(), 1) for v in span]
    index_bits = max(int(n - 1).bit_length(), 1)
    cx, cy, cz = cells
    if sum(bits) + index_bits <= 63:
        # key and point index in one int64: a plain sort (much faster than argsort) gives both
        packed = cx << bits[1]
        packed |= cy
        packed <<= bits[2]
        packed |= cz
        packed <<= index_bits
        packed |= np.arange(n, dtype=np.int64)
        packed.sort()
        order = packed & ((1 << index_bits) - 1)
        sorted_key = packed
        sorted_key >>= index_bits
    elif sum(bits) <= 63:
        key = (((cx << bits[1]) | cy) << bits[2]) | cz
        order = np.argsort(key, kind="stable")
        sorted_key = key[order]
    else:  # a cloud kilometres across at a fine voxel size: lexicographic sort
        order = np.lexsort((cz, cy, cx))
        changed = np.any(np.diff(cells[:, order], axis=1) != 0, axis=0)
        sorted_key = np.concatenate([[0], np.cumsum(changed)])
    is_start = np.empty(n, dtype=bool)
    is_start[0] = True
    np.not_equal(sorted_key[1:], sorted_key[:-1], out=is_start[1:])
    starts = np.flatnonzero(is_start)
    point_voxel = np.empty(n, dtype=np.uint32)
    point_voxel[order] = np.cumsum(is_start, dtype=np.uint32) - 1
    values = np.asarray(intensity, dtype=np.float32)[order]
    if sum(bits) <= 63:  # decode the voxel keys from the sorted packed keys (no gather)
        voxel_key = sorted_key[starts]
        keys = np.empty((len(starts), 3), dtype=np.int64)
        keys[:, 2] = voxel_key & ((1 << bits[2]) - 1)
        voxel_key = voxel_key >> bits[2]
        keys[:, 1] = voxel_key & ((1 << bits[1]) - 1)
        keys[:, 0] = voxel_key >> bits[1]
        keys += low
    else:
        keys = (cells[:, order[starts]] + low[:, None]).T
    return Voxels(
        keys=keys,
        centres=((keys + 0.5) * voxel_size_m).astype(np.float32),
        intensity=np.maximum.reduceat(values, starts),
        count=np.diff(np.append(starts, n)).astype(np.uint32),
        point_voxel=point_voxel,
    )


@dataclass
class Superframe:
    frame_index: int
    is_keyframe: bool
    keyframe_index: int
    member_frames: list[int]
    voxel_size_m: float
    pose: np.ndarray  # 4x4, centre frame's base in odom
    voxels: Voxels
    # per member frame: uint32 voxel index of each point of that frame's cloud (cloud order),
    # NO_VOXEL for points that are not object points
    point_voxel: dict[int, np.ndarray]
    meta: Any = None  # whatever the caller pushed with the centre frame (e.g. a header)

    @property
    def centre_point_voxel(self) -> np.ndarray:
        return self.point_voxel[self.frame_index]


@dataclass
class _Frame:
    index: int
    pose: np.ndarray
    inverse_pose: np.ndarray
    object_index: np.ndarray  # indices of the object points in the frame's cloud
    xyz_t: np.ndarray  # (3, M) float32 object points, base frame (transposed for speed)
    intensity: np.ndarray  # (M,) float32
    n_points: int
    is_keyframe: bool
    keyframe_index: int
    meta: Any = None


@dataclass
class SuperframeBuilder:
    """Streaming superframes; frames must be pushed in increasing frame_index order."""

    config: SuperframeConfig = field(default_factory=SuperframeConfig)

    def __post_init__(self) -> None:
        self.config.validate()
        self._keyframes = KeyframeSelector(self.config)
        self._frames: dict[int, _Frame] = {}
        self._pending: deque[int] = deque()
        self._last_index: int | None = None

    @property
    def buffered_frames(self) -> int:
        return len(self._frames)

    def push(self, frame_index: int, pose: np.ndarray, xyz: np.ndarray, intensity: np.ndarray,
             is_object_mask: np.ndarray, meta: Any = None) -> list[Superframe]:
        """Add one frame (pose 4x4 base in odom; xyz (N, 3) base frame; intensity (N,);
        is_object_mask (N,) bool) and return the superframes completed by it."""
        frame_index = int(frame_index)
        if self._last_index is not None and frame_index <= self._last_index:
            raise ValueError(f"frame {frame_index} pushed after frame {self._last_index}: "
                             "frames must arrive in increasing order")
        self._last_index = frame_index
        pose = np.asarray(pose, dtype=np.float64)
        mask = np.asarray(is_object_mask, dtype=bool)
        if not (len(xyz) == len(intensity) == len(mask)):
            raise ValueError(f"frame {frame_index}: xyz, intensity and mask lengths differ "
                             f"({len(xyz)}, {len(intensity)}, {len(mask)})")
        object_index = np.flatnonzero(mask)
        is_key, key_index = self._keyframes.push(frame_index, pose)
        self._frames[frame_index] = _Frame(
            index=frame_index, pose=pose, inverse_pose=np.linalg.inv(pose), object_index=object_index,
            xyz_t=np.ascontiguousarray(np.asarray(xyz, dtype=np.float32)[object_index].T),
            intensity=np.asarray(intensity, dtype=np.float32)[object_index],
            n_points=len(mask), is_keyframe=is_key, keyframe_index=key_index, meta=meta)
        self._pending.append(frame_index)
        half = self.config.half_window
        out = []
        while self._pending and self._pending[0] + half <= frame_index:
            out.append(self._build(self._pending.popleft()))
        self._evict(self._pending[0] if self._pending else frame_index + 1)
        return out

    def flush(self) -> list[Superframe]:
        """End of stream: emit every pending superframe (windows cut at the end)."""
        out = [self._build(index) for index in self._pending]
        self._pending.clear()
        self._frames.clear()
        return out

    def _evict(self, next_centre: int) -> None:
        oldest_needed = next_centre - self.config.half_window
        for index in [i for i in self._frames if i < oldest_needed]:
            del self._frames[index]

    def _build(self, centre_index: int) -> Superframe:
        half = self.config.half_window
        members = [self._frames[i] for i in sorted(self._frames) if abs(i - centre_index) <= half]
        return superframe_of(self._frames[centre_index], members, self.config.voxel_size_m)


def superframe_of(centre: _Frame, members: list[_Frame], voxel_size_m: float) -> Superframe:
    """The superframe of ``centre`` from its window's frames (``members``, in frame order, centre included)."""
    moved, values, lengths = [], [], []
    for frame in members:
        relative = (centre.inverse_pose @ frame.pose).astype(np.float32)
        moved.append(relative[:3, :3] @ frame.xyz_t + relative[:3, 3:])
        values.append(frame.intensity)
        lengths.append(frame.xyz_t.shape[1])
    voxels = voxelise(np.concatenate(moved, axis=1), np.concatenate(values), voxel_size_m, transposed=True)
    point_voxel = {}
    for frame, part in zip(members, np.split(voxels.point_voxel, np.cumsum(lengths)[:-1]), strict=True):
        full = np.full(frame.n_points, NO_VOXEL, dtype=np.uint32)
        full[frame.object_index] = part
        point_voxel[frame.index] = full
    return Superframe(
        frame_index=centre.index, is_keyframe=centre.is_keyframe, keyframe_index=centre.keyframe_index,
        member_frames=[frame.index for frame in members], voxel_size_m=voxel_size_m, pose=centre.pose,
        voxels=voxels, point_voxel=point_voxel, meta=centre.meta)


def window_superframe(frames: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]], centre_index: int,
                      voxel_size_m: float) -> Superframe:
    """The superframe of ``centre_index`` from a window of object points only: (frame index, pose 4x4,
    xyz (N, 3) base frame, intensity (N,)) per frame, in frame order. For callers that build some
    superframes only (the live profile's heavy pass), not one per frame; a keyframe by construction."""
    members = []
    for index, pose, xyz, intensity in frames:
        pose = np.asarray(pose, dtype=np.float64)
        members.append(_Frame(index=int(index), pose=pose, inverse_pose=np.linalg.inv(pose),
                              object_index=np.arange(len(xyz)),
                              xyz_t=np.ascontiguousarray(np.asarray(xyz, dtype=np.float32).T),
                              intensity=np.asarray(intensity, dtype=np.float32), n_points=len(xyz),
                              is_keyframe=True, keyframe_index=int(centre_index)))
    centre = next(frame for frame in members if frame.index == centre_index)
    return superframe_of(centre, members, voxel_size_m)
