"""The threads of `salt label --composed`: segmentation, and the writer (with the point labels of each
finished frame), each on a thread of its own.

While the segmentation works on frame t and the writer writes frame t - 1, the caller's thread (odometry,
ground, superframes, pseudo-cameras) works on the next frames: the compiled kernels release the GIL, so
the stages overlap as the graph's processes do. Each stage stays on one thread and sees its frames in
order, so the labels are the same as one stage after the other. Frames go over bounded queues: the
frames in memory stay bounded, and a thread that fails is told to the caller at its next hand-over.
"""

from __future__ import annotations

import queue
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from salt_aggregation.odometry_stage import OdometryFrame
from salt_bringup.composed_writer import StageClock
from salt_segmentation.pipeline import SuperframeInput
from salt_segmentation.segmentation_stage import FrameMeta, LabelledFrame, SegmentationStage, fallback_labels

__all__ = ["BackHalf", "EndOfFrames", "FinishedFrames", "StageThread"]


@dataclass(frozen=True)
class EndOfFrames:
    frames_in: int  # frames the odometry formed: what run.json's frames_in says


@dataclass(frozen=True)
class FinishedFrames:
    """Frames the pipeline finished: their point labels (nearest-voxel fill, ground ids) are made on the
    writer's thread, so the segmentation's goes on with the next superframe."""

    finals: list[Any]


class StageThread:
    """``handle(item)`` for every item handed over, in order, on a thread of its own; ``EndOfFrames`` ends it."""

    def __init__(self, name: str, handle: Callable[[Any], None], depth: int = 4) -> None:
        self.name = name
        self.handle = handle
        self.queue: queue.Queue = queue.Queue(maxsize=depth)
        self.failure: BaseException | None = None
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"composed-{name}", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def check(self) -> None:
        if self.failure is not None:
            raise RuntimeError(f"composed {self.name} failed: {self.failure}") from self.failure

    def hand_over(self, item: Any) -> None:
        while True:
            self.check()
            try:
                self.queue.put(item, timeout=0.5)
                return
            except queue.Full:
                continue

    def join(self) -> None:
        self.thread.join()
        self.check()

    def stop(self) -> None:
        self.stopping.set()
        self.thread.join(timeout=60.0)

    def _run(self) -> None:
        try:
            while not self.stopping.is_set():
                try:
                    item = self.queue.get(timeout=0.5)
                except queue.Empty:
                    continue
                self.handle(item)
                if isinstance(item, EndOfFrames):
                    return
        except BaseException as error:  # told to the caller at its next hand-over
            self.failure = error


class BackHalf:
    """Segmentation, then the writer (a ComposedWriter, or label_frames' LabelCollector), one thread each."""

    def __init__(self, segmentation: SegmentationStage, writer: Any, clock: StageClock) -> None:
        self.segmentation, self.writer, self.clock = segmentation, writer, clock
        self.frames: dict[int, OdometryFrame] = {}  # until written (only the writer thread touches it)
        self.segment_thread = StageThread("segmentation", self._segment_item)
        self.write_thread = StageThread("writer", self._write_item)

    def start(self) -> None:
        self.write_thread.start()
        self.segment_thread.start()

    def hand_over(self, item: OdometryFrame | SuperframeInput) -> None:
        """An OdometryFrame goes to the writer (it waits there for its labels), a SuperframeInput to the
        segmentation."""
        self.write_thread.check()
        (self.write_thread if isinstance(item, OdometryFrame) else self.segment_thread).hand_over(item)

    def finish(self, frames_in: int) -> None:
        """The pipeline's tail, the last frames, then run.json."""
        self.segment_thread.hand_over(EndOfFrames(frames_in))
        self.segment_thread.join()
        self.write_thread.join()

    def stop(self) -> None:
        self.segment_thread.stop()
        self.write_thread.stop()

    def _segment_item(self, item: SuperframeInput | EndOfFrames) -> None:
        if isinstance(item, EndOfFrames):
            self.write_thread.hand_over(FinishedFrames(self.clock.timed("segmentation",
                                                                        self.segmentation.pipeline.flush)))
            self.write_thread.hand_over(item)
        else:
            self.write_thread.hand_over(self.clock.timed("segmentation", self._segment, item))

    def _segment(self, frame: SuperframeInput) -> FinishedFrames | LabelledFrame:
        try:
            return FinishedFrames(self.segmentation.pipeline.push(frame))
        except Exception as error:  # one frame's failure must not end a long run (as the node does)
            self.segmentation.mark_failed(frame.frame_index)  # before any later item reaches the writer
            print(f"salt label: segmentation: frame {frame.frame_index}: failed ({type(error).__name__}: {error}); "
                  "its objects are labelled 0, its ground clusters kept", file=sys.stderr)
            meta: FrameMeta = frame.meta
            return LabelledFrame(meta.frame_index, meta.header, fallback_labels(meta.point_voxel, meta.ground))

    def _write_item(self, item: OdometryFrame | FinishedFrames | LabelledFrame | EndOfFrames) -> None:
        if isinstance(item, OdometryFrame):
            self.frames[item.frame_index] = item
        elif isinstance(item, FinishedFrames):
            for frame in self.clock.timed("writer", self.segmentation.labelled, item.finals):
                self._write(frame)
        elif isinstance(item, LabelledFrame):
            self._write(item)
        else:
            self.writer.finish(item.frames_in, self.clock)

    def _write(self, frame: LabelledFrame) -> None:
        self.clock.timed("writer", self.writer.write_frame, self.frames.pop(frame.frame_index), frame.labels)
