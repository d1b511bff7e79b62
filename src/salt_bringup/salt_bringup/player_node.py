"""Bag player: replays rosbag2 (MCAP or sqlite3) clouds, IMU and camera topics with their
original stamps, at a rate or in lockstep with the graph, then signals end of stream."""

from __future__ import annotations

import importlib
import sys
import threading
import time
from typing import Any

from rclpy.node import Node
from std_msgs.msg import String

from salt_bringup.bag_index import REPLAYED_TYPES, summarise_bag
from salt_bringup.player_config import PlayerConfig
from salt_common import topics as graph_topics
from salt_common.bag import BagDamage, read_messages
from salt_common.config import param_specs
from salt_common.ros_stage import burst_qos, control_qos, data_qos, declare_config, make_stream_end, run_node
from salt_msgs.msg import FrameAck, StreamEnd

PARAMS = param_specs(PlayerConfig)  # every parameter is a knob of PlayerConfig


def message_class(msgtype: str) -> type:
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class PlayerNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:  # rclpy Node's (context, parameter_overrides)
        super().__init__("player", **node_kwargs)
        self.params, self.config = declare_config(self, PlayerConfig, PARAMS)
        if not self.config.bag_path:
            raise ValueError("parameter 'player.bag_path' is empty: give the bag to replay")
        self.summary = summarise_bag(self.config.bag_path)
        lidar = [t for t in self.config.lidar_topics if t] or self.summary.lidar_topics
        if not lidar:
            raise ValueError(f"bag {self.config.bag_path} has no PointCloud2 (LiDAR) topic; "
                             f"its topics: {sorted(self.summary.topics)}")
        missing = [t for t in lidar if t not in self.summary.topics]
        if missing:
            raise ValueError(f"parameter 'player.lidar_topics': {missing} not in bag {self.config.bag_path}")
        self.lidar_topics = lidar
        for note in self.summary.notes:
            self.get_logger().info(note)
        self.publishers_by_topic = {}
        for topic in self.summary.replayed_topics:
            # IMU samples come 10-20 per frame in bursts between clouds: keep-all, so none is
            # overwritten before the odometry acknowledged it (ros_stage.burst_qos)
            imu = self.summary.topics[topic] == "sensor_msgs/msg/Imu"
            self.publishers_by_topic[topic] = self.create_publisher(
                message_class(self.summary.topics[topic]), topic, burst_qos() if imu else data_qos())
        self.end_pub = self.create_publisher(StreamEnd, graph_topics.end_of(graph_topics.PLAYER), control_qos())
        self.frames_done = 0
        self.ack_event = threading.Condition()
        self.ack_sub = self.create_subscription(FrameAck, graph_topics.ACK, self.on_ack, data_qos())
        self.ready_nodes: set[str] = set()
        self.create_subscription(String, graph_topics.READY, self.on_ready, control_qos())
        self.sent: dict[str, int] = {t: 0 for t in self.publishers_by_topic}
        self.finished = threading.Event()
        self.failed: str | None = None
        self.thread = threading.Thread(target=self._replay_guarded, name="replay", daemon=True)
        self.thread.start()

    @property
    def frames_total(self) -> int:
        return self.summary.counts.get(self.lidar_topics[0], 0)

    def on_ack(self, msg: FrameAck) -> None:
        with self.ack_event:
            self.frames_done = max(self.frames_done, int(msg.frames_done))
            self.ack_event.notify_all()

    def on_ready(self, msg: String) -> None:
        self.ready_nodes.add(msg.data)

    def _wait_for_graph(self) -> None:
        """Until every node's links are matched, and the player's own: each LiDAR publisher
        with a subscriber, and (lockstep) the acknowledgements with a publisher."""
        deadline = time.monotonic() + self.config.ready_timeout_s
        wanted_nodes = {n for n in self.config.ready_nodes if n}
        while True:
            missing = sorted(wanted_nodes - self.ready_nodes)
            needed = [*self.lidar_topics, *(t for t in self.config.matched_topics if t in self.publishers_by_topic)]
            unmatched = [t for t in needed if self.publishers_by_topic[t].get_subscription_count() < 1]
            if self.config.lockstep and self.ack_sub.get_publisher_count() < 1:
                unmatched.append(graph_topics.ACK)
            if not missing and not unmatched:
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"graph not up after {self.config.ready_timeout_s} s: nodes not ready "
                                   f"{missing}, topics of the player not matched {unmatched}")
            time.sleep(0.05)
        time.sleep(self.config.start_delay_s)

    def _replay_guarded(self) -> None:
        try:
            self._replay()
        except Exception as error:
            self.failed = f"{type(error).__name__}: {error}"
            self.get_logger().error(f"replay of {self.config.bag_path} failed: {self.failed}")
            self.end_pub.publish(make_stream_end(self, self.sent, self.sent.get(self.lidar_topics[0], 0),
                                                 "error"))
        finally:
            self.finished.set()

    def _replay(self) -> None:
        self._wait_for_graph()
        primary = self.lidar_topics[0]
        rate, lockstep, window = self.config.rate, self.config.lockstep, self.config.window_frames
        self.get_logger().info(f"replaying {self.frames_total} frames of {self.config.bag_path} "
                               f"({'lockstep' if lockstep else f'rate {rate}'})")
        first_stamp, wall_start = None, time.monotonic()
        topics = list(self.publishers_by_topic)
        damage = BagDamage()
        for topic, msgtype, stamp_ns, raw in read_messages(self.config.bag_path, topics, raw=True, damage=damage):
            if msgtype not in REPLAYED_TYPES:
                continue
            if rate > 0:
                first_stamp = stamp_ns if first_stamp is None else first_stamp
                delay = (stamp_ns - first_stamp) / 1e9 / rate - (time.monotonic() - wall_start)
                if delay > 0:
                    time.sleep(delay)
            if lockstep and topic == primary:
                self._wait_for_window(self.sent[primary] - window + 1)
            self.publishers_by_topic[topic].publish(bytes(raw))
            self.sent[topic] += 1
        for topic, sent in self.sent.items():
            listed = self.summary.counts.get(topic, sent)
            if sent != listed:
                damage.append(f"{self.config.bag_path}: its index lists {listed} messages on '{topic}', "
                              f"{sent} could be read")
        for problem in damage:
            self.get_logger().error(f"{problem} (replayed the {self.sent.get(primary, 0)} frames before it)")
        self.end_pub.publish(make_stream_end(self, self.sent, self.sent.get(primary, 0),
                                             "damaged_bag" if damage else "end_of_bag"))
        self.get_logger().info(f"end of bag: sent {self.sent}")
        if lockstep:
            self._wait_for_window(self.sent.get(primary, 0))
        for publisher in self.publishers_by_topic.values():
            publisher.wait_for_all_acked()

    def _wait_for_window(self, frames_needed: int) -> None:
        """Block until at least ``frames_needed`` frames have been acknowledged."""
        timeout = self.config.ack_timeout_s
        with self.ack_event:
            last_progress, last_done = time.monotonic(), self.frames_done
            while self.frames_done < frames_needed:
                self.ack_event.wait(0.5)
                if self.frames_done != last_done:
                    last_progress, last_done = time.monotonic(), self.frames_done
                elif time.monotonic() - last_progress > timeout:
                    raise TimeoutError(f"no acknowledgement on {graph_topics.ACK} for {timeout} s "
                                       f"(frames done {self.frames_done}, waiting for {frames_needed})")


def main(argv: list[str] | None = None) -> int:
    return run_node(PlayerNode, argv, until=lambda node: node.finished.is_set(),
                    exit_code=lambda node: 1 if node.failed else 0)


if __name__ == "__main__":
    sys.exit(main())
