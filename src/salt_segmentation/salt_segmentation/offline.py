"""The whole SALT labelling chain on in-memory frames, without ROS (pure core; for benchmarks, ablations
and quality checks -- the ROS graph runs the same cores node by node).

frames (merged cloud in the base frame, intensity, pose) -> ground split (Patchwork++) -> ground clusters
(fuzzy c-means, world BEV grid) and superframes of the object points -> pseudo-camera rig renders with
pseudo-colour -> ``ZeroShotSegmentation`` -> one label per point (``label_space``).

The rig is fixed (no Eq. t / Eq. r optimisation here): ``t`` and ``alpha`` are parameters; ``view``
selects the paper's ablations: "pseudo" (surround pseudo-cameras), "bev" or "origin".
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from salt_aggregation.superframe import Superframe, SuperframeBuilder, SuperframeConfig
from salt_alignment.pseudo_colour import ColourStatistics, PseudoColourConfig, pseudo_colour
from salt_alignment.render import PinholeCamera, RenderResult, render_voxels
from salt_alignment.rig import PseudoCameraRig, RigGeometry, bev_rig, ground_frame, origin_view_rig
from salt_common.wire import CEILING_ID, POINT_CEILING, POINT_GROUND
from salt_ground.ground_cluster import GroundClusterConfig, GroundClusterer, transform_points
from salt_ground.ground_split import GroundSplitConfig, classify_ground
from salt_segmentation.label_space import LabelSpace, frame_point_labels
from salt_segmentation.pipeline import PipelineConfig, RenderedView, SuperframeInput, ZeroShotSegmentation


@dataclass
class OfflineConfig:
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    superframe: SuperframeConfig = field(default_factory=SuperframeConfig)
    ground: GroundSplitConfig = field(default_factory=lambda: GroundSplitConfig(sensor_height_m=0.0))
    ground_cluster: GroundClusterConfig = field(default_factory=GroundClusterConfig)
    view: str = "pseudo"  # "pseudo" | "bev" | "origin"
    cameras: int = 8
    width: int = 640
    height: int = 480
    rig_distance_m: float = 12.0
    rig_height_m: float = 6.0  # t
    rig_pitch_deg: float = 20.0  # alpha
    colour: PseudoColourConfig = field(default_factory=PseudoColourConfig)
    ceiling_id: int = CEILING_ID  # indoor (ground.indoor): the ceiling is one stuff segment (a ground-range id)


@dataclass
class LabelledFrame:
    frame_index: int
    labels: np.ndarray  # (N,) uint32, one per input point


class OfflineLabeler:
    """Streaming: ``push`` frames in order, get labelled frames back (a few frames later); ``flush`` at the end."""

    def __init__(self, config: OfflineConfig | None = None):
        self.config = config or OfflineConfig()
        self.space = LabelSpace()
        self.superframes = SuperframeBuilder(self.config.superframe)
        self.ground = GroundClusterer(self.config.ground_cluster)
        self.segmentation = ZeroShotSegmentation(self.config.pipeline, self.space.allocator())
        self._frames: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # xyz, ground ids, point_voxel
        self._stats: ColourStatistics | None = None
        g = self.config
        self._rig = PseudoCameraRig.build(RigGeometry(n_cameras=g.cameras, distance=g.rig_distance_m, width=g.width,
                                                      height=g.height), t=g.rig_height_m,
                                          alpha=np.deg2rad(g.rig_pitch_deg))

    def cameras(self) -> list[PinholeCamera]:
        g = self.config
        ground = ground_frame(np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), 0.0)
        if g.view == "bev":
            return [bev_rig(ground, width=g.width, image_height=g.height)]
        if g.view == "origin":
            return [origin_view_rig(np.eye(4) @ _lift(1.7), ground, g.width, g.height)]
        return self._rig.cameras(ground, g.rig_height_m, np.deg2rad(g.rig_pitch_deg))

    def push(self, frame_index: int, xyz: np.ndarray, intensity: np.ndarray, pose: np.ndarray) -> list[LabelledFrame]:
        xyz = np.asarray(xyz, dtype=np.float32)
        intensity = np.asarray(intensity, dtype=np.float32)
        kind = classify_ground(xyz, self.config.ground) if len(xyz) else np.zeros(0, np.uint8)
        is_ground = kind == POINT_GROUND
        ground_ids = np.zeros(len(xyz), dtype=np.uint32)
        if is_ground.any():
            ground_ids[is_ground] = self.ground.add_frame(transform_points(pose, xyz[is_ground]), intensity[is_ground])
        ground_ids[kind == POINT_CEILING] = self.config.ceiling_id
        self._frames[int(frame_index)] = (xyz, ground_ids, np.zeros(0, np.uint32))
        return self._segment(self.superframes.push(frame_index, pose, xyz, intensity, kind == 0))

    def flush(self) -> list[LabelledFrame]:
        out = self._segment(self.superframes.flush())
        return out + self._finish(self.segmentation.flush())

    def _segment(self, superframes: list[Superframe]) -> list[LabelledFrame]:
        out: list[LabelledFrame] = []
        for sf in superframes:
            xyz, ground_ids, _ = self._frames[sf.frame_index]
            self._frames[sf.frame_index] = (xyz, ground_ids, sf.centre_point_voxel)
            centres = sf.voxels.centres
            renders = [render_voxels(centres, sf.voxel_size_m, cam) for cam in self.cameras()]
            if sf.is_keyframe or self._stats is None:  # colour statistics fitted per keyframe batch
                self._stats = ColourStatistics.fit([sf.voxels.intensity], renders, self.config.colour)
            views = [RenderedView(_colour(r, sf.voxels.intensity, self._stats, self.config.colour), r.depth,
                                  r.voxel_index, cam.k, cam.pose)
                     for r, cam in zip(renders, self.cameras(), strict=True)]
            out += self._finish(self.segmentation.push(SuperframeInput(
                sf.frame_index, sf.is_keyframe, centres, sf.voxel_size_m, sf.pose, views, sf.voxels.count)))
        return out

    def _finish(self, finals: list) -> list[LabelledFrame]:
        out = []
        for final in finals:
            xyz, ground_ids, point_voxel = self._frames.pop(final.frame_index)
            labels = frame_point_labels(point_voxel, final.voxel_labels, ground_ids, xyz, space=self.space)
            out.append(LabelledFrame(final.frame_index, labels))
        return out


def _lift(height: float) -> np.ndarray:
    out = np.eye(4)
    out[2, 3] = height
    return out


def _colour(render: RenderResult, intensity: np.ndarray, stats: ColourStatistics, config: PseudoColourConfig
            ) -> np.ndarray:
    return pseudo_colour(render, intensity, stats, config)


def label_frames(frames: Iterable[tuple[int, np.ndarray, np.ndarray, np.ndarray]], config: OfflineConfig | None = None
                 ) -> Iterator[LabelledFrame]:
    """(frame_index, xyz base frame, intensity, pose 4x4) in order -> labelled frames in order."""
    labeler = OfflineLabeler(config)
    pending: dict[int, LabelledFrame] = {}
    expected: list[int] = []
    for frame_index, xyz, intensity, pose in frames:
        expected.append(int(frame_index))
        for done in labeler.push(frame_index, xyz, intensity, pose):
            pending[done.frame_index] = done
        while expected and expected[0] in pending:
            yield pending.pop(expected.pop(0))
    for done in labeler.flush():
        pending[done.frame_index] = done
    for index in expected:
        yield pending.pop(index)
