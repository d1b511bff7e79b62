"""The bag player's parameters as one dataclass (pure, no rclpy): the ``player`` node declares every knob
under these names (``param_specs``)."""

from __future__ import annotations

from dataclasses import dataclass

from salt_common.config import check_knobs, knob

__all__ = ["PlayerConfig"]


@dataclass
class PlayerConfig:
    bag_path: str = knob("", "rosbag2 to replay: an .mcap or .db3 file or a bag folder")
    lidar_topics: list[str] = knob([""], "LiDAR topics; the first one counts the frames ([''] = all "
                                   "PointCloud2 topics of the bag, sorted)")
    rate: float = knob(1.0, "replay speed, 1.0 = recorded speed, 0 = as fast as possible",
                       min_value=0.0, max_value=1000.0)
    lockstep: bool = knob(True, "wait for the writer's acknowledgement so no frame is ever dropped")
    window_frames: int = knob(8, "lockstep: frames in flight at most (larger than the stages' "
                              "windows summed, else the graph deadlocks)", min_value=1, max_value=10000)
    ready_nodes: list[str] = knob([""], "nodes that must report on /salt/ready (every link of theirs matched) "
                                  "before replaying")
    matched_topics: list[str] = knob([""], "other replayed topics that must have a subscriber before replaying "
                                     "(e.g. the IMU the odometry uses: its first samples must not be lost)")
    ready_timeout_s: float = knob(60.0, "longest wait for the graph to come up, s", min_value=0.0,
                                  max_value=3600.0)
    ack_timeout_s: float = knob(300.0, "lockstep: longest wait for one acknowledgement, s",
                                min_value=1.0, max_value=86400.0)
    start_delay_s: float = knob(0.5, "settling time after the graph is up, s", min_value=0.0, max_value=60.0)

    def validate(self) -> None:
        check_knobs(self)
