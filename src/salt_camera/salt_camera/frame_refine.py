"""The camera stage of one frame, composed from the cores: segment each image, associate the points,
refine the LiDAR-only labels (what a graph node calls per scan; no ROS here).

With several cameras a point seen by more than one takes the image segment of the camera it is nearest
to (smallest depth); image segment ids are offset per camera so that they never collide.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from salt_common.config import check_knobs, knob
from salt_common.wire import OBJECT_ID_BASE
from salt_segmentation.sam2_backend import Sam2Config

from .association import associate, point_segments, point_values, visible_bounds
from .camera_model import CameraModel
from .image_segments import ImageSegmentConfig, image_lab, segment_lab
from .prompted_segments import PromptConfig, prompted_image_segments
from .refine import RefineConfig, RefineStats, refine_labels

if TYPE_CHECKING:
    from salt_segmentation.segmenter_base import Segmenter

SEGMENTERS = ("felzenszwalb", "sam2")

__all__ = ["CameraStageConfig", "CameraStageResult", "CameraView", "label_with_cameras", "make_image_segmenter"]


@dataclass
class CameraView:
    """One camera image of the frame: the image (HxWx3 uint8), its model and the LiDAR -> camera transform."""

    image: np.ndarray
    model: CameraModel
    T_cam_from_lidar: np.ndarray
    bgr: bool = False  # channel order of ``image`` (cv2.imread gives BGR)


@dataclass
class CameraStageConfig:
    """The camera stage's knobs (ROS: ``camera.<name>``)."""

    segmenter: str = knob("felzenszwalb", "the images' segments: 'felzenszwalb' (weights-free, colour edges) or "
                          "'sam2' (camera.sam2.checkpoint; prompted by the LiDAR segments seen in the image)",
                          choices=SEGMENTERS)
    segments: ImageSegmentConfig = field(default_factory=ImageSegmentConfig)
    sam2: Sam2Config = field(default_factory=Sam2Config)
    prompts: PromptConfig = field(default_factory=PromptConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    depth_tolerance_m: float = knob(0.5, "a point is visible within this depth of the nearest point of its "
                                    "depth-buffer cell (m; plus 5 % of the depth)", min_value=0.0, max_value=50.0)
    splat_px: int = knob(8, "radius over which a point hides the points behind it (px; 0: no occlusion test)",
                         min_value=0, max_value=256)
    crop_to_points: bool = knob(True, "segment only the image part the visible points cover (not the sky)")
    min_brightness: float = knob(20.0, "an image darker than this (mean luma of 0..255; a night image) is not used: "
                                 "its colours carry no border, the frame keeps its LiDAR labels", min_value=0.0,
                                 max_value=255.0)
    # the stream (salt_camera.camera_stage)
    stamp_tolerance_ms: float = knob(60.0, "an image serves the LiDAR frame nearest its stamp within this (ms)",
                                     min_value=0.0, max_value=10_000.0)
    keep_images_s: float = knob(20.0, "images are kept this long (s, by stamp) for their frame's labels",
                                min_value=0.1, max_value=600.0)
    stable_voxel_m: float = knob(0.4, "voxel of the world map that keeps camera-made ids stable over frames (m)",
                                 min_value=0.05, max_value=5.0)
    stable_min_share: float = knob(0.3, "a new segment takes an earlier camera-made id when this share of its "
                                   "voxels had it", min_value=0.0, max_value=1.0)

    def validate(self) -> None:
        check_knobs(self)
        if self.segmenter == "sam2":
            self.sam2.validate()


def make_image_segmenter(config: CameraStageConfig) -> Segmenter | None:
    """The promptable segmenter ``config.segmenter`` names (built once: SAM2 loads its checkpoint here, a
    missing one is a clear error), None for the weights-free default."""
    if config.segmenter != "sam2":
        return None
    import torch

    from salt_segmentation.sam2_backend import Sam2Segmenter

    devices = config.sam2.device_list or (config.sam2.device,)
    if any(device.startswith("cuda") for device in devices) and not torch.cuda.is_available():
        raise ValueError(f"camera.sam2.device {config.sam2.device!r}: no CUDA device on this machine; "
                         "set camera.sam2.device: cpu (slow) or run the camera node where a GPU is")
    return Sam2Segmenter(config.sam2)


@dataclass
class CameraStageResult:
    labels: np.ndarray  # (N,) uint32
    point_segment: np.ndarray  # (N,) int32, -1 where no camera sees the point
    stats: RefineStats
    ms: dict[str, float]  # associate, segment, refine, total (wall), cpu_total (this process's CPU time)


def label_with_cameras(points: np.ndarray, labels: np.ndarray, views: list[CameraView],
                       is_ground: np.ndarray | None = None, config: CameraStageConfig | None = None,
                       segmenter: Segmenter | None = None) -> CameraStageResult:
    """Refined labels of one scan (``points`` (N, 3) LiDAR frame, ``labels`` (N,) the LiDAR-only ids;
    ``is_ground`` default: the ids below OBJECT_ID_BASE). ``segmenter``: the promptable one for
    ``config.segmenter`` 'sam2' (default: built here, :func:`make_image_segmenter`; a stream builds it once)."""
    config = config or CameraStageConfig()
    if config.segmenter == "sam2" and segmenter is None:
        segmenter = make_image_segmenter(config)
    started, cpu_started = time.perf_counter(), time.process_time()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    labels = np.asarray(labels).astype(np.uint32, copy=False)
    if is_ground is None:
        is_ground = labels < OBJECT_ID_BASE
    n = pts.shape[0]
    point_segment = np.full(n, -1, dtype=np.int32)
    depth = np.full(n, np.inf, dtype=np.float32)
    # the points' image colours (CIE Lab at the segmenter's resolution) only for the knobs that use them
    wants_colour = config.refine.ground_colour_sigma > 0 or config.refine.ground_to_objects_m > 0
    colour = np.full((n, 3), np.nan, dtype=np.float32) if wants_colour else None
    ms = {"associate": 0.0, "segment": 0.0}
    # the segment image at the segmenter's (downsampled) resolution: point_segments scales the pixels
    segments_config = replace(config.segments, output_full_resolution=False)
    offset = 0
    for view in views:
        t0 = time.perf_counter()
        association = associate(pts, view.T_cam_from_lidar, view.model, depth_tolerance_m=config.depth_tolerance_m,
                                splat_px=config.splat_px)
        t1 = time.perf_counter()
        # only the part of the image the points cover is segmented, at the segmenter's resolution
        bounds = visible_bounds(association) if config.crop_to_points else None
        r0, r1, c0, c1 = bounds or (0, view.image.shape[0], 0, view.image.shape[1])
        crop = view.image[r0:r1, c0:c1]
        lab = image_lab(crop, segments_config, bgr=view.bgr) if colour is not None or segmenter is None else None
        if segmenter is None:
            image_segments = segment_lab(lab, segments_config)
        else:
            rgb = np.ascontiguousarray(crop[..., ::-1] if view.bgr else crop)
            image_segments = prompted_image_segments(rgb, association, labels, is_ground, (r0, r1, c0, c1),
                                                     segmenter, config.prompts)
        segs = point_segments(association, image_segments, (r0, r1, c0, c1))
        t2 = time.perf_counter()
        nearer = (segs >= 0) & (np.nan_to_num(association.depth_m, nan=np.inf) < depth)
        point_segment[nearer] = segs[nearer] + offset
        if colour is not None:
            colour[nearer] = point_values(association, lab, (r0, r1, c0, c1), fill=np.nan)[nearer]
        depth[nearer] = association.depth_m[nearer]
        offset += int(image_segments.max(initial=-1)) + 1
        ms["associate"] += 1e3 * (t1 - t0)
        ms["segment"] += 1e3 * (t2 - t1)
    t2 = time.perf_counter()
    stats = RefineStats()
    new = refine_labels(pts, labels, is_ground, point_segment, config.refine,
                        depth_m=np.where(np.isfinite(depth), depth, np.nan), stats=stats, point_colour=colour)
    ms["refine"] = 1e3 * (time.perf_counter() - t2)
    ms["total"] = 1e3 * (time.perf_counter() - started)
    ms["cpu_total"] = 1e3 * (time.process_time() - cpu_started)
    return CameraStageResult(labels=new, point_segment=point_segment, stats=stats, ms=ms)
