"""The live profile's ground: the split (Patchwork++) and the ground ids of every frame, in a process of
their own beside the odometry (the second core), or inline.

Per frame the split starts on the merged cloud as soon as it is merged (``begin``: before the registration
and the deskew; Patchwork++ takes the scan as the sensor swept it), so it runs while the odometry registers
the frame; ``split`` gives it back; ``ids`` the ground ids once the pose is known (the region segmentation
every n-th frame, in between a lookup in the region map: ``LiveGround``). Patchwork++ and the region pass
hold the GIL: a thread would not overlap them with the odometry, a process does. Both ends compute the same
numbers from the same arrays, so ``GroundProcess`` and ``InlineGround`` give the same labels bit for bit.

The arrays cross in shared memory (one block each way, grown when a frame is larger), the requests and
replies are small pickles on a pipe. A lost process (it died, or did not answer within its deadline) is
said once; the frame and the rest go on inline, the region map restarted.
"""

from __future__ import annotations

import contextlib
import signal
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from salt_bringup.worker_process import spawn_worker
from salt_common.pointcloud import xyz_of
from salt_common.wire import POINT_GROUND
from salt_ground.ground_cluster import transform_points
from salt_ground.ground_regions import GroundRegions
from salt_ground.ground_split import GroundSplitConfig
from salt_ground.ground_stages import GroundClusterStage, GroundSplitStage, segment_labels

__all__ = ["FrameGround", "GroundProcess", "GroundProcessLost", "GroundSetup", "InlineGround", "LiveGround",
           "world_of"]


class LiveGround:
    """Ground ids of every frame: the region segmentation on every n-th frame, a lookup in between."""

    max_grid_cells = 1 << 22  # the lookup's dense grid of the frame's cells (a wider frame: a sort)

    def __init__(self, stage: GroundClusterStage, every: int, unclustered_id: int) -> None:
        self.stage, self.every, self.unclustered_id = stage, every, np.uint32(unclustered_id)
        self.regions = stage.clusterer if isinstance(stage.clusterer, GroundRegions) else None
        self._has_cells = False  # the region map holds a cell (from then on it always does)

    def push(self, frame_index: int, points: np.ndarray, ground: np.ndarray, pose: np.ndarray,
             world: np.ndarray) -> np.ndarray:
        """Segment ids of one split cloud (``world``: its points in the odometry frame)."""
        if self.regions is not None and not self._has_cells:
            self._has_cells = self.regions.n_cells > 0
        if self.regions is None or frame_index % self.every == 0 or not self._has_cells:
            return self.stage.push(points, ground, pose)
        ids = self.lookup(world[ground == POINT_GROUND])
        ids[ids == 0] = self.unclustered_id
        return segment_labels(ground, ids)

    def lookup(self, world: np.ndarray) -> np.ndarray:
        """Region ids of ground points (world frame) from the region map; a cell the map has not seen yet
        takes the id of the nearest known cell of this frame (cells by their first point); 0 where the frame
        knows none.

        The frame's cells come from a dense grid over its extent (no sort of the points), the map is asked
        once per cell, the nearest known cell once per unknown cell."""
        if len(world) == 0:
            return np.zeros(0, np.uint32)
        size = self.regions.config.cell_size_m
        i, j = (np.floor(world[:, axis] / size).astype(np.int64) for axis in (0, 1))  # contiguous: fast min/max
        i -= i.min()
        j -= j.min()
        rows, width = int(i.max()) + 1, int(j.max()) + 1
        if rows * width > self.max_grid_cells:  # a frame wider than ~400 m: cells by a sort
            _, first, point_cell = np.unique((i << 32) + j, return_index=True, return_inverse=True)
            point_cell = point_cell.reshape(-1)
        else:
            key = i * width + j
            grid = np.full(rows * width, -1, np.int32)
            grid[key[::-1]] = np.arange(len(key) - 1, -1, -1, dtype=np.int32)  # the last write wins: first point
            cells = np.flatnonzero(grid >= 0)
            first = grid[cells]  # the first point of each cell, cells in key order
            grid[cells] = np.arange(len(cells), dtype=np.int32)
            point_cell = grid[key]
        cell_ids = self.regions.ids_of(world[first])
        known = cell_ids != 0
        if not known.all() and known.any():
            tree = cKDTree(world[first[known], :2], balanced_tree=False, compact_nodes=False)  # built per frame
            _, nearest = tree.query(world[first[~known], :2], k=1)
            cell_ids[~known] = cell_ids[known][nearest]
        return cell_ids[point_cell]


@dataclass
class GroundSetup:
    """What either end builds its ground stages from (picklable: it crosses to the process)."""

    split: GroundSplitConfig
    cluster_method: str
    cluster_values: dict[str, Any]
    every_frames: int  # the region segmentation on every n-th frame
    unclustered_id: int


def world_of(points: np.ndarray, pose: np.ndarray, xyz: np.ndarray | None = None) -> np.ndarray:
    """The points' coordinates in the odometry frame, float64 (what the live map and the ground ids read);
    ``xyz``: their (N, 3) float32 coordinates when the caller has them."""
    return transform_points(pose, np.ascontiguousarray(xyz_of(points) if xyz is None else xyz, dtype=np.float64))


class InlineGround:
    """The ground split and ids in this process (``live.ground_process: false``, and after a lost process)."""

    def __init__(self, setup: GroundSetup) -> None:
        self.split_stage = GroundSplitStage(setup.split)
        self.ground = LiveGround(GroundClusterStage(setup.cluster_method, setup.cluster_values), setup.every_frames,
                                 setup.unclustered_id)
        self._split: tuple[np.ndarray, str | None] = (np.zeros(0, np.uint8), None)
        self._ids = np.zeros(0, np.uint32)

    def begin(self, frame_index: int, points: np.ndarray, xyz: np.ndarray | None = None) -> None:
        self._split = self.split_stage.push(points, xyz=xyz)

    def split(self) -> tuple[np.ndarray, str | None]:
        return self._split

    def assume_split(self, split: tuple[np.ndarray, str | None]) -> None:
        """The frame's split as another stage made it (a process lost between the split and the ids)."""
        self._split = split

    def post_ids(self, frame_index: int, points: np.ndarray, pose: np.ndarray, world: np.ndarray) -> None:
        """The ground ids of the frame split last (``points`` deskewed, ``pose`` and ``world`` known)."""
        self._ids = self.ground.push(frame_index, points, self._split[0], pose, world)

    def ids(self) -> np.ndarray:
        return self._ids

    def close(self, timeout_s: float = 0.0) -> None:
        pass


class _Block:
    """A shared-memory block that grows (a new block, its name sent along) when a frame needs more."""

    def __init__(self) -> None:
        self.memory: SharedMemory | None = None

    def fit(self, size: int) -> str | None:
        """The block made at least ``size`` bytes; its new name, or None when it was large enough."""
        if self.memory is not None and self.memory.size >= size:
            return None
        self.release()
        self.memory = SharedMemory(create=True, size=max(int(size * 1.25), 1 << 16))
        return self.memory.name

    def view(self, dtype: np.dtype, count: int, offset: int = 0) -> np.ndarray:
        return np.ndarray((count,), dtype=dtype, buffer=self.memory.buf, offset=offset)

    def release(self) -> None:
        if self.memory is not None:
            self.memory.close()
            with contextlib.suppress(FileNotFoundError):
                self.memory.unlink()
            self.memory = None


def _labels_offset(count: int) -> int:
    """Where the uint32 labels start in the reply block (after the uint8 split, 8-byte aligned)."""
    return (count + 7) // 8 * 8


def _attach(name: str, current: SharedMemory | None) -> SharedMemory:
    if current is not None:
        current.close()
    return SharedMemory(name=name)


def _worker_main(connection: Connection, setup: GroundSetup) -> None:
    """The ground process: ``split`` and ``ids`` requests, each answered once its arrays are in the reply
    block, until None or the pipe closes. SIGINT is the parent's to act on (it ends this process)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    ground = InlineGround(setup)
    request_block: SharedMemory | None = None
    reply_block: SharedMemory | None = None
    points = np.zeros(0)
    connection.send(("ready", None))
    while True:
        try:
            request = connection.recv()
        except (EOFError, OSError):
            return
        if request is None:
            return
        kind, frame_index, count, request_name, reply_name, payload = request
        try:
            if request_name:
                request_block = _attach(request_name, request_block)
            if reply_name:
                reply_block = _attach(reply_name, reply_block)
            if kind == "split":
                points = np.ndarray((count,), dtype=payload, buffer=request_block.buf).copy()
                ground.begin(frame_index, points)
                split, problem = ground.split()
                np.ndarray((count,), np.uint8, buffer=reply_block.buf)[:] = split
                connection.send(("split", problem))
            else:  # "ids": the deskewed coordinates and the pose
                xyz = np.ndarray((count, 3), np.float32, buffer=request_block.buf)
                points["x"], points["y"], points["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
                ground.post_ids(frame_index, points, payload, world_of(points, payload, xyz))
                labels = ground.ids()
                np.ndarray((count,), np.uint32, buffer=reply_block.buf, offset=_labels_offset(count))[:] = labels
                connection.send(("ids", None))
        except Exception as error:  # said by the parent, which raises it as the inline stage would have
            connection.send(("error", f"{kind} of frame {frame_index}: {type(error).__name__}: {error}"))


class GroundProcessLost(RuntimeError):
    pass


class GroundProcess:
    """``InlineGround``'s calls answered by a spawned process (see the module's note)."""

    def __init__(self, setup: GroundSetup, reply_timeout_s: float = 120.0) -> None:
        self._connection, self.process = spawn_worker(_worker_main, setup, "salt-live-ground")
        self.reply_timeout_s = reply_timeout_s
        self._request, self._reply = _Block(), _Block()
        self._ready = False
        self._count = 0

    def _blocks(self, request_bytes: int) -> tuple[str | None, str | None]:
        """The blocks made large enough for this frame (their new names, None where unchanged); the first call
        waits for the process's imports (~1 s), once."""
        if not self._ready:
            self._expect("ready")
            self._ready = True
        request_name = self._request.fit(request_bytes)
        reply_name = self._reply.fit(_labels_offset(self._count) + 4 * self._count)
        return request_name, reply_name

    def _expect(self, kind: str) -> str | None:
        try:
            if not self._connection.poll(self.reply_timeout_s):
                raise GroundProcessLost(f"no answer within {self.reply_timeout_s:.0f} s")
            reply, detail = self._connection.recv()
        except (EOFError, OSError) as error:
            raise GroundProcessLost(f"{type(error).__name__}: {error or 'the process ended'}") from error
        if reply == "error":
            raise RuntimeError(detail)
        if reply != kind:
            raise GroundProcessLost(f"answered {reply!r} to {kind!r}")
        return detail

    def begin(self, frame_index: int, points: np.ndarray, xyz: np.ndarray | None = None) -> None:
        self._count = len(points)
        names = self._blocks(points.nbytes)
        np.ndarray(points.shape, points.dtype, buffer=self._request.memory.buf)[:] = points
        self._post(("split", frame_index, self._count, *names, points.dtype))

    def split(self) -> tuple[np.ndarray, str | None]:
        problem = self._expect("split")
        return self._reply.view(np.uint8, self._count).copy(), problem

    def post_ids(self, frame_index: int, points: np.ndarray, pose: np.ndarray, world: np.ndarray) -> None:
        """After ``split`` (the request block is free again): the deskewed coordinates and the pose go over;
        the process computes ``world`` itself, as ``world_of`` did here."""
        names = self._blocks(12 * self._count)
        xyz = np.ndarray((self._count, 3), np.float32, buffer=self._request.memory.buf)
        xyz[:, 0], xyz[:, 1], xyz[:, 2] = points["x"], points["y"], points["z"]
        self._post(("ids", frame_index, self._count, *names, np.asarray(pose, dtype=np.float64)))

    def ids(self) -> np.ndarray:
        self._expect("ids")
        return self._reply.view(np.uint32, self._count, _labels_offset(self._count)).copy()

    def _post(self, request: tuple) -> None:
        try:
            self._connection.send(request)
        except (BrokenPipeError, OSError) as error:
            raise GroundProcessLost(f"{type(error).__name__}: {error}") from error

    def close(self, timeout_s: float = 10.0) -> None:
        with contextlib.suppress(BrokenPipeError, EOFError, OSError):
            self._connection.send(None)
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout_s)
        with contextlib.suppress(OSError):
            self._connection.close()
        self._request.release()
        self._reply.release()


class FrameGround:
    """The live graph's ground: ``GroundProcess`` (or ``InlineGround``), going on inline from the frame the
    process was lost at (said in ``problems``; the region map restarts)."""

    def __init__(self, setup: GroundSetup, use_process: bool) -> None:
        self.setup = setup
        self.stage: GroundProcess | InlineGround = GroundProcess(setup) if use_process else InlineGround(setup)
        self.problems: list[str] = []
        self._frame: tuple[int, np.ndarray] = (0, np.zeros(0))  # the frame begun: its index and merged points
        self._split: tuple[np.ndarray, str | None] = (np.zeros(0, np.uint8), None)
        self._posted: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None  # the ids asked for

    @property
    def in_process(self) -> bool:
        return isinstance(self.stage, GroundProcess)

    def _go_inline(self, frame_index: int, error: GroundProcessLost) -> InlineGround:
        self.problems.append(f"live ground process lost at frame {frame_index} ({error}): the ground split and "
                             "ids go on in the main process, the region map restarted")
        self.stage.close(timeout_s=1.0)
        self.stage = InlineGround(self.setup)
        return self.stage

    def begin(self, frame_index: int, points: np.ndarray, xyz: np.ndarray | None = None) -> None:
        """The split of a merged cloud starts (``xyz``: its coordinates contiguous, when the caller has them)."""
        self._frame = (frame_index, points)
        try:
            self.stage.begin(frame_index, points, xyz)
        except GroundProcessLost as error:
            self._go_inline(frame_index, error).begin(frame_index, points, xyz)

    def split(self) -> tuple[np.ndarray, str | None]:
        try:
            self._split = self.stage.split()
        except GroundProcessLost as error:
            inline = self._go_inline(self._frame[0], error)
            inline.begin(*self._frame)  # the points are deskewed by now: the split may differ a little
            self._split = inline.split()
        return self._split

    def post_ids(self, frame_index: int, points: np.ndarray, pose: np.ndarray, world: np.ndarray) -> None:
        self._posted = (frame_index, points, pose, world)
        try:
            self.stage.post_ids(frame_index, points, pose, world)
        except GroundProcessLost as error:
            self._ids_inline(error)

    def ids(self) -> np.ndarray:
        try:
            return self.stage.ids()
        except GroundProcessLost as error:
            return self._ids_inline(error).ids()

    def _ids_inline(self, error: GroundProcessLost) -> InlineGround:
        inline = self._go_inline(self._posted[0], error)
        inline.assume_split(self._split)  # the split the frame's objects were labelled with
        inline.post_ids(*self._posted)
        return inline

    def close(self) -> None:
        self.stage.close()
