"""The live profile's heavy pass: superframe, pseudo-camera renders and zero-shot segmentation of some
frames, in a process of its own (pure core, no rclpy).

The per-frame path (``live_profile``) labels every frame at once from a world voxel map; this pass
refines the map. It takes a window of frames (the object points of frames c - h .. c + h and their poses)
whenever it is free and gives back the voxel labels of the centre frame c in the world frame. Each
window is a keyframe of its own (prompts made afresh; the 4D NMS of ``TemporalFusion`` links its
segments to the earlier windows'), so a slow pass makes fewer, not later, refinements: frames are
never waited for.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from salt_aggregation.superframe import SuperframeConfig, window_superframe
from salt_alignment.pseudo_camera import PseudoCameraConfig, PseudoCameraStage
from salt_bringup.worker_process import spawn_worker
from salt_segmentation.pipeline import PipelineConfig, RenderedView, SuperframeInput, ZeroShotSegmentation

__all__ = ["HeavyConfigs", "HeavyPass", "HeavyResult", "HeavyWindow", "HeavyWorker"]


@dataclass
class HeavyConfigs:
    superframe: SuperframeConfig
    camera: PseudoCameraConfig
    pipeline: PipelineConfig
    optimise_every: int = 5  # the rig's Eq. t / Eq. r search (~150 ms) on every n-th window only


@dataclass
class HeavyWindow:
    centre_index: int
    frames: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]  # (index, pose 4x4, object xyz (N, 3), intensity)


@dataclass
class HeavyResult:
    frame_index: int
    world_centres: np.ndarray  # (V, 3) float32 voxel centres in the odometry (world) frame
    voxel_labels: np.ndarray  # (V,) uint32 heavy segment ids (the pass's own id space), 0 = none
    seconds: float  # wall time of the pass that finished it


class HeavyPass:
    """``push(window)`` -> the results the segmentation finished (the same object runs in ``HeavyWorker``)."""

    def __init__(self, configs: HeavyConfigs) -> None:
        self.configs = configs
        self.camera = PseudoCameraStage(configs.camera)
        self.segmentation = ZeroShotSegmentation(configs.pipeline)
        self.windows = 0
        self._frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # centres (base), pose: until finished

    def push(self, window: HeavyWindow) -> list[HeavyResult]:
        started = time.perf_counter()
        superframe = window_superframe(window.frames, window.centre_index, self.configs.superframe.voxel_size_m)
        centres = np.asarray(superframe.voxels.centres, dtype=np.float64)
        intensity = np.asarray(superframe.voxels.intensity, dtype=np.float32)
        optimise = self.windows % max(self.configs.optimise_every, 1) == 0
        self.windows += 1
        views = self.camera.process(centres, intensity, float(superframe.voxel_size_m), superframe.pose, optimise)
        rendered = [RenderedView(rgb=view.rgb, depth=np.asarray(view.render.depth, dtype=np.float32),
                                 voxel_index=np.asarray(view.render.voxel_index, dtype=np.uint32),
                                 k=np.asarray(view.camera.k, dtype=np.float64).reshape(3, 3), pose=view.camera.pose)
                    for view in views]
        self._frames[window.centre_index] = (centres, superframe.pose)
        finals = self.segmentation.push(SuperframeInput(
            frame_index=window.centre_index, is_keyframe=True, centres=centres,
            voxel_size=float(superframe.voxel_size_m), pose=superframe.pose, views=rendered,
            counts=np.asarray(superframe.voxels.count, dtype=np.float64)))
        return self._results(finals, time.perf_counter() - started)

    def flush(self) -> list[HeavyResult]:
        return self._results(self.segmentation.flush(), 0.0)

    def _results(self, finals: list[Any], seconds: float) -> list[HeavyResult]:
        out = []
        for final in finals:
            centres, pose = self._frames.pop(final.frame_index)
            world = centres @ pose[:3, :3].T + pose[:3, 3]
            out.append(HeavyResult(final.frame_index, world.astype(np.float32),
                                   np.asarray(final.voxel_labels, dtype=np.uint32), seconds))
        return out


def run_when_idle() -> str:
    """This process runs only on CPU time the others leave (SCHED_IDLE; else nice +19), its kernels on one
    thread each: every frame's labels come first, a refinement can wait. (At nice +5 it still took a quarter
    of the per-frame path's core: the dense drive's odometry 39 ms alone, 80-96 ms beside it.) Returns the
    policy set."""
    import cv2
    import numba
    import torch

    numba.set_num_threads(1)
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return "idle"
    except (AttributeError, OSError):  # not Linux, or refused
        with contextlib.suppress(OSError):
            os.nice(19)
        return "nice 19"


def _worker_main(connection: Connection, configs: HeavyConfigs) -> None:
    """The worker process: windows in, results out, until None, at the lowest priority (``run_when_idle``)."""
    run_when_idle()
    heavy = HeavyPass(configs)
    connection.send("ready")
    while True:
        window = connection.recv()
        if window is None:
            connection.send(heavy.flush())
            return
        try:
            connection.send(heavy.push(window))
        except Exception as error:  # one window's failure costs that refinement only
            connection.send(f"window at frame {window.centre_index}: {type(error).__name__}: {error}")


class HeavyWorker:
    """``HeavyPass`` in a spawned process, one window at a time: ``submit`` when not ``busy``, ``poll`` for
    results (never blocks), ``close`` (or ``abandon``) at the end. On 2 cores the per-frame path keeps one and
    this the other.

    ``wait=False``: the constructor returns at once and the worker counts as busy until its process has
    started (its imports take seconds); ``poll`` notices when it is ready."""

    def __init__(self, configs: HeavyConfigs, start_timeout_s: float = 300.0, wait: bool = True) -> None:
        self._connection, self.process = spawn_worker(_worker_main, configs, "salt-live-heavy")
        self.errors: list[str] = []
        self.windows = 0
        self.ready = False
        self.lost = False
        self.busy = True  # until the process says it is ready
        if wait and not (self._connection.poll(start_timeout_s) and self._receive() == [] and self.ready):
            raise RuntimeError("the live profile's heavy-pass process did not start")

    def submit(self, window: HeavyWindow) -> None:
        if self.busy:
            raise RuntimeError("heavy pass busy: submit one window at a time")
        self._connection.send(window)
        self.busy = True
        self.windows += 1

    def poll(self) -> list[HeavyResult]:
        if not self.busy or self.lost:
            return []
        try:
            return self._receive() if self._connection.poll() else []
        except (EOFError, OSError) as error:  # the process died: no more refinements, the frames go on
            self.lost = True
            self.errors.append(f"heavy-pass process lost: {type(error).__name__}: {error}")
            return []

    def _receive(self) -> list[HeavyResult]:
        reply = self._connection.recv()
        self.busy = False
        if reply == "ready" and not self.ready:
            self.ready = True
            return []
        if isinstance(reply, str):
            self.errors.append(reply)
            return []
        return reply

    def close(self, timeout_s: float = 60.0) -> list[HeavyResult]:
        """The result in flight (waited for) and the pass's tail; then the process ends."""
        out: list[HeavyResult] = []
        try:
            if self.busy and self._connection.poll(timeout_s):
                out += self._receive()
            self._connection.send(None)
            if self._connection.poll(timeout_s):
                reply = self._connection.recv()
                out += reply if isinstance(reply, list) else []
        except (BrokenPipeError, EOFError, OSError) as error:
            self.errors.append(f"heavy-pass process lost: {error}")
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.kill()
        return out

    def abandon(self, timeout_s: float = 10.0) -> None:
        """End the process now, not waiting for the window in flight nor the pass's tail (when what they would
        give labels no frame any more)."""
        self.lost = self.busy = True  # nothing more is taken or given
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout_s)
            if self.process.is_alive():
                self.process.kill()
                self.process.join(timeout_s)
        with contextlib.suppress(OSError):
            self._connection.close()
