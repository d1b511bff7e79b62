"""The live profile's heavy pass: a window of frames in, the centre frame's voxel labels out in the world
frame; in-process and in its own process alike."""

from __future__ import annotations

import time

import numpy as np

from salt_aggregation.superframe import SuperframeConfig
from salt_alignment.pseudo_camera import PseudoCameraConfig
from salt_bringup.live_heavy import HeavyConfigs, HeavyPass, HeavyWindow, HeavyWorker
from salt_segmentation.pipeline import PipelineConfig


def boxes() -> np.ndarray:
    """The surfaces of two 1.6 m boxes 6 m apart (base frame), ~12,000 points."""
    rng = np.random.default_rng(0)
    out = []
    for x in (6.0, 12.0):
        lo, hi = np.array([x, -0.8, 0.0]), np.array([x + 1.6, 0.8, 1.6])
        points = rng.uniform(lo, hi, size=(6000, 3))
        axis = rng.integers(0, 3, len(points))
        rows = np.arange(len(points))
        points[rows, axis] = np.where(rng.random(len(points)) < 0.5, lo[axis], hi[axis])  # onto a face
        out.append(points)
    return np.concatenate(out).astype(np.float32)


def window(centre: int, offset: np.ndarray) -> HeavyWindow:
    xyz = boxes()
    frames = []
    for index in range(centre - 1, centre + 2):
        pose = np.eye(4)
        pose[:3, 3] = offset + [0.1 * index, 0.0, 0.0]
        frames.append((index, pose, xyz - [0.1 * index, 0.0, 0.0], np.full(len(xyz), 0.5, np.float32)))
    return HeavyWindow(centre, frames)


def configs() -> HeavyConfigs:
    pipeline = PipelineConfig()
    pipeline.fusion.window_frames = 1
    return HeavyConfigs(SuperframeConfig(window_frames=3), PseudoCameraConfig(image_width_px=160, image_height_px=120,
                                                                              optimise=False), pipeline)


def check(results, offset: np.ndarray) -> None:
    assert results, "the pass finished no frame"
    result = results[0]
    assert result.voxel_labels.shape == (len(result.world_centres),)
    labelled = result.voxel_labels != 0
    assert labelled.mean() > 0.5
    # world frame: the boxes' voxels sit where the pose puts them
    assert abs(result.world_centres[labelled, 0].min() - (offset[0] + 6.0)) < 0.5
    # the two boxes are different segments
    near = result.voxel_labels[labelled & (result.world_centres[:, 0] < offset[0] + 9.0)]
    far = result.voxel_labels[labelled & (result.world_centres[:, 0] > offset[0] + 9.0)]
    assert np.bincount(near).argmax() != np.bincount(far).argmax()


def test_heavy_pass_in_process_gives_world_voxel_labels() -> None:
    offset = np.array([100.0, -50.0, 2.0])
    heavy = HeavyPass(configs())
    results = heavy.push(window(1, offset)) + heavy.push(window(5, offset)) + heavy.flush()
    assert [r.frame_index for r in results] == [1, 5]
    check(results, offset)


def test_heavy_worker_runs_the_pass_in_its_own_process() -> None:
    offset = np.array([-20.0, 7.0, 0.0])
    worker = HeavyWorker(configs())
    try:
        assert not worker.busy and worker.poll() == []
        worker.submit(window(1, offset))
        assert worker.busy
        results = worker.close()
    finally:
        worker.process.kill()
    assert worker.errors == []
    check(results, offset)


def test_heavy_worker_starts_without_waiting_and_can_be_abandoned() -> None:
    """``wait=False``: the frames go on while the process imports (busy until then); ``abandon`` ends it at once."""
    worker = HeavyWorker(configs(), wait=False)
    try:
        assert worker.busy and not worker.ready
        deadline = time.monotonic() + 240
        while not worker.ready and time.monotonic() < deadline:
            assert worker.poll() == []
            time.sleep(0.05)
        assert worker.ready and not worker.busy
        worker.submit(window(1, np.zeros(3)))
        started = time.monotonic()
        worker.abandon()  # the window in flight is not waited for
        assert not worker.process.is_alive() and time.monotonic() - started < 10
        assert worker.poll() == [] and worker.errors == []
    finally:
        worker.process.kill()


def test_the_heavy_process_runs_only_on_cpu_time_the_per_frame_path_leaves() -> None:
    import subprocess
    import sys

    probe = ("import os, numba, torch; from salt_bringup.live_heavy import run_when_idle; policy = run_when_idle(); "
             "idle = os.sched_getscheduler(0) == os.SCHED_IDLE or os.getpriority(os.PRIO_PROCESS, 0) == 19; "
             "print(policy, idle, numba.get_num_threads(), torch.get_num_threads())")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, check=True)
    policy, idle, numba_threads, torch_threads = out.stdout.split()[-4:]
    assert policy in ("idle", "19") and idle == "True"
    assert (numba_threads, torch_threads) == ("1", "1")
