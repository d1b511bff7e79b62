"""`--profile live`: every frame labelled as it arrives, the heavy chain refining a world map beside it.

The batch profile (the paper's: a superframe, eight renders and a segmentation for every frame) is too
slow for a 10 Hz LiDAR on two cores. Here, in one process (the composed stages, no DDS):

* per frame, at once: odometry, ground split, ground ids (the region segmentation every
  ``ground_every_frames`` frames, in between the ids the region map holds for the frame's cells; split on
  the merged cloud before its registration, ``live_ground``, which can run both in a process of their own),
  object
  ids from the world voxel map (``salt_segmentation.live_map``: known voxels keep their id, new ones grow
  from their neighbours or get a provisional id), labels out (``on_labels``, the latency counted there),
  then written to the run folder on a writer thread of their own (``writer_thread``; in order, every frame);
* beside it, in a process of its own (``live_heavy``): whenever it is free, the window of the newest
  complete superframe goes to the heavy pass (superframe, pseudo-cameras, promptable segmentation, 4D
  NMS); its voxel labels, when they come back, replace the map's, with the ids the annotator already saw
  kept (aliases).

So a frame's labels never wait for the heavy pass: the latency is the per-frame path's, and a slower
machine refines less often instead of dropping frames. Nor do they wait for its process to start
(``heavy_wait_start``: the first frames are labelled from the map alone), nor for its last window at the
end (what it would give labels no frame). KISS-ICP runs here on one thread (the heavy pass has the other
core; ``odometry_threads``), on each cloud thinned to the cell it keeps one point of anyway, with a looser
convergence and fewer points per map voxel than the batch profile's (``odometry_*``: ~40 % off the dense
drive's odometry, the same quality).
"""

from __future__ import annotations

import json
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from salt_aggregation.superframe import SuperframeConfig
from salt_aggregation.sync import FrameSynchroniser, PendingFrame
from salt_alignment.pseudo_camera import PseudoCameraConfig
from salt_bringup.composed import ComposedGraph, node_values, odometry_stage, replay, wire_pose
from salt_bringup.composed_threads import EndOfFrames, StageThread
from salt_bringup.composed_writer import ComposedWriter, StageClock
from salt_bringup.live_ground import FrameGround, GroundSetup, world_of
from salt_bringup.live_heavy import HeavyConfigs, HeavyWindow, HeavyWorker
from salt_common.config import check_knobs, config_from_params, knob, param_specs
from salt_common.params import values_from_mapping
from salt_common.pointcloud import field_as
from salt_common.wire import POINT_OBJECT
from salt_ground.ground_stages import split_config
from salt_segmentation.label_space import LabelSpace
from salt_segmentation.live_map import LiveMapConfig, LiveObjectMap
from salt_segmentation.segmentation_stage import pipeline_config

__all__ = ["LiveGraph", "LiveProfileConfig", "live_config", "live_section", "run_live_profile"]


@dataclass
class LiveProfileConfig:
    """The live profile's own knobs (ROS: ``live.<name>``)."""

    ground_every_frames: int = knob(8, "the ground region segmentation (~80 ms on a 64-beam frame) runs on every "
                                    "n-th frame; the frames between take the ids the region map holds for their "
                                    "cells (5 -> 8: PQ within 0.1 on the simulated drives)", min_value=1)
    heavy_window_frames: int = knob(0, "frames of a heavy pass's superframe window (odd; 0 = the superframe "
                                    "stage's window_frames)", min_value=0, max_value=99)
    fusion_window_frames: int = knob(4, "the heavy pass's 4D NMS makes a frame final this many frames later "
                                     "(the batch profile: segmentation.fusion.window_frames)", min_value=1)
    optimise_every_windows: int = knob(5, "the pseudo-camera rig search (Eq. t / Eq. r) on every n-th heavy "
                                       "window", min_value=1)
    heavy: bool = knob(False, "run the heavy pass beside the per-frame path (false: the voxel map's segments "
                       "only; on the simulated dense urban, indoor and campus drives those gave higher PQ, LSTQ "
                       "and fewer points to fix than with the heavy refinements, and 6-18 % more frames/s; a "
                       "single real scan never gets a heavy window)")
    heavy_wait_start: bool = knob(False, "the first frame waits for the heavy pass's process to start (its imports: "
                                  "seconds); false: the frames before it is up are labelled from the map alone")
    odometry_threads: int = knob(1, "threads of KISS-ICP's preprocessing and registration (0 = one per core; "
                                 "the writer thread and the heavy pass, when on, have the other core)",
                                 min_value=0, max_value=64)
    odometry_convergence: float = knob(3e-3, "KISS-ICP's registration stops when an update is below this (m / rad; "
                                       "the batch profile: KISS-ICP's default 1e-4; 1e-3 -> 3e-3: odometry 3-5 ms "
                                       "less a frame, PQ +0.3 / +0.4 / -0.6 on the dense urban / campus / indoor "
                                       "drives)", min_value=1e-6, max_value=0.1)
    odometry_prevoxel_voxels: float = knob(0.5, "> 0: each cloud thinned to its first point per cell of this many "
                                           "odometry voxels (odometry.voxel_size_m) before KISS-ICP copies it in "
                                           "(0.5: the cell KISS-ICP keeps one point of anyway); 0: all points, as "
                                           "the batch profile", min_value=0.0, max_value=10.0)
    odometry_points_per_voxel: int = knob(5, "points KISS-ICP's local map keeps per voxel (the batch profile: its "
                                          "default 20; fewer: each registration step searches fewer)",
                                          min_value=1, max_value=100)
    ground_process: bool = knob(False, "the ground split (Patchwork++) and the ground ids in a process of their "
                                "own, the split of a frame beside its registration (the same labels as inline): "
                                "for machines with free cores; on the 2-vCPU machine it was slower or no faster, "
                                "as the host scheduled the vCPUs (benchmarks/bench_core_sharing.py), and its "
                                "first frame waits ~1 s for the process)")
    writer_thread: bool = knob(True, "write the run folder on a thread of its own: a frame's labels go out "
                               "(published, latency counted) before its files are written")
    map: LiveMapConfig = field(default_factory=LiveMapConfig)

    def validate(self) -> None:
        check_knobs(self)
        if self.heavy_window_frames and self.heavy_window_frames % 2 == 0:
            raise ValueError(f"heavy_window_frames={self.heavy_window_frames}: must be odd (or 0)")
        self.map.validate()


def live_config(params: dict) -> LiveProfileConfig:
    """The ``live`` section of the merged parameters (unknown names refused with the nearest)."""
    values = values_from_mapping(param_specs(LiveProfileConfig), params.get("live", {}), "live")
    config: LiveProfileConfig = config_from_params(LiveProfileConfig, values)
    config.validate()
    return config


def live_section(user: dict, live: bool) -> dict:
    """The live profile's own knobs (``live:`` in --params, taken out of ``user``), checked before the output is
    touched; the batch profile refuses the section rather than ignore it."""
    section = user.pop("live", None)
    if section is None:
        return {}
    if not live:
        raise ValueError("--params has a 'live' section: it is read by --profile live only")
    live_config({"live": section})
    return section


class LiveGraph(ComposedGraph):
    """The composed graph's intake (clouds synchronised, IMU, odometry) with the live per-frame path."""

    mode = "--profile live"

    def summary_note(self) -> str:
        latency = np.asarray(self.latency_ms or [0.0])
        return (f", latency p50 {np.percentile(latency, 50):.0f} ms / p95 {np.percentile(latency, 95):.0f} ms, "
                f"{self.heavy_applied} heavy passes landed")

    def __init__(self, params: dict, out: Path) -> None:
        odometry = node_values(params, "odometry", "salt_aggregation.odometry_node")
        self.odometry_values = odometry  # validated, defaults filled (the live node reads its tf settings)
        cluster = node_values(params, "ground_cluster", "salt_ground.ground_cluster_node")
        self.config = live_config(params)
        self.imu_topic = odometry["imu_topic"]
        self.sync = FrameSynchroniser(list(odometry["lidar_topics"]), int(odometry["sync_tolerance_ms"] * 1e6),
                                      odometry["max_wait_s"], odometry["max_pending_frames"])
        self.odometry = odometry_stage(odometry)
        kiss_icp = self.odometry.odometry.config  # read when its pipeline is made, at the first frame
        kiss_icp.threads, kiss_icp.convergence = self.config.odometry_threads, self.config.odometry_convergence
        kiss_icp.prevoxel_m = self.config.odometry_prevoxel_voxels * kiss_icp.map_voxel_m
        kiss_icp.points_per_voxel = self.config.odometry_points_per_voxel
        split = node_values(params, "ground_split", "salt_ground.ground_split_node")
        space = LabelSpace()
        self.ground_setup = GroundSetup(split_config(split), cluster["method"], cluster,
                                        self.config.ground_every_frames, space.unclustered_ground_id)
        self.ground: FrameGround | None = None  # started by start()
        self.objects = LiveObjectMap(self.config.map, space.allocator().allocate, space.unsegmented_object_id)
        self.clock = StageClock()
        self.writer = ComposedWriter(out, node_values(params, "writer", "salt_bringup.writer_node"), odometry)
        self.heavy_configs = self._heavy_configs(params)
        half = self.heavy_configs.superframe.half_window
        self.window: deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=2 * half + 1)
        self.heavy: HeavyWorker | None = None
        self.ready: deque[PendingFrame] = deque()
        self.arrival_s: dict[int, float] = {}  # id(pending frame) -> when its last cloud arrived
        self.latency_ms: list[float] = []
        self.heavy_applied = 0
        self.heavy_lag_frames: list[int] = []
        self.on_labels: Callable[[Any, np.ndarray], None] | None = None  # e.g. publish them (live_node)
        self.write_thread: StageThread | None = None  # started by start() (writer_thread)
        self._split_ms = 0.0  # the current frame's ground split so far (started within the odometry's push)

    def _heavy_configs(self, params: dict) -> HeavyConfigs:
        superframe: SuperframeConfig = config_from_params(
            SuperframeConfig, node_values(params, "superframe", "salt_aggregation.superframe_node"))
        if self.config.heavy_window_frames:
            superframe.window_frames = self.config.heavy_window_frames
        superframe.validate()
        camera = config_from_params(PseudoCameraConfig,
                                    node_values(params, "pseudo_camera", "salt_alignment.pseudo_camera_node"))
        pipeline = pipeline_config(node_values(params, "segmentation", "salt_segmentation.segmentation_node"))
        pipeline.fusion.window_frames = self.config.fusion_window_frames
        return HeavyConfigs(superframe, camera, pipeline, self.config.optimise_every_windows)

    def start(self) -> None:
        self.ground = FrameGround(self.ground_setup, self.config.ground_process)
        if self.config.heavy:
            self.heavy = HeavyWorker(self.heavy_configs, wait=self.config.heavy_wait_start)
        if self.config.writer_thread:
            self.write_thread = StageThread("writer", self._write_item)
            self.write_thread.start()

    def stop(self) -> None:
        self._join_writer()  # what was labelled is written
        self._close_workers()
        self.writer.interrupt(self.odometry.frame_index, self.clock)
        self._add_summary()

    def push_cloud(self, topic: str, stamp_ns: int, msg: Any, arrival_s: float | None = None) -> None:
        arrival = time.monotonic() if arrival_s is None else arrival_s
        self.writer.count_input(topic)
        released = self.sync.add(topic, stamp_ns, msg, now_s=0.0)
        for pending in released:
            self.arrival_s[id(pending)] = arrival
        self.ready.extend(released)
        self._run_ready(final=False)

    def finish(self) -> None:
        released = self.sync.flush()
        for pending in released:
            self.arrival_s.setdefault(id(pending), time.monotonic())
        self.ready.extend(released)
        self._run_ready(final=True)
        for warning in self.sync.unmatched:
            print(f"salt label: odometry: {warning}", file=sys.stderr)
        self._join_writer()
        self._close_workers()
        self.writer.finish(self.odometry.frame_index, self.clock)
        self._add_summary()

    def _close_workers(self) -> None:
        if self.ground is not None:
            self.ground.close()
            self.writer.problems.extend(self.ground.problems)
            self.ground = None
        if self.heavy is not None:
            self.heavy.abandon()  # what would come back now labels no frame any more: only the process ends
            for error in self.heavy.errors:
                self.writer.problems.append(f"live heavy pass: {error}")

    def _join_writer(self) -> None:
        """The frames handed to the writer thread written (in order); the thread ends. A writer that failed is
        said in run.json, which is still written."""
        thread, self.write_thread = self.write_thread, None
        if thread is None:
            return
        try:
            thread.hand_over(EndOfFrames(self.odometry.frame_index))
            thread.join()
        except RuntimeError as error:
            self.writer.problems.append(str(error))

    def _write_item(self, item: tuple[Any, np.ndarray] | EndOfFrames) -> None:
        if not isinstance(item, EndOfFrames):
            self.clock.timed("writer", self.writer.write_frame, *item)

    # --- one frame --------------------------------------------------------------------------
    def _run_frame(self, pending: PendingFrame) -> None:
        arrival = self.arrival_s.pop(id(pending), time.monotonic())
        started = time.perf_counter()
        self._split_ms = 0.0
        frame = self.odometry.push(pending, self._begin_split)
        split_started = time.perf_counter()
        ground, problem = self.ground.split()  # with the ground process: waits for it (it ran beside the odometry)
        split_ms = self._split_ms + (time.perf_counter() - split_started) * 1e3
        self.clock.record("odometry", (split_started - started) * 1e3 - self._split_ms)
        self.clock.record("ground_split", split_ms)
        for warning in frame.warnings:
            print(f"salt label: odometry: {warning}", file=sys.stderr)
        frame.pose = wire_pose(frame.pose)
        if problem:
            print(f"salt label: ground_split: frame {frame.frame_index}: {problem}", file=sys.stderr)
        world = world_of(frame.points, frame.pose, frame.xyz)
        ids_started = time.perf_counter()
        self.ground.post_ids(frame.frame_index, frame.points, frame.pose, world)
        ids_ms = (time.perf_counter() - ids_started) * 1e3
        objects = ground == POINT_OBJECT
        object_ids = self.clock.timed("live_map", self._object_ids, frame, objects, world)
        ids_started = time.perf_counter()
        labels = self.ground.ids()  # with the ground process: ran beside the live map
        self.clock.record("ground_cluster", ids_ms + (time.perf_counter() - ids_started) * 1e3)
        labels[objects] = object_ids
        if self.write_thread is None:
            self.clock.timed("writer", self.writer.write_frame, frame, labels)
        if self.on_labels is not None:
            self.on_labels(frame, labels)
        self.latency_ms.append((time.monotonic() - arrival) * 1e3)
        if self.write_thread is not None:
            self.write_thread.hand_over((frame, labels))
        self._feed_heavy()

    def _begin_split(self, frame_index: int, points: np.ndarray, xyz: np.ndarray) -> None:
        """The odometry's merged cloud to the ground split (its time counted as the split's, not the odometry's)."""
        started = time.perf_counter()
        self.ground.begin(frame_index, points, xyz)
        self._split_ms = (time.perf_counter() - started) * 1e3

    def _object_ids(self, frame: Any, objects: np.ndarray, world: np.ndarray) -> np.ndarray:
        for result in self.heavy.poll() if self.heavy is not None else []:
            self.objects.apply_heavy(result.frame_index, result.world_centres, result.voxel_labels)
            self.heavy_applied += 1
            self.heavy_lag_frames.append(frame.frame_index - result.frame_index)
        ids = self.objects.label_points(frame.frame_index, world[objects])
        if self.heavy is not None:  # the frames the next heavy window is made of
            self.window.append((frame.frame_index, frame.pose, frame.xyz[objects],
                                field_as(frame.points, "intensity", np.float32)[objects]))
        return ids

    def _feed_heavy(self) -> None:
        """The newest complete window to the heavy pass when it is free."""
        if self.heavy is None or self.heavy.busy or len(self.window) < self.window.maxlen:
            return
        centre = self.window[len(self.window) // 2][0]
        self.heavy.submit(HeavyWindow(centre, list(self.window)))

    def _add_summary(self) -> None:
        """run.json: the profile, the latency of each frame's labels, how often the heavy pass landed."""
        path = self.writer.run_dir / "run.json"
        summary = json.loads(path.read_text())
        latency = np.asarray(self.latency_ms) if self.latency_ms else np.zeros(1)
        summary.update({
            "mode": "composed", "profile": "live",
            "latency_ms": {"p50": round(float(np.percentile(latency, 50)), 1),
                           "p95": round(float(np.percentile(latency, 95)), 1), "max": round(float(latency.max()), 1)},
            "ground_process": self.config.ground_process,
            "heavy_windows": self.heavy.windows if self.heavy else 0, "heavy_applied": self.heavy_applied,
            "heavy_lag_frames_median": float(np.median(self.heavy_lag_frames)) if self.heavy_lag_frames else None,
            "live_map": {"voxels": len(self.objects), **self.objects.stats},
        })
        path.write_text(json.dumps(summary, indent=1))


def run_live_profile(params: dict, out: Path, total: int, rate: float = 0.0) -> int:
    """Replay the bag through the live profile: as fast as it goes (``rate`` 0), or paced at ``rate`` x the
    recorded speed (latency counted from each cloud's due time: a profile that cannot keep up shows it as
    growing latency, not as dropped frames)."""
    return replay(LiveGraph(params, out), params, total, rate)
