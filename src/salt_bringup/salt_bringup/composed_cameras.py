"""The camera stage in `salt label --composed` and `--profile live` (salt_camera.CameraStage): each frame's
labels refined by the images matched to it before the writer writes them, and run.json's account of
which cameras each frame used."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from salt_aggregation.odometry_stage import OdometryFrame
from salt_bringup.composed_writer import StageClock
from salt_common.params import values_from_mapping
from salt_common.pointcloud import xyz_of

__all__ = ["CameraWriter", "camera_stage", "merge_camera_report", "record_cameras"]


def camera_stage(params: dict, live_transforms: Any = None) -> Any:
    """The camera stage of the merged parameters' ``camera`` section (None: no camera chosen)."""
    section = params.get("camera") or {}
    if not [t for t in section.get("image_topics", [""]) if t]:
        return None
    from salt_camera.camera_params import PARAMS, camera_stage_from_values

    wiring = frozenset({"ready_links"})  # DDS matching of the graph's camera node: nothing to wire in one process
    return camera_stage_from_values(values_from_mapping(PARAMS, section, "camera", wiring), live_transforms)


class CameraWriter:
    """A writer (ComposedWriter, or label_frames' LabelCollector) whose frames the cameras refine first."""

    def __init__(self, writer: Any, cameras: Any, clock: StageClock) -> None:
        self.writer, self.cameras, self.clock = writer, cameras, clock

    def __getattr__(self, name: str) -> Any:
        return getattr(self.writer, name)

    def refine(self, frame: OdometryFrame, labels: np.ndarray) -> np.ndarray:
        xyz = np.asarray(xyz_of(frame.points), dtype=np.float64)
        return self.clock.timed("camera", self.cameras.refine, frame.frame_index, frame.stamp_ns, xyz, frame.pose,
                                labels)

    def write_frame(self, frame: OdometryFrame, labels: np.ndarray) -> None:
        self.writer.write_frame(frame, self.refine(frame, labels))

    def _problems(self) -> None:
        problems = getattr(self.writer, "problems", None)
        if problems is not None:
            problems.extend(f"camera: {problem}" for problem in self.cameras.problems)
            self.cameras.problems.clear()

    def finish(self, frames_in: int, clock: StageClock) -> None:
        self._problems()
        self.writer.finish(frames_in, clock)

    def interrupt(self, frames_in: int, clock: StageClock) -> None:
        self._problems()
        self.writer.interrupt(frames_in, clock)


def record_cameras(run_dir: Path | None, report: dict | None) -> None:
    """run.json: the cameras (topics, frames each was used for, the stage's median ms), their problems and,
    per frame, the image topics whose images refined its labels (``report``: ``CameraStage.summary()`` with
    ``cameras_of_frame``, as the composed stage gives it or the camera node left it in camera.json)."""
    if report is None or run_dir is None or not (Path(run_dir) / "run.json").exists():
        return
    from salt_bringup.writer_core import write_run_summary

    path = Path(run_dir) / "run.json"
    summary = json.loads(path.read_text())
    by_frame = {int(index): used for index, used in report.get("cameras_of_frame", {}).items()}
    summary.update({key: report[key] for key in ("cameras", "camera_ms_median", "dark_frames") if key in report})
    summary["problems"] = [*summary.get("problems", []), *(f"camera: {p}" for p in report.get("problems", []))]
    for frame in summary.get("frames") or []:
        frame["cameras"] = by_frame.get(frame.get("frame"), [])
    write_run_summary(path, summary)


def merge_camera_report(run_dir: Path) -> None:
    """The camera node's camera.json into run.json (the graph's run; composed runs write run.json directly)."""
    from salt_camera.camera_params import CAMERA_REPORT

    path = Path(run_dir) / CAMERA_REPORT
    if path.exists():
        record_cameras(run_dir, json.loads(path.read_text()))
        path.unlink()
