"""Ground split node: salt_msgs/Scan in, the same Scan with a uint8 `ground` field out.

`ground` = 0 object, 1 ground, 2 ceiling (indoor mode). Patchwork++ on the merged cloud
in the base frame (ground_split.GroundSplitter, one estimator for the whole stream).
"""

from __future__ import annotations

import sys
from typing import Any

from sensor_msgs.msg import PointField

from salt_common import topics as graph_topics
from salt_common.config import param_specs
from salt_common.params import ParamSpec
from salt_common.pointcloud import PointCloudError, pointcloud2_to_array
from salt_common.ros_msgs import u8_array
from salt_common.ros_stage import StageNode, run_node
from salt_ground.cloud_fields import UINT8_DATATYPE, with_uint8_field
from salt_ground.ground_split import GroundSplitConfig
from salt_ground.ground_stages import GroundSplitStage, split_config
from salt_msgs.msg import Scan

# The stage's parameters come from GroundSplitConfig's knobs; these few are the node's own.
NODE_PARAMS = [
    ParamSpec("input_topic", graph_topics.SCAN, "salt_msgs/Scan input"),
    ParamSpec("output_topic", graph_topics.SCAN_SPLIT, "salt_msgs/Scan output, with the uint8 field 'ground'"),
    ParamSpec("forward_raw_clouds", False, "also forward the Scan's raw_clouds (the stages after this one read "
              "only the merged cloud; the writer takes the raw clouds from /salt/scan): false saves a copy of "
              "every cloud per frame and subscriber"),
    ParamSpec("end_timeout_s", 30.0, "after the end of stream, how long to wait for scans still in "
              "flight before flushing", min_value=0.0, max_value=3600.0),
]
PARAMS = param_specs(GroundSplitConfig) + NODE_PARAMS


stage_config = split_config  # the name the tests and tools know


class GroundSplitNode(StageNode):
    input_type = output_type = Scan
    noun = "scans"

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("ground_split", PARAMS, **node_kwargs)
        self.stage = GroundSplitStage(split_config(self.params))
        self.splitter = self.stage.splitter
        self.connect()
        mode = "ground + ceiling" if self.splitter.config.indoor else "ground"
        self.get_logger().info(f"{self.input_topic} -> {self.output_topic} ({mode}, {self.params['beams']} beams)")

    def process(self, msg: Scan) -> list[Scan]:
        if not self.params["forward_raw_clouds"]:
            msg.raw_clouds = []
        try:
            points = pointcloud2_to_array(msg.cloud, self.input_topic)
        except PointCloudError as error:
            self.get_logger().error(f"frame {msg.frame_index}: {error}; scan forwarded unchanged")
            return [msg]  # never lose a frame: the next stages label it as they can
        labels, problem = self.stage.push(points, self.input_topic)
        if problem:
            self.get_logger().error(f"frame {msg.frame_index}: {problem}")
        appended = with_uint8_field(points, "ground", labels)
        cloud = msg.cloud
        if appended.added:
            cloud.fields = list(cloud.fields) + [
                PointField(name="ground", offset=appended.offset, datatype=UINT8_DATATYPE, count=1)]
        cloud.point_step = appended.point_step
        cloud.row_step = appended.point_step * cloud.width
        cloud.data = u8_array(appended.data)
        return [msg]


def main(argv: list[str] | None = None) -> int:
    return run_node(GroundSplitNode, argv)


if __name__ == "__main__":
    sys.exit(main())
