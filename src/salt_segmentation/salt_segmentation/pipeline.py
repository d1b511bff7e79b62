"""The zero-shot 4D segmentation stage as one streaming core (SALT Sec. 3.4; pure core, no rclpy).

Superframes (with their rendered pseudo-camera views) go in in frame order; final voxel labels come out
with bounded latency. Per keyframe neighbourhood:

1. at the keyframe: bi-level DBSCAN prompts, one sequence-wide id each (``prompts``);
2. for each superframe of the neighbourhood and each camera: the prompts moved with the poses and kept
   where visible; each camera's frames are segmented as one video (``segmenter_pool``; a per-frame backend
   such as the watershed runs as soon as a frame arrives, a video backend such as SAM2 once the
   neighbourhood is complete, i.e. when the next keyframe arrives);
3. Algorithm 2 per superframe (``superframe_fusion``), then 4D NMS and smoothing over time
   (``temporal_fusion.TemporalFusion``).

A node converts messages to ``SuperframeInput`` and back; ``label_space.frame_point_labels`` turns a
``FinalFrame`` into the per-point labels of the centre frame.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from salt_common.config import check_knobs, knob
from salt_common.thread_map import ThreadMap
from salt_segmentation.label_space import IdAllocator, LabelSpace
from salt_segmentation.prompts import (
    CameraView,
    FramePrompt,
    KeyframePrompts,
    PromptConfig,
    make_keyframe_prompts,
    project_prompts,
    prompts_in_frame,
)
from salt_segmentation.sam2_backend import Sam2Config
from salt_segmentation.segmenter_base import SegmenterFrame
from salt_segmentation.segmenter_pool import SegmenterConfig, SegmenterPool, make_segmenter
from salt_segmentation.superframe_fusion import (
    FrameSegmentation,
    FusionConfig,
    label_leftover_clusters,
    segment_superframe,
)
from salt_segmentation.temporal_fusion import FinalFrame, TemporalFusion
from salt_segmentation.watershed import WatershedConfig, WatershedSegmenter


@dataclass
class RenderedView:
    """One pseudo-camera image of a superframe (as in salt_msgs/PseudoImage)."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, 0 = empty
    voxel_index: np.ndarray  # (H, W) uint32, NO_VOXEL (salt_common.wire) = empty
    k: np.ndarray  # 3x3
    pose: np.ndarray  # 4x4 camera-in-base (optical frame)


@dataclass
class SuperframeInput:
    frame_index: int
    is_keyframe: bool
    centres: np.ndarray  # (V, 3) voxel centres, base frame of the centre frame
    voxel_size: float
    pose: np.ndarray  # 4x4 centre frame's base in odom
    views: list[RenderedView]  # same cameras, same order, in every superframe
    counts: np.ndarray | None = None  # (V,) points per voxel (DBSCAN weights)
    meta: Any = None


@dataclass
class PipelineConfig:
    """The segmentation stage's parameters (ROS: ``segmentation.<name>``, groups dotted: ``prompts.fine_eps_m``)."""

    prompts: PromptConfig = field(default_factory=PromptConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    backend: str = knob("watershed", "promptable segmenter: 'watershed' (weights-free, the watershed group) or "
                        "'sam2' (the sam2 group; give sam2.checkpoint)", choices=("watershed", "sam2"))
    watershed: WatershedConfig = field(default_factory=WatershedConfig)
    sam2: Sam2Config = field(default_factory=Sam2Config)
    leftover_clusters: bool = knob(True, "voxels no mask reached become clusters with fresh ids (not in the paper; "
                                   "false reproduces Algorithm 2 alone)")
    leftover_min_voxels: int = knob(5, "leftover clusters smaller than this (voxels) stay unlabelled", min_value=0)
    workers: int = knob(1, "segmenter worker processes (cameras in parallel; worth it for SAM2 on several GPUs)",
                        min_value=1, max_value=64)
    threads: int = knob(1, "watershed: threads segmenting the cameras' images in parallel in this process (OpenCV "
                        "and the compiled kernels release the GIL; same masks): for a machine with cores to spare",
                        min_value=1, max_value=64)

    @property
    def segmenter(self) -> SegmenterConfig:
        """The config of the chosen backend."""
        return self.sam2 if self.backend == "sam2" else self.watershed

    def validate(self) -> None:
        """ValueError naming the first bad knob, dotted (``sam2.image_size_px=100: ...``)."""
        check_knobs(self)
        for name in ("prompts", "fusion", "watershed", "sam2"):
            try:
                getattr(self, name).validate()  # the groups' checks beyond bounds
            except ValueError as error:
                raise ValueError(f"{name}.{error}") from None


@dataclass
class _Pending:
    frame: SuperframeInput
    prompts: list[list[FramePrompt]]  # per camera


class ZeroShotSegmentation:
    """Streaming prompts -> masks -> Algorithm 2 -> 4D NMS / smoothing (see module docstring)."""

    def __init__(self, config: PipelineConfig | None = None, allocator: IdAllocator | None = None,
                 segmenter: Any | None = None):
        self.config = config or PipelineConfig()
        self.config.validate()
        self.allocator = allocator or LabelSpace().allocator()
        self.pool: SegmenterPool | None = None
        if segmenter is None and self.config.workers > 1:
            self.pool = SegmenterPool(self.config.segmenter, self.config.workers, self.config.sam2.device_list)
            self.per_frame = isinstance(self.config.segmenter, WatershedConfig)
            self.segmenter = None
        else:
            self.segmenter = segmenter if segmenter is not None else make_segmenter(self.config.segmenter)
            self.per_frame = isinstance(self.segmenter, WatershedSegmenter)
        self.threads = ThreadMap(self.config.threads if self.per_frame and self.pool is None else 1)
        self.fusion = TemporalFusion(self.config.fusion)
        self._keyframe: tuple[KeyframePrompts, np.ndarray] | None = None
        self._pending: list[_Pending] = []
        self.stats: dict[str, int] = {"frames": 0, "keyframes": 0, "objects": 0, "prompts": 0}
        # wall seconds per step over the run (the stage report prints them per frame)
        self.seconds: dict[str, float] = dict.fromkeys(
            ("keyframe_prompts", "project", "segmenter", "algorithm2", "leftovers", "temporal"), 0.0)

    @contextmanager
    def _timed(self, step: str) -> Iterator[None]:
        started = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[step] += time.perf_counter() - started

    def step_ms_per_frame(self) -> dict[str, float]:
        frames = max(self.stats["frames"], 1)
        return {step: round(1e3 * seconds / frames, 1) for step, seconds in self.seconds.items()}

    @property
    def keyframe_prompts(self) -> KeyframePrompts | None:
        return self._keyframe[0] if self._keyframe else None

    def push(self, frame: SuperframeInput) -> list[FinalFrame]:
        out: list[FinalFrame] = []
        if frame.is_keyframe:
            out += self._run_pending()  # the previous neighbourhood is complete
            with self._timed("keyframe_prompts"):
                prompts = make_keyframe_prompts(frame.frame_index, frame.centres, self.allocator, self.config.prompts,
                                                frame.counts)
            self._keyframe = (prompts, np.asarray(frame.pose, dtype=np.float64))
            self.stats["keyframes"] += 1
            self.stats["objects"] += len(prompts)
        self.stats["frames"] += 1
        with self._timed("project"):
            self._pending.append(_Pending(frame, self._project(frame)))
        if self.per_frame:
            out += self._run_pending()
        return out

    def flush(self) -> list[FinalFrame]:
        out = self._run_pending()
        with self._timed("temporal"):
            out += self.fusion.flush()
        if self.pool is not None:
            self.pool.close()
            self.pool = None
        self.threads.close()
        return out

    def _project(self, frame: SuperframeInput) -> list[list[FramePrompt]]:
        if self._keyframe is None:
            return [[] for _ in frame.views]
        prompts, pose = self._keyframe
        per_camera = [project_prompts(prompts, pose, frame.pose, CameraView(v.k, v.pose, v.depth), self.config.prompts)
                      for v in frame.views]
        self.stats["prompts"] += sum(len(p) for p in per_camera)
        return per_camera

    def _run_pending(self) -> list[FinalFrame]:
        if not self._pending:
            return []
        pending, self._pending = self._pending, []
        n_cameras = max(len(p.frame.views) for p in pending)
        jobs = []
        for c in range(n_cameras):
            frames = [SegmenterFrame(p.frame.views[c].rgb, p.frame.views[c].depth, p.frame.views[c].voxel_index)
                      for p in pending]
            jobs.append((frames, [p.prompts[c] for p in pending]))
        with self._timed("segmenter"):
            if self.pool is not None:
                masks_per_camera = self.pool.map(jobs)
            else:
                # masks as pixel lists where the backend can (the watershed): unprojection reads only those
                segment = getattr(self.segmenter, "segment_sparse", self.segmenter.segment)
                masks_per_camera = self.threads.map(lambda job: segment(*job), jobs)
        out: list[FinalFrame] = []
        for i, p in enumerate(pending):
            frame = p.frame
            camera_masks = [(masks_per_camera[c][i], frame.views[c].voxel_index) for c in range(len(frame.views))]
            prompt_points = prompts_in_frame([self._keyframe], frame.pose) if self._keyframe else {}
            with self._timed("algorithm2"):
                segmentation: FrameSegmentation = segment_superframe(frame.centres, frame.voxel_size, camera_masks,
                                                                     prompt_points, self.config.fusion)
            if self.config.leftover_clusters:
                with self._timed("leftovers"):
                    segmentation.labels = label_leftover_clusters(segmentation.labels, frame.centres,
                                                                  frame.voxel_size, self.allocator.allocate,
                                                                  self.config.leftover_min_voxels)
                    segmentation.present_ids = np.union1d(segmentation.present_ids,
                                                          segmentation.labels[segmentation.labels != 0])
            with self._timed("temporal"):
                out += self.fusion.push(frame.frame_index, segmentation, frame.centres, frame.pose, frame.voxel_size,
                                        frame.meta)
            frame.views = []  # images are not needed any more: keep memory flat
        return out
