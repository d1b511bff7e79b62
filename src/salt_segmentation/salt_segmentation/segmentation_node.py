"""SALT segmentation node: superframes + their pseudo-images + ground clusters ->
4D-consistent prompts -> promptable segmenter (weights-free watershed by default, or
SAM2) -> Algorithm 2, 4D NMS, smoothing -> /salt/labels on every point of every frame."""

from __future__ import annotations

import sys
import time
import traceback
from typing import Any

import numpy as np

from salt_common import topics as graph_topics
from salt_common.config import param_specs
from salt_common.join_stage import JoinedFrame, JoinInput, JoinStageNode
from salt_common.params import ParamSpec
from salt_common.pointcloud import PointCloudError, field_as, pointcloud2_to_array, xyz_of
from salt_common.ros_msgs import as_u32, pose_msg_to_matrix
from salt_common.ros_stage import median_ms, point_labels, run_node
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


class SegmentationNode(JoinStageNode):
    output_type = PointLabels

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("segmentation", PARAMS, **node_kwargs)
        p = self.params
        self.stage = SegmentationStage(pipeline_config(p, self.get_name()), p["fill_unlabelled_voxels"])
        self.pipeline = self.stage.pipeline
        self.io_seconds = {"messages_in": 0.0, "labels_out": 0.0}
        self.failed_frames = self.stage.failed_frames  # frames whose segmentation raised: fallback labels
        self.topics = {"superframe": p["superframe_topic"], "image": p["image_topic"], "ground": p["ground_topic"]}
        # every PseudoImage says how many were rendered: no parameter of this node must agree with the renderer's
        self.connect_inputs([JoinInput(self.topics["superframe"], Superframe),
                             JoinInput(self.topics["image"], PseudoImage, per_frame=lambda msg: msg.camera_count,
                                       key=lambda msg: msg.camera_index, burst=True),
                             JoinInput(self.topics["ground"], PointLabels)])

    # --- the three inputs, joined by frame index (JoinStageNode) ---------------------------
    def on_superframe(self, msg: Superframe) -> None:
        self.receive(self.topics["superframe"], msg)

    def on_image(self, msg: PseudoImage) -> None:
        self.receive(self.topics["image"], msg)

    def on_ground(self, msg: PointLabels) -> None:
        self.receive(self.topics["ground"], msg)

    def process(self, frame: JoinedFrame) -> list[PointLabels] | None:
        started = time.perf_counter()
        superframe, ground = frame.one(self.topics["superframe"]), frame.one(self.topics["ground"])
        try:
            pushed_in = self._input(frame.index, superframe, frame.parts[self.topics["image"]], ground)
            converted = time.perf_counter()
            finals = self.pipeline.push(pushed_in)
        except Exception as error:  # one frame's failure must not end a long run
            self.stage.mark_failed(frame.index)
            self.get_logger().error(f"frame {frame.index}: segmentation failed ({type(error).__name__}: {error}); "
                                    f"its objects are labelled 0, its ground clusters kept\n{traceback.format_exc()}")
            self._send(self._fallback_labels(superframe, ground), ground.header, frame.index)
            return None  # not timed
        pushed = time.perf_counter()
        self._publish_finals(finals)
        self.io_seconds["messages_in"] += converted - started
        self.io_seconds["labels_out"] += time.perf_counter() - pushed
        return []  # sent by _publish_finals

    def incomplete(self, frame: JoinedFrame) -> tuple[list[PointLabels], str]:
        """A frame whose inputs never all arrived still gets labels: its ground ids, objects 0."""
        superframe, ground = frame.one(self.topics["superframe"]), frame.one(self.topics["ground"])
        if superframe is None and ground is None:
            return [], "nothing to label it from"
        self._send(self._fallback_labels(superframe, ground),
                   ground.header if ground is not None else superframe.header, frame.index)
        return [], "labelled with its ground cluster ids, objects 0"

    def _input(self, index: int, superframe: Superframe, images: list[PseudoImage],
               ground: PointLabels) -> SuperframeInput:
        topic = self.topics["superframe"]
        try:
            voxels = pointcloud2_to_array(superframe.voxels, topic)
            centres = xyz_of(voxels, topic).astype(np.float64)
            counts = field_as(voxels, "count", np.float64, topic) if "count" in voxels.dtype.names else None
        except PointCloudError as error:
            self.get_logger().error(f"frame {index}: {error}; no object voxels")
            centres, counts = np.zeros((0, 3)), None
        views = []
        for image in images:  # in camera order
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
    def _publish_finals(self, finals) -> None:
        for frame in self.stage.labelled(finals):
            self._send(frame.labels, frame.header, frame.frame_index)

    @staticmethod
    def _fallback_labels(superframe: Superframe | None, ground: PointLabels | None) -> np.ndarray:
        return fallback_labels(as_u32(superframe.point_voxel) if superframe is not None else None,
                               as_u32(ground.labels) if ground is not None else None)

    def _send(self, labels: np.ndarray, header: object, index: int) -> None:
        self.send(point_labels(header, index, graph_topics.SCAN, labels))

    # --- end of stream ----------------------------------------------------------------
    def flush(self) -> list[PointLabels]:
        self._publish_finals(self.pipeline.flush())
        return []  # sent by _publish_finals

    def extra_counts(self) -> dict[str, int]:
        return {StreamEnd.FAILED_FRAMES: len(self.failed_frames)}

    def summary(self) -> str:
        frames = max(self.published, 1)
        steps = {**{k: round(1e3 * v / frames, 1) for k, v in self.io_seconds.items()},
                 **self.pipeline.step_ms_per_frame()}
        failed = (f"; segmentation FAILED on {len(self.failed_frames)} frames (objects 0 there): "
                  f"{sorted(self.failed_frames)[:20]}") if self.failed_frames else ""
        return (f"end of stream after {self.published} frames{failed}; median {median_ms(self.stage_ms):.1f} "
                f"ms/frame (pipeline: {self.pipeline.stats}; mean ms/frame per step: {steps})")


def main(argv: list[str] | None = None) -> int:
    return run_node(SegmentationNode, argv)


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["NODE_PARAMS", "PARAMS", "SegmentationNode", "main", "pipeline_config"]
