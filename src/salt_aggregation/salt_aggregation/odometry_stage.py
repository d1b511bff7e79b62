"""The odometry stage as one streaming core (pure core, no rclpy): a synchronised frame of 1..N LiDAR
clouds in, the merged cloud in the base frame with its KISS-ICP pose out.

The odometry node (``odometry_node``) and the composed runner (``salt_bringup.composed``) both call it:
``push(frame)`` per frame of the ``FrameSynchroniser``, in order. The clouds are PointCloud2 messages
of either kind (rclpy or rosbags); the IMU's samples go into ``gyro`` as they arrive.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from salt_aggregation.frame_queue import OVERLOAD_POLICIES
from salt_aggregation.imu_prior import GyroIntegrator
from salt_aggregation.merge import IntensityNormaliser, SourceCloud, merge_clouds
from salt_aggregation.odometry import Odometry, OdometryConfig
from salt_aggregation.stamps import StampCheck
from salt_aggregation.sync import PendingFrame
from salt_common.config import check_knobs, knob
from salt_common.pointcloud import PointCloudError, pointcloud2_to_array

__all__ = ["OdometryFrame", "OdometryStage", "OdometryStageConfig", "parse_extrinsics"]

EMPTY_CLOUD_DTYPE = np.dtype([("x", np.float32), ("y", np.float32), ("z", np.float32)])


@dataclass
class OdometryStageConfig:
    """The odometry's parameters (the ``odometry`` node declares every knob, flat, under the names users'
    files have always used): the LiDARs and their extrinsics, the frame synchronisation, KISS-ICP, the IMU
    prior, the deskewing and the overload policy."""

    lidar_topics: list[str] = knob(["/lidar/points"], "PointCloud2 topics to merge; the first is the primary "
                                   "LiDAR whose clouds define the frames")
    lidar_extrinsics: list[float] = knob([0.0], "pose of each LiDAR in the base frame, 7 numbers per topic "
                                         "[x_m, y_m, z_m, qx, qy, qz, qw] in lidar_topics order; [0.0] = from "
                                         "tf_static_topic by each cloud's frame_id (identity for a frame it lacks)")
    tf_static_topic: str = knob("/tf_static", "static transforms (transient local, as tf2 publishes them) giving "
                                "the LiDARs' extrinsics by their clouds' frame_id when lidar_extrinsics is [0.0]; "
                                "'' = none (`salt label` passes the bag's as lidar_extrinsics)")
    tf_wait_s: float = knob(3.0, "longest wall time the first frame waits for the static transform of a LiDAR "
                            "frame not yet known (then it is merged with identity, with a warning), s",
                            min_value=0.0, max_value=600.0)
    intensity_scales: list[float] = knob([0.0], "intensity that maps to 1.0 for each LiDAR, in lidar_topics "
                                         "order; 0 = the 99th percentile of its first cloud", min_value=0.0)
    base_frame: str = knob("base_link", "frame of the merged cloud")
    odom_frame: str = knob("odom", "frame the poses are expressed in")
    sync_tolerance_ms: float = knob(50.0, "largest stamp difference between clouds of one frame, ms",
                                    min_value=0.0, max_value=1000.0)
    max_wait_s: float = knob(1.0, "wall time a frame waits for a silent LiDAR before it goes on without it (the "
                             "LiDAR is then not waited for until it sends again), s", min_value=0.0, max_value=60.0)
    max_pending_frames: int = knob(64, "frames held at most while waiting for LiDARs (memory bound)",
                                   min_value=1, max_value=10000)
    odometry_backend: str = knob("kiss_icp", "pose estimator", choices=("kiss_icp", "none"))
    max_range_m: float = knob(100.0, "KISS-ICP maximum range, m", min_value=1.0, max_value=1000.0)
    min_range_m: float = knob(0.5, "KISS-ICP minimum range, m", min_value=0.0, max_value=100.0)
    voxel_size_m: float = knob(1.5, "KISS-ICP map voxel size, m (1.5: faster and as accurate as KISS-ICP's "
                               "max_range_m / 100 on the simulated scenes, BENCHMARKS.md); 0 = max_range_m / 100",
                               min_value=0.0, max_value=10.0)
    sensor_reliability: str = knob("reliable", "QoS reliability of the LiDAR and IMU subscriptions: 'reliable' "
                                   "(nothing lost; matches reliable publishers only) or 'best_effort' (also receives "
                                   "from drivers publishing with the sensor-data QoS; large clouds need large socket "
                                   "buffers)", choices=("reliable", "best_effort"))
    imu_topic: str = knob("", "sensor_msgs/Imu topic whose gyroscope gives the rotation prior of the "
                          "registration; '' = constant-velocity prediction only")
    imu_orientation_in_base: list[float] = knob([0.0, 0.0, 0.0, 1.0], "rotation of the IMU frame in the base "
                                                "frame [qx, qy, qz, qw] (identity: the IMU measures in the base "
                                                "frame)")
    imu_max_gap_s: float = knob(0.05, "longest gap between IMU samples still integrated; a frame whose interval "
                                "is not covered falls back to the constant-velocity prediction, s",
                                min_value=0.001, max_value=1.0)
    imu_wait_s: float = knob(0.5, "longest wall time a frame waits for IMU samples still in flight (`salt label` "
                             "replays use 10), s", min_value=0.0, max_value=10.0)
    deskew_cloud: bool = knob(True, "publish the merged cloud moved to mid-sweep with the estimated motion (needs "
                              "per-point 'time'); the pose then fits every point")
    overload_policy: str = knob(
        "drop_oldest", "what happens when frames come faster than the graph takes them: drop_oldest = at most "
        "max_queued_frames wait here and the oldest beyond that are dropped, each logged and listed in run.json "
        "(live input); block = nothing is dropped here, the input is expected to wait (the lockstep player; "
        "`salt label` sets it): live input cannot wait, so with block the overflow is lost uncounted in DDS's "
        "keep-last queue", choices=OVERLOAD_POLICIES)
    max_queued_frames: int = knob(8, "frames waiting here for the merge and KISS-ICP at most (drop_oldest drops "
                                  "the oldest beyond it; block stops taking clouds from DDS while more wait)",
                                  min_value=1, max_value=10000)
    in_flight_frames: int = knob(24, "drop_oldest: frames published but not yet acknowledged by the writer "
                                 "(/salt/ack) at most, so no stage further down ever queues more; larger than the "
                                 "stages' windows summed (else frames wait for acknowledgements that need more "
                                 "frames); 0 = no limit", min_value=0, max_value=10000)
    in_flight_timeout_s: float = knob(30.0, "drop_oldest: with in_flight_frames reached and no acknowledgement "
                                      "for this long, one frame goes out anyway (acknowledgements may be lost "
                                      "before DDS matched), s", min_value=0.1, max_value=3600.0)

    def validate(self) -> None:
        check_knobs(self)

    def odometry(self) -> OdometryConfig:
        """KISS-ICP's part."""
        return OdometryConfig(backend=self.odometry_backend, max_range_m=self.max_range_m,
                              min_range_m=self.min_range_m, voxel_size_m=self.voxel_size_m)


@dataclass
class OdometryFrame:
    """One frame out of the odometry: what the Scan message carries."""

    frame_index: int
    stamp_ns: int
    points: np.ndarray  # merge.MERGED_DTYPE, in the base frame (deskewed to mid-sweep when asked)
    pose: np.ndarray  # 4x4, base frame in the odometry frame
    pose_valid: bool
    warnings: list[str]
    source_topics: list[str] = field(default_factory=list)
    source_stamps_ns: list[int] = field(default_factory=list)
    source_point_counts: list[int] = field(default_factory=list)
    raw_clouds: list[Any] = field(default_factory=list)  # the frame's messages, in source_topics order
    xyz: np.ndarray | None = None  # (N, 3) float32: the points' x, y, z contiguous (None: read them off points)


def parse_extrinsics(topics: list[str], flat: list[float]) -> dict[str, np.ndarray]:
    """``lidar_extrinsics`` (7 numbers [x, y, z, qx, qy, qz, qw] per topic; [0.0] or empty: none) by topic."""
    from salt_common.transforms import transforms_by_key

    return transforms_by_key(topics, flat, "odometry.lidar_extrinsics")


class OdometryStage:
    """Merge, IMU rotation prior, KISS-ICP and deskewing of one frame after the other.

    ``extrinsics`` is kept by reference: a caller that learns a LiDAR's transform later (live
    /tf_static) adds it to the same dict and the next frame merges with it."""

    def __init__(self, topics: list[str], extrinsics: dict[str, np.ndarray], config: OdometryConfig,
                 intensity_scales: list[float] | None = None, deskew_cloud: bool = True,
                 gyro: GyroIntegrator | None = None) -> None:
        self.topics = list(topics)
        self.extrinsics = extrinsics
        fixed = {t: float(s) for t, s in zip(self.topics, intensity_scales or [], strict=False) if s > 0}
        self.normaliser = IntensityNormaliser(fixed_scales=fixed)
        self.odometry = Odometry(config)
        self.deskew_cloud = deskew_cloud
        self.gyro = gyro
        self.frame_index = 0
        self.previous_stamp_ns: int | None = None
        self.frames_without_imu = 0
        self.stamp_check = StampCheck()  # duplicate, out-of-order and zero stamps are named

    def stamp_topic(self, frame: PendingFrame) -> str:
        """The topic whose cloud gave the frame its stamp: the primary LiDAR's, else the earliest cloud's."""
        if self.topics[0] in frame.clouds:
            return self.topics[0]
        return min(frame.clouds, key=lambda topic: frame.clouds[topic][0]) if frame.clouds else self.topics[0]

    def push(self, frame: PendingFrame,
             on_merged: Callable[[int, np.ndarray, np.ndarray], None] | None = None) -> OdometryFrame:
        """The frame merged, registered and deskewed. ``on_merged(frame_index, points, xyz)``, when given, sees
        the merged points (and their coordinates contiguous) before the registration (e.g. to split the ground
        on the cloud as swept); the deskew then moves the points in place."""
        index = self.frame_index
        self.frame_index += 1
        out = OdometryFrame(index, frame.stamp_ns, np.zeros(0), np.eye(4), False, [])
        stamp_problem = self.stamp_check.check(index, frame.stamp_ns, self.stamp_topic(frame))
        if stamp_problem:
            out.warnings.append(stamp_problem)
        merged = merge_clouds(self._source_clouds(frame, out), self.extrinsics, self.normaliser, index)
        out.warnings.extend(merged.warnings)
        xyz = merged.xyz
        if on_merged is not None:
            on_merged(index, merged.points, xyz)
        pose, valid = self.odometry.register(xyz, merged.points["time"], self._imu_prior(frame.stamp_ns))
        if valid and self.deskew_cloud and len(xyz):
            moved = self.odometry.deskewed(xyz)
            merged.points["x"], merged.points["y"], merged.points["z"] = moved[:, 0], moved[:, 1], moved[:, 2]
            xyz = np.ascontiguousarray(moved, dtype=np.float32)
        if not valid:
            out.warnings.append(f"frame {index}: only {len(xyz)} points; pose kept from the previous frame")
        out.points, out.pose, out.pose_valid, out.xyz = merged.points, pose, valid, xyz
        return out

    def _source_clouds(self, frame: PendingFrame, out: OdometryFrame) -> list[SourceCloud]:
        """The frame's clouds in topic order (a missing or unreadable one named in ``out.warnings``), their
        topics, stamps, sizes and raw messages recorded on ``out``."""
        sources = []
        for topic in self.topics:
            if topic not in frame.clouds:
                out.warnings.append(f"frame {out.frame_index}: topic '{topic}': no cloud within the sync "
                                    "tolerance; frame goes on without it")
                continue
            stamp_ns, msg = frame.clouds[topic]
            try:
                points = pointcloud2_to_array(msg, topic)
            except PointCloudError as error:
                out.warnings.append(f"frame {out.frame_index}: {error}")
                points = np.zeros(0, dtype=EMPTY_CLOUD_DTYPE)
            sources.append(SourceCloud(topic, points, stamp_ns))
            out.source_topics.append(topic)
            out.source_stamps_ns.append(int(stamp_ns))
            out.source_point_counts.append(int(msg.width) * int(msg.height))
            out.raw_clouds.append(msg)
        return sources

    def _imu_prior(self, stamp_ns: int) -> np.ndarray | None:
        """The IMU's rotation since the previous frame (None: no IMU, the first frame, or a gap)."""
        prior = None
        if self.gyro is not None and self.previous_stamp_ns is not None:
            prior = self.gyro.rotation_between(self.previous_stamp_ns, stamp_ns)
            if prior is None:
                self.frames_without_imu += 1
        self.previous_stamp_ns = stamp_ns
        return prior
