"""SALT segmentation node: superframes + their pseudo-images + ground clusters ->
4D-consistent prompts -> promptable segmenter (weights-free watershed by default, or
SAM2) -> Algorithm 2, 4D NMS, smoothing -> /salt/labels on every point of every frame."""

from __future__ import annotations

import sys
import time
import traceback
from typing import Any

import numpy as np
from rclpy.node import Node

from salt_common import topics as graph_topics
from salt_common.config import param_specs
from salt_common.params import ParamSpec, declare_parameters
from salt_common.pointcloud import PointCloudError, field_as, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import as_u32, pose_msg_to_matrix, u32_array
from salt_common.ros_stage import (
    StageEnd,
    StageReport,
    burst_qos,
    data_qos,
    median_ms,
    run_node,
)
from salt_msgs.msg import PointLabels, PseudoImage, StreamEnd, Superframe
from salt_segmentation.pipeline import PipelineConfig, RenderedView, SuperframeInput
from salt_segmentation.segmentation_stage import FrameMeta, SegmentationStage, fallback_labels, pipeline_config

# the node's own parameters; the stage's come from PipelineConfig's knobs (param_specs)
NODE_PARAMS = [
    ParamSpec("superframe_topic", graph_topics.SUPERFRAME, "superframes (voxels + point -> voxel map)"),
    ParamSpec("image_topic", graph_topics.PSEUDO_IMAGE, "pseudo-images of the superframes"),
    ParamSpec("ground_topic", graph_topics.GROUND_LABELS, "ground cluster ids per merged-cloud point"),
    ParamSpec("output_topic", graph_topics.LABELS, "segment ids aligned with the merged /salt/scan cloud"),
    ParamSpec("fill_unlabelled_voxels", True, "a frame's voxels no segment reached take the id of the nearest "
              "labelled voxel of the frame (false: they keep the one 'unsegmented object' id)"),
    ParamSpec("end_timeout_s", 120.0, "after the end of stream, how long to wait for inputs in flight, s",
              min_value=0.0, max_value=86400.0),
]
PARAMS = NODE_PARAMS + param_specs(PipelineConfig)


class SegmentationNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("segmentation", **node_kwargs)
        p = self.params = declare_parameters(self, PARAMS)
        self.stage = SegmentationStage(pipeline_config(p, self.get_name()), p["fill_unlabelled_voxels"])
        self.pipeline = self.stage.pipeline
        self.superframes: dict[int, Superframe] = {}
        self.views: dict[int, dict[int, PseudoImage]] = {}
        self.ground: dict[int, PointLabels] = {}
        self.next_frame = 0  # superframes enter the pipeline in frame order
        self.frames_out = 0
        self.stage_ms: list[float] = []
        self.io_seconds = {"messages_in": 0.0, "labels_out": 0.0}
        self.failed_frames = self.stage.failed_frames  # frames whose segmentation raised: fallback labels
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
                self.stage.mark_failed(index)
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
        for frame in self.stage.labelled(finals):
            self._send(frame.labels, frame.header, frame.frame_index)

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
        return fallback_labels(as_u32(superframe.point_voxel) if superframe is not None else None,
                               as_u32(ground.labels) if ground is not None else None)

    def _send(self, labels: np.ndarray, header: object, index: int) -> None:
        out = PointLabels()
        out.header = header
        out.frame_index = int(index)
        out.source_topic = graph_topics.SCAN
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
                           extra_counts={StreamEnd.FAILED_FRAMES: len(self.failed_frames)})


def main(argv: list[str] | None = None) -> int:
    return run_node(SegmentationNode, argv)


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["NODE_PARAMS", "PARAMS", "SegmentationNode", "main", "pipeline_config"]
