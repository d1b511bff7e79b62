"""SALT segmentation node: superframes + their pseudo-images + ground clusters ->
4D-consistent prompts -> promptable segmenter (weights-free watershed by default, or
SAM2) -> Algorithm 2, 4D NMS, smoothing -> /salt/labels on every point of every frame."""

from __future__ import annotations

import sys
import time
import traceback
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.node import Node

from salt_common.params import ParamSpec, declare_parameters
from salt_common.pointcloud import PointCloudError, field_as, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import as_u32, pose_msg_to_matrix, u32_array
from salt_common.ros_stage import (
    FAILED_FRAMES_KEY,
    StageEnd,
    StageReport,
    burst_qos,
    data_qos,
    median_ms,
    run_node,
)
from salt_common.wire import NO_VOXEL
from salt_msgs.msg import PointLabels, PseudoImage, Superframe
from salt_segmentation.fusion import FusionConfig
from salt_segmentation.label_space import fill_frame_voxels, frame_point_labels
from salt_segmentation.pipeline import PipelineConfig, RenderedView, SuperframeInput, ZeroShotSegmentation
from salt_segmentation.prompts import PromptConfig
from salt_segmentation.segmenters import Sam2Config, WatershedConfig

# Sam2Config fields -> the node's parameters (for the messages of Sam2Config.validate)
SAM2_PARAMS = {"image_size": "sam2_image_size_px", "chunk_frames": "sam2_chunk_frames"}

PARAMS = [
    ParamSpec("superframe_topic", "/salt/superframe", "superframes (voxels + point -> voxel map)"),
    ParamSpec("image_topic", "/salt/pseudo_image", "pseudo-images of the superframes"),
    ParamSpec("ground_topic", "/salt/ground_labels", "ground cluster ids per merged-cloud point"),
    ParamSpec("output_topic", "/salt/labels", "segment ids aligned with the merged /salt/scan cloud"),
    ParamSpec("backend", "watershed", "promptable segmenter: 'watershed' (weights-free) or 'sam2'",
              choices=("watershed", "sam2")),
    ParamSpec("sam2_checkpoint", "", "SAM2 checkpoint (.pt) for backend 'sam2'"),
    ParamSpec("sam2_model_config", "configs/sam2.1/sam2.1_hiera_t.yaml", "SAM2 model config"),
    ParamSpec("sam2_device", "cuda", "torch device for SAM2: cuda, cuda:N or cpu"),
    ParamSpec("sam2_devices", "", "SAM2 workers' devices, comma-separated and taken round-robin (e.g. "
              "'cuda:0,cuda:1' with workers 4); empty = sam2_device for every worker"),
    ParamSpec("sam2_bf16", True, "SAM2: bfloat16 autocast where the device supports it"),
    ParamSpec("sam2_chunk_frames", 0, "SAM2: frames per video state (0 = all frames of a batch at once); bounds "
              "memory on long batches", min_value=0, max_value=100000),
    ParamSpec("sam2_offload_video_to_cpu", False, "SAM2: keep the video frames in host memory (long videos)"),
    ParamSpec("sam2_offload_state_to_cpu", False, "SAM2: keep the inference state in host memory (long videos)"),
    ParamSpec("sam2_reverse", False, "SAM2: also propagate backwards from each prompt"),
    ParamSpec("sam2_image_size_px", 0, "SAM2 model input size (multiple of 16; 0 = the model's, 1024)",
              min_value=0, max_value=4096),
    ParamSpec("sam2_mask_threshold", 0.0, "SAM2: mask logits above this are the mask", min_value=-1e12,
              max_value=1e12),
    ParamSpec("sam2_random_weights", False, "SAM2 without a checkpoint, randomly initialised: plumbing tests "
              "only, the masks mean nothing"),
    ParamSpec("workers", 1, "segmenter worker processes (cameras in parallel)", min_value=1, max_value=64),
    ParamSpec("segmenter_threads", 1, "watershed: threads segmenting the cameras' images in parallel in this "
              "process (OpenCV and the compiled kernels release the GIL; same masks): for a machine with cores to "
              "spare", min_value=1, max_value=64),
    ParamSpec("fine_eps_m", 0.6, "fine DBSCAN eps, m", min_value=0.05, max_value=10.0),
    ParamSpec("fine_min_samples", 30, "fine DBSCAN min_samples (points)", min_value=1, max_value=100000),
    ParamSpec("coarse_eps_m", 1.2, "coarse DBSCAN eps, m", min_value=0.05, max_value=20.0),
    ParamSpec("coarse_min_samples", 50, "coarse DBSCAN min_samples (points)", min_value=1, max_value=100000),
    ParamSpec("use_3d_nms", True, "3D NMS on boxes (Algorithm 2)"),
    ParamSpec("nms_iou", 0.5, "3D NMS IoU threshold", min_value=0.0, max_value=1.0),
    ParamSpec("use_4d_nms", True, "4D NMS (Eq. ter)"),
    ParamSpec("psi_threshold", 0.7, "4D NMS temporal equivalence ratio threshold", min_value=0.0, max_value=1.0),
    ParamSpec("use_smoothing", True, "inter-frame smoothing"),
    ParamSpec("smoothing_distance_m", 2.0, "smoothing: largest box-centre distance, m", min_value=0.0,
              max_value=100.0),
    ParamSpec("smoothing_size_ratio", 0.8, "smoothing: smallest per-axis box size ratio", min_value=0.0,
              max_value=1.0),
    ParamSpec("dbscan_backend", "grid", "prompt clustering: 'grid' (numba, ~5x faster) or 'sklearn'; the same "
              "core points, noise and numbering", choices=("grid", "sklearn")),
    ParamSpec("fill_unlabelled_voxels", True, "a frame's voxels no segment reached take the id of the nearest "
              "labelled voxel of the frame (false: they keep the one 'unsegmented object' id)"),
    ParamSpec("window_frames", 10, "frames after which a frame's labels are final (latency; state older "
              "than this is dropped)", min_value=1, max_value=1000),
    ParamSpec("end_timeout_s", 120.0, "after the end of stream, how long to wait for inputs in flight, s",
              min_value=0.0, max_value=86400.0),
]


@dataclass
class FrameMeta:
    """What the labels of a frame need once the pipeline has finished it."""

    header: object  # std_msgs/Header of the centre frame
    frame_index: int
    point_voxel: np.ndarray
    ground: np.ndarray
    centres: np.ndarray  # superframe voxel centres: unlabelled voxels take their nearest labelled one


class SegmentationNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("segmentation", **node_kwargs)
        p = self.params = declare_parameters(self, PARAMS)
        if p["backend"] == "sam2" and not p["sam2_checkpoint"] and not p["sam2_random_weights"]:
            raise ValueError("parameter 'segmentation.sam2_checkpoint' is empty: backend 'sam2' needs a "
                             "checkpoint (no weights ship or download here); use backend 'watershed' without one")
        segmenter = (Sam2Config(
            checkpoint=p["sam2_checkpoint"] or None, model_config=p["sam2_model_config"], device=p["sam2_device"],
            bf16=p["sam2_bf16"], chunk_frames=p["sam2_chunk_frames"],
            offload_video_to_cpu=p["sam2_offload_video_to_cpu"], offload_state_to_cpu=p["sam2_offload_state_to_cpu"],
            reverse=p["sam2_reverse"], image_size=p["sam2_image_size_px"] or None,
            mask_threshold=p["sam2_mask_threshold"], allow_random_weights=p["sam2_random_weights"])
            if p["backend"] == "sam2" else WatershedConfig())
        if isinstance(segmenter, Sam2Config):
            try:
                segmenter.validate()  # the config's own checks, reported with the ROS parameter's name
            except ValueError as error:
                name = SAM2_PARAMS.get(str(error).split("=", 1)[0], "sam2_*")
                raise ValueError(f"parameter 'segmentation.{name}': {error}") from None
        self.pipeline = ZeroShotSegmentation(PipelineConfig(
            prompts=PromptConfig(fine_eps_m=p["fine_eps_m"], fine_min_samples=p["fine_min_samples"],
                                 coarse_eps_m=p["coarse_eps_m"], coarse_min_samples=p["coarse_min_samples"],
                                 dbscan_backend=p["dbscan_backend"]),
            fusion=FusionConfig(use_3d_nms=p["use_3d_nms"], nms_iou=p["nms_iou"], use_4d_nms=p["use_4d_nms"],
                                psi_threshold=p["psi_threshold"], use_smoothing=p["use_smoothing"],
                                smoothing_distance_m=p["smoothing_distance_m"],
                                smoothing_size_ratio=p["smoothing_size_ratio"], window_frames=p["window_frames"]),
            segmenter=segmenter, workers=p["workers"], threads=p["segmenter_threads"],
            devices=tuple(d.strip() for d in p["sam2_devices"].split(",") if d.strip())))
        self.superframes: dict[int, Superframe] = {}
        self.views: dict[int, dict[int, PseudoImage]] = {}
        self.ground: dict[int, PointLabels] = {}
        self.next_frame = 0  # superframes enter the pipeline in frame order
        self.frames_out = 0
        self.stage_ms: list[float] = []
        self.io_seconds = {"messages_in": 0.0, "labels_out": 0.0}
        self.failed_frames: set[int] = set()  # frames whose segmentation raised: fallback labels sent
        self.pub = self.create_publisher(PointLabels, p["output_topic"], data_qos())
        inputs = ((p["superframe_topic"], Superframe, self.on_superframe),
                  (p["image_topic"], PseudoImage, self.on_image),
                  (p["ground_topic"], PointLabels, self.on_ground))
        for topic, msg_type, callback in inputs:
            qos = burst_qos() if msg_type is PseudoImage else data_qos(64)  # 8 images per frame: keep-all
            self.create_subscription(msg_type, topic, callback, qos)
        self.end = StageEnd(self, [topic for topic, _, _ in inputs], p["output_topic"], p["end_timeout_s"],
                            self.finish)

    # --- joining the three inputs by frame index -----------------------------------------
    def on_superframe(self, msg: Superframe) -> None:
        self.end.count(self.params["superframe_topic"])
        self.superframes[msg.frame_index] = msg
        self._advance()

    def on_image(self, msg: PseudoImage) -> None:
        self.end.count(self.params["image_topic"])
        self.views.setdefault(msg.frame_index, {})[msg.camera_index] = msg
        self._advance()

    def on_ground(self, msg: PointLabels) -> None:
        self.end.count(self.params["ground_topic"])
        self.ground[msg.frame_index] = msg
        self._advance()

    def _images_wanted(self, index: int) -> int | None:
        """Pseudo-images the frame has (every PseudoImage says how many were rendered: no parameter of
        this node must agree with the renderer's), None before the first of them arrived."""
        images = self.views.get(index)
        return max(1, *(int(image.camera_count) for image in images.values())) if images else None

    def _ready(self, index: int) -> bool:
        wanted = self._images_wanted(index)
        return (index in self.superframes and index in self.ground and wanted is not None
                and len(self.views[index]) >= wanted)

    def _advance(self, final: bool = False) -> None:
        while self._ready(self.next_frame) or (final and self._any_left()):
            index = self.next_frame
            self.next_frame += 1
            if not self._ready(index):
                if index in self.superframes or index in self.ground:
                    images = f"{len(self.views.get(index, {}))} of {self._images_wanted(index) or '?'} images"
                    self.get_logger().error(f"frame {index}: inputs incomplete at the end of stream "
                                            f"(superframe {index in self.superframes}, ground {index in self.ground}, "
                                            f"{images})")
                    self._publish_fallback(index)
                continue
            started = time.perf_counter()
            superframe, ground = self.superframes[index], self.ground[index]
            try:
                frame = self._input(index)
                converted = time.perf_counter()
                finals = self.pipeline.push(frame)
            except Exception as error:  # one frame's failure must not end a long run
                self.failed_frames.add(index)
                self.get_logger().error(f"frame {index}: segmentation failed ({type(error).__name__}: {error}); its "
                                        f"objects are labelled 0, its ground clusters kept\n{traceback.format_exc()}")
                for inputs in (self.superframes, self.ground, self.views):
                    inputs.pop(index, None)  # whatever _input had not taken yet
                self._send(self._fallback_labels(superframe, ground), ground.header, index)
                continue
            pushed = time.perf_counter()
            self._publish(finals)
            done = time.perf_counter()
            self.io_seconds["messages_in"] += converted - started
            self.io_seconds["labels_out"] += done - pushed
            self.stage_ms.append((done - started) * 1e3)

    def _any_left(self) -> bool:
        return bool(self.superframes or self.ground) and self.next_frame <= max(
            list(self.superframes) + list(self.ground), default=-1)

    def _input(self, index: int) -> SuperframeInput:
        superframe = self.superframes.pop(index)
        images = self.views.pop(index)
        ground = self.ground.pop(index)
        topic = self.params["superframe_topic"]
        try:
            voxels = pointcloud2_to_array(superframe.voxels, topic)
            centres = xyz_of(voxels, topic).astype(np.float64)
            counts = field_as(voxels, "count", np.float64, topic) if "count" in voxels.dtype.names else None
        except PointCloudError as error:
            self.get_logger().error(f"frame {index}: {error}; no object voxels")
            centres, counts = np.zeros((0, 3)), None
        views = []
        for camera in sorted(images):
            image = images[camera]
            h, w = int(image.rgb.height), int(image.rgb.width)
            views.append(RenderedView(
                rgb=np.frombuffer(image.rgb.data, np.uint8).reshape(h, w, 3),
                depth=np.frombuffer(image.depth_m, np.float32).reshape(h, w),
                voxel_index=as_u32(image.voxel_index).reshape(h, w),
                k=np.asarray(image.k, dtype=np.float64).reshape(3, 3),
                pose=pose_msg_to_matrix(image.camera_pose)))
        meta = FrameMeta(superframe.header, index, as_u32(superframe.point_voxel).copy(), as_u32(ground.labels).copy(),
                         centres)
        return SuperframeInput(frame_index=index, is_keyframe=bool(superframe.is_keyframe), centres=centres,
                               voxel_size=float(superframe.voxel_size_m), pose=pose_msg_to_matrix(superframe.pose),
                               views=views, counts=counts, meta=meta)

    # --- output -----------------------------------------------------------------------
    def _publish(self, finals) -> None:
        for final in finals:
            if final.frame_index in self.failed_frames:
                continue  # its fallback labels went out when it failed
            meta: FrameMeta = final.meta
            voxel_labels = final.voxel_labels
            if self.params["fill_unlabelled_voxels"]:
                voxel_labels = fill_frame_voxels(meta.point_voxel, voxel_labels, meta.centres)
            labels = frame_point_labels(meta.point_voxel, voxel_labels, meta.ground)
            self._send(labels, meta.header, meta.frame_index)

    def _publish_fallback(self, index: int) -> None:
        """A frame whose inputs never all arrived still gets labels: its ground ids, objects 0."""
        superframe, ground = self.superframes.pop(index, None), self.ground.pop(index, None)
        self.views.pop(index, None)
        if superframe is None and ground is None:
            return
        self._send(self._fallback_labels(superframe, ground),
                   ground.header if ground is not None else superframe.header, index)

    @staticmethod
    def _fallback_labels(superframe: Superframe | None, ground: PointLabels | None) -> np.ndarray:
        n = len(ground.labels) if ground is not None else len(superframe.point_voxel)
        labels = as_u32(ground.labels).copy() if ground is not None else np.zeros(n, np.uint32)
        if superframe is not None and len(superframe.point_voxel) == n:
            labels[as_u32(superframe.point_voxel) != NO_VOXEL] = 0
        return labels

    def _send(self, labels: np.ndarray, header: object, index: int) -> None:
        out = PointLabels()
        out.header = header
        out.frame_index = int(index)
        out.source_topic = "/salt/scan"
        out.source_stamp = out.header.stamp
        out.encoding = "segment_id"
        out.labels = u32_array(labels)
        self.pub.publish(out)
        self.frames_out += 1

    # --- end of stream ----------------------------------------------------------------
    def finish(self) -> StageReport:
        self._advance(final=True)  # frames whose inputs never all arrived get fallback labels
        self._publish(self.pipeline.flush())
        frames = max(self.frames_out, 1)
        steps = {**{k: round(1e3 * v / frames, 1) for k, v in self.io_seconds.items()},
                 **self.pipeline.step_ms_per_frame()}
        failed = (f"; segmentation FAILED on {len(self.failed_frames)} frames (objects 0 there): "
                  f"{sorted(self.failed_frames)[:20]}") if self.failed_frames else ""
        return StageReport(self.frames_out, f"end of stream after {self.frames_out} frames{failed}; median "
                           f"{median_ms(self.stage_ms):.1f} ms/frame (pipeline: {self.pipeline.stats}; mean ms/frame "
                           f"per step: {steps})", self.stage_ms,
                           extra_counts={FAILED_FRAMES_KEY: len(self.failed_frames)})


def main(argv: list[str] | None = None) -> int:
    return run_node(SegmentationNode, argv)


if __name__ == "__main__":
    sys.exit(main())
