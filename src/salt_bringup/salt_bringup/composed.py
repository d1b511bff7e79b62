"""`salt label --composed`: the salt graph's stage cores chained in one process.

The same cores the nodes call (odometry_stage, ground_stages, SuperframeBuilder, PseudoCameraStage,
SegmentationStage, writer_core), built from the same merged parameters (salt.yaml < the bag's facts <
--params), run frame by frame in the graph's order; frames are handed over in memory, with no DDS and
no serialisation (like ROS 2 composition with intra-process communication). What a message would change
is reproduced where it changes a value (a pose goes over the wire as a quaternion), so the labels are
byte-identical to the multi-process graph's.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from salt_aggregation.imu_prior import GyroIntegrator
from salt_aggregation.merge import MERGED_DTYPE
from salt_aggregation.odometry import OdometryConfig
from salt_aggregation.odometry_stage import OdometryFrame, OdometryStage, parse_extrinsics
from salt_aggregation.superframe import Superframe, SuperframeBuilder, SuperframeConfig
from salt_aggregation.sync import FrameSynchroniser, PendingFrame
from salt_alignment.pictures import save_keyframe_picture
from salt_alignment.pseudo_camera import PseudoCameraConfig, PseudoCameraStage
from salt_bringup.composed_cameras import CameraWriter, camera_stage, record_cameras
from salt_bringup.composed_threads import BackHalf
from salt_bringup.composed_writer import ComposedWriter, StageClock
from salt_bringup.exit_status import ExitStatus
from salt_bringup.progress import ProgressBar
from salt_common.config import config_from_params
from salt_common.params import values_from_mapping
from salt_common.pointcloud import PointCloudError, field_as, xyz_of
from salt_common.transforms import matrix_to_quaternion, pose_to_matrix, xyzquat_to_matrix
from salt_common.wire import POINT_OBJECT
from salt_ground.ground_stages import GroundClusterStage, GroundSplitStage, split_config
from salt_segmentation.pipeline import RenderedView, SuperframeInput
from salt_segmentation.segmentation_stage import FrameMeta, LabelledFrame, SegmentationStage, pipeline_config

__all__ = ["ComposedGraph", "check_composed_options", "label_frames", "run_composed"]

IMU_TYPE = "sensor_msgs/msg/Imu"
# parameters `salt label` fills for the graph's wiring (DDS matching): nothing to wire in one process
WIRING_PARAMETERS = frozenset({"ready_links"})


def check_composed_options(graph: str, given: dict[str, Any], mode: str = "--composed") -> None:
    """--composed (and --profile live) run the salt graph from a bag in one process: refuse, by name, what they
    cannot do."""
    if graph != "salt":
        raise ValueError(f"{mode} runs the salt graph only, not '{graph}'")
    refused = [option for option, value in given.items() if value]
    if refused:
        raise ValueError(f"{mode} does not support {', '.join(refused)}: it runs every stage in this process, "
                         "in lockstep, as fast as they go (no DDS, no node processes)")


def wire_pose(matrix: np.ndarray) -> np.ndarray:
    """The pose as a geometry_msgs/Pose gives it back: translation and a quaternion (the graph's stages
    read their poses so, and the last bits of the rotation change)."""
    matrix = np.asarray(matrix, dtype=np.float64)
    return pose_to_matrix(tuple(float(v) for v in matrix[:3, 3]), matrix_to_quaternion(matrix[:3, :3]))


def node_values(params: dict, node: str, module: str) -> dict[str, Any]:
    """The validated parameters of ``node`` as its node declares them (``module.PARAMS``)."""
    import importlib

    specs = importlib.import_module(module).PARAMS
    return values_from_mapping(specs, params.get(node, {}), node, WIRING_PARAMETERS)


def odometry_stage(values: dict[str, Any]) -> OdometryStage:
    topics = list(values["lidar_topics"])
    gyro = None
    if values["imu_topic"]:
        quaternion = list(values["imu_orientation_in_base"])
        if len(quaternion) != 4:
            raise ValueError("parameter 'odometry.imu_orientation_in_base': expected 4 numbers "
                             f"[qx, qy, qz, qw], got {len(quaternion)}")
        gyro = GyroIntegrator(values["imu_max_gap_s"],
                              imu_to_base=xyzquat_to_matrix([0.0, 0.0, 0.0, *quaternion])[:3, :3])
    config = OdometryConfig(backend=values["odometry_backend"], max_range_m=values["max_range_m"],
                            min_range_m=values["min_range_m"], voxel_size_m=values["voxel_size_m"])
    return OdometryStage(topics, parse_extrinsics(topics, list(values["lidar_extrinsics"])), config,
                         list(values["intensity_scales"]), values["deskew_cloud"], gyro)


class ComposedGraph:
    """The salt graph's stages in one process: ``push_cloud`` / ``push_imu`` in bag order, then ``finish``."""

    def __init__(self, params: dict, out: Path | None) -> None:
        odometry = node_values(params, "odometry", "salt_aggregation.odometry_node")
        split = node_values(params, "ground_split", "salt_ground.ground_split_node")
        cluster = node_values(params, "ground_cluster", "salt_ground.ground_cluster_node")
        superframe = node_values(params, "superframe", "salt_aggregation.superframe_node")
        self.camera_values = node_values(params, "pseudo_camera", "salt_alignment.pseudo_camera_node")
        segmentation = node_values(params, "segmentation", "salt_segmentation.segmentation_node")
        writer = node_values(params, "writer", "salt_bringup.writer_node")
        self.imu_topic = odometry["imu_topic"]
        self.sync = FrameSynchroniser(list(odometry["lidar_topics"]), int(odometry["sync_tolerance_ms"] * 1e6),
                                      odometry["max_wait_s"], odometry["max_pending_frames"])
        self.odometry = odometry_stage(odometry)
        self.split = GroundSplitStage(split_config(split))
        self.cluster = GroundClusterStage(cluster["method"], cluster)
        superframe_config: SuperframeConfig = config_from_params(SuperframeConfig, superframe)
        superframe_config.validate()
        self.superframes = SuperframeBuilder(superframe_config)
        self.camera = PseudoCameraStage(config_from_params(PseudoCameraConfig, self.camera_values))
        self.clock = StageClock()
        # the run folder, or (out None: ``label_frames``) the labels kept in memory
        self.writer = ComposedWriter(out, writer, odometry) if out is not None else LabelCollector()
        self.frames_in = 0
        self.cameras = camera_stage(params)  # None without a camera (--cameras none, or the bag has none)
        writer_of_labels = self.writer if self.cameras is None else CameraWriter(self.writer, self.cameras, self.clock)
        self.back = BackHalf(SegmentationStage(pipeline_config(segmentation), segmentation["fill_unlabelled_voxels"]),
                             writer_of_labels, self.clock)
        self.ready: deque[PendingFrame] = deque()  # synchronised, waiting for the IMU samples up to their stamp
        self.ground_ids: dict[int, np.ndarray] = {}  # until segmented
        self.pictures = 0

    def start(self) -> None:
        self.back.start()

    def stop(self) -> None:
        """Interrupted: the back half stops after its current frame; run.json says what was written."""
        self.back.stop()
        self.writer.interrupt(self.frames_in, self.clock)

    # --- input ----------------------------------------------------------------------------
    mode = "--composed"

    def summary_note(self) -> str:
        """What the end-of-run line adds after the frames and seconds."""
        return ""

    def push_cloud(self, topic: str, stamp_ns: int, msg: Any, arrival_s: float | None = None) -> None:
        """A LiDAR cloud (``arrival_s``: when a paced replay handed it over; unused here)."""
        self.writer.count_input(topic)
        self.ready.extend(self.sync.add(topic, stamp_ns, msg, now_s=0.0))  # no wall time: nothing stalls
        self._run_ready(final=False)

    def push_camera(self, topic: str, msg: Any) -> None:
        """An image or CameraInfo of a chosen camera (kept for the frames whose labels are still to come)."""
        self.writer.count_input(topic)
        self.cameras.push(topic, msg)

    def push_imu(self, msg: Any) -> None:
        self.writer.count_input(self.imu_topic)
        if self.odometry.gyro is not None:
            rate = msg.angular_velocity
            self.odometry.gyro.add(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec),
                                   [rate.x, rate.y, rate.z])
        self._run_ready(final=False)

    def finish(self) -> None:
        """End of the bag: the frames still held, the stages' tails, then run.json."""
        self.ready.extend(self.sync.flush())
        self._run_ready(final=True)
        for warning in self.sync.unmatched:
            print(f"salt label: odometry: {warning}", file=sys.stderr)
        for superframe in self.clock.timed("superframe", self.superframes.flush):
            self._render(superframe)
        self.back.finish(self.frames_in)
        if self.cameras is not None:
            report = {**self.cameras.summary(), "cameras_of_frame": self.cameras.cameras_of_frame}
            record_cameras(getattr(self.writer, "run_dir", None), report)

    def _imu_complete(self, frame: PendingFrame) -> bool:
        """The odometry node holds a frame until an IMU sample at or after its stamp arrived (replays then
        give the same poses every time); in bag order that sample comes before any later frame's cloud."""
        gyro = self.odometry.gyro
        return gyro is None or self.odometry.previous_stamp_ns is None or gyro.complete_until(frame.stamp_ns)

    def _run_ready(self, final: bool) -> None:
        while self.ready and (final or self._imu_complete(self.ready[0])):
            self._run_frame(self.ready.popleft())

    # --- one frame through the stages -------------------------------------------------------
    def _run_frame(self, pending: PendingFrame) -> None:
        frame = self.clock.timed("odometry", self.odometry.push, pending)
        for warning in frame.warnings:
            print(f"salt label: odometry: {warning}", file=sys.stderr)
        self.push_frame(frame)

    def push_frame(self, frame: OdometryFrame) -> None:
        """One merged frame with its pose through the stages after the odometry (``label_frames`` gives
        frames in memory this way)."""
        self.frames_in += 1
        frame.pose = wire_pose(frame.pose)  # what every later stage reads from the Scan
        self.back.hand_over(frame)  # for the writer, once the frame's labels are done
        ground, problem = self.clock.timed("ground_split", self.split.push, frame.points)
        if problem:
            print(f"salt label: ground_split: frame {frame.frame_index}: {problem}", file=sys.stderr)
        self.ground_ids[frame.frame_index] = self.clock.timed(
            "ground_cluster", self.cluster.push, frame.points, ground, frame.pose)
        completed = self.clock.timed("superframe", self._superframes, frame, ground)
        for superframe in completed:
            self._render(superframe)

    def _superframes(self, frame: OdometryFrame, ground: np.ndarray) -> list[Superframe]:
        try:
            xyz = xyz_of(frame.points)
            intensity = field_as(frame.points, "intensity", np.float32)
            return self.superframes.push(frame.frame_index, frame.pose, xyz, intensity, ground == POINT_OBJECT,
                                         meta=frame.stamp_ns)
        except (PointCloudError, ValueError) as error:
            print(f"salt label: superframe: frame {frame.frame_index}: {error}; scan left out", file=sys.stderr)
            return []

    def _render(self, superframe: Superframe) -> None:
        """Pseudo-camera views of one superframe, then its segmentation (the superframe message's float32
        voxel centres and quaternion pose, as the nodes read them)."""
        centres = np.asarray(superframe.voxels.centres, dtype=np.float32).astype(np.float64)
        intensity = np.asarray(superframe.voxels.intensity, dtype=np.float32)
        pose = wire_pose(superframe.pose)
        views = self.clock.timed("pseudo_camera", self.camera.process, centres, intensity,
                                 float(superframe.voxel_size_m), pose, bool(superframe.is_keyframe))
        self._save_picture(superframe, views)
        rendered = [RenderedView(rgb=view.rgb, depth=np.asarray(view.render.depth, dtype=np.float32),
                                 voxel_index=np.asarray(view.render.voxel_index, dtype=np.uint32),
                                 k=np.asarray(view.camera.k, dtype=np.float64).reshape(3, 3),
                                 pose=wire_pose(view.camera.pose)) for view in views]
        index = superframe.frame_index
        meta = FrameMeta(superframe.meta, index, np.asarray(superframe.centre_point_voxel, dtype=np.uint32).copy(),
                         self.ground_ids.pop(index), centres)
        frame = SuperframeInput(frame_index=index, is_keyframe=bool(superframe.is_keyframe), centres=centres,
                                voxel_size=float(superframe.voxel_size_m), pose=pose, views=rendered,
                                counts=np.asarray(superframe.voxels.count, dtype=np.float64), meta=meta)
        self.back.hand_over(frame)

    def _save_picture(self, superframe: Superframe, views: list) -> None:
        folder, wanted = self.camera_values["pictures_dir"], self.camera_values["pictures_keyframes"]
        if superframe.is_keyframe and folder and self.pictures < wanted and views:
            self.pictures += 1
            save_keyframe_picture(folder, superframe.frame_index, [view.rgb for view in views])



class LabelCollector:
    """Where ``label_frames`` puts the labels: in memory, by frame index (the writer's place)."""

    def __init__(self) -> None:
        self.labels: dict[int, np.ndarray] = {}
        self.frames_done = 0
        self.complete = False

    def count_input(self, topic: str) -> None:
        """Inputs are counted in a run folder's run.json only."""

    def write_frame(self, frame: OdometryFrame, labels: np.ndarray) -> None:
        self.labels[frame.frame_index] = labels
        self.frames_done += 1

    def finish(self, frames_in: int, clock: StageClock) -> None:
        self.complete = self.frames_done == frames_in

    def interrupt(self, frames_in: int, clock: StageClock) -> None:
        self.complete = False


def memory_frame(frame_index: int, xyz: np.ndarray, intensity: np.ndarray, pose: np.ndarray) -> OdometryFrame:
    """A frame given in memory as the odometry would hand it over: one LiDAR, the points in order."""
    points = np.zeros(len(xyz), dtype=MERGED_DTYPE)
    xyz = np.asarray(xyz, dtype=np.float32)
    points["x"], points["y"], points["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    points["intensity"] = np.asarray(intensity, dtype=np.float32)
    points["point_index"] = np.arange(len(xyz), dtype=np.uint32)
    return OdometryFrame(int(frame_index), int(frame_index) * 100_000_000, points, np.asarray(pose, np.float64),
                         True, [], ["/lidar/points"], [int(frame_index) * 100_000_000], [len(xyz)])


def label_frames(frames: Iterable[tuple[int, np.ndarray, np.ndarray, np.ndarray]],
                 overrides: dict[str, dict[str, Any]] | None = None) -> list[LabelledFrame]:
    """(frame_index, xyz in the base frame, intensity, pose 4x4) in order -> one LabelledFrame per frame, in
    order: the salt graph's stages after the odometry (ground split and clusters, superframes,
    pseudo-cameras, segmentation) on frames in memory (benchmarks, ablations, quality checks: poses from
    ground truth), with the parameters of salt.yaml and ``overrides`` ({node: {parameter: value}})."""
    from salt_bringup.graph import GRAPHS
    from salt_bringup.params_file import derive_agreeing_params, load_params, merge_params

    params = merge_params(load_params(GRAPHS["salt"].default_params), overrides or {})
    derive_agreeing_params(params, overrides or {})
    graph = ComposedGraph(params, None)
    graph.start()
    try:
        for frame_index, xyz, intensity, pose in frames:
            graph.push_frame(memory_frame(frame_index, xyz, intensity, pose))
        graph.finish()
    except BaseException:
        graph.back.stop()
        raise
    labels = graph.writer.labels
    return [LabelledFrame(index, None, labels[index]) for index in sorted(labels)]


def run_composed(params: dict, out: Path, total: int) -> int:
    """Replay the bag through the composed stages; the exit status as the graph's run gives it."""
    return replay(ComposedGraph(params, out), params, total)


def replay(graph: ComposedGraph, params: dict, total: int, rate: float = 0.0) -> int:
    """The bag's clouds and IMU samples into ``graph`` in log-time order: as fast as it goes (``rate`` 0), or
    paced at ``rate`` x the recorded speed, each cloud handed over at its due time (``arrival_s``)."""
    from salt_common.bag import BagDamage, read_messages
    from salt_common.typestore import get_typestore

    store = get_typestore()
    lidar = set(graph.sync.topics)
    cameras = set(graph.cameras.topics) if getattr(graph, "cameras", None) is not None else set()
    topics = [*lidar, *([graph.imu_topic] if graph.imu_topic else []), *sorted(cameras)]
    progress = ProgressBar(total)
    damage = BagDamage()
    graph.start()
    started, first_ns = time.monotonic(), None
    try:
        for topic, msgtype, log_ns, raw in read_messages(params["player"]["bag_path"], topics, raw=True,
                                                         damage=damage):
            msg = store.deserialize_cdr(bytes(raw), msgtype)
            due = None
            if rate > 0:
                first_ns = log_ns if first_ns is None else first_ns
                due = started + (log_ns - first_ns) / 1e9 / rate
                time.sleep(max(0.0, due - time.monotonic()))
            if topic in lidar:
                graph.writer.keep_raw(topic, msg, raw)
                graph.push_cloud(topic, int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec),
                                 msg, arrival_s=due)
            elif topic in cameras:
                graph.push_camera(topic, msg)
            elif msgtype == IMU_TYPE:
                graph.push_imu(msg)
            progress.update(graph.writer.frames_done)
        graph.writer.problems.extend(damage)
        graph.finish()
    except KeyboardInterrupt:
        graph.stop()
        return ExitStatus.INTERRUPTED
    finally:
        progress.update(graph.writer.frames_done, force=True)
        progress.close()
    print(f"salt label {graph.mode}: {graph.writer.frames_done} frames in {time.monotonic() - started:.1f} s"
          f"{graph.summary_note()}", file=sys.stderr)
    return ExitStatus.OK if graph.writer.complete else ExitStatus.INCOMPLETE
