"""The node graphs `salt` runs: which nodes, their modules, and the topics between them."""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path

from salt_common import topics as graph_topics

CONFIG_DIR = Path(__file__).resolve().parent / "config"


@dataclass(frozen=True)
class NodeSpec:
    name: str  # ROS node name = section of the parameter file
    module: str  # python -m module runs it; module.<node_class> builds it in-process
    node_class: str
    inputs: tuple[str, ...] = ()  # topics it subscribes to that the graph must connect before replay
    end_topic: str = ""  # its StreamEnd topic, for the timing table

    def load_class(self) -> type:
        return getattr(importlib.import_module(self.module), self.node_class)


@dataclass(frozen=True)
class GraphSpec:
    name: str
    nodes: tuple[NodeSpec, ...]
    default_params: Path
    notes: list[str] = field(default_factory=list)
    # nodes that share one process by default (salt_bringup.container); `salt label --group` overrides
    groups: tuple[tuple[str, ...], ...] = ()

    def ready_topics(self) -> list[str]:
        """'topic=N' for each data topic with N subscribing nodes (the player waits for them)."""
        counts: dict[str, int] = {}
        for node in self.nodes:
            for topic in node.inputs:
                counts[topic] = counts.get(topic, 0) + 1
        return [f"{t}={n}" for t, n in sorted(counts.items())]

    def stage_end_topics(self) -> list[str]:
        return [n.end_topic for n in self.nodes if n.end_topic]


def _streams(*streams: str) -> tuple[str, ...]:
    """Each input stream's topic and its end-of-stream topic."""
    return tuple(name for stream in streams for name in (stream, graph_topics.end_of(stream)))


END_OF = graph_topics.end_of
T = graph_topics  # the topic names (salt_common.topics)
PLAYER = NodeSpec("player", "salt_bringup.player_node", "PlayerNode")
ODOMETRY = NodeSpec("odometry", "salt_aggregation.odometry_node", "OdometryNode",
                    inputs=(END_OF(T.PLAYER),), end_topic=END_OF(T.SCAN))
BASELINE = NodeSpec("baseline_labeler", "salt_segmentation.baseline_node", "BaselineLabelerNode",
                    inputs=_streams(T.SCAN), end_topic=END_OF(T.LABELS))
WRITER = NodeSpec("writer", "salt_bringup.writer_node", "WriterNode",
                  inputs=(T.SCAN, T.LABELS, END_OF(T.SCAN), END_OF(T.LABELS),
                          END_OF(T.PLAYER)))

GROUND_SPLIT = NodeSpec("ground_split", "salt_ground.ground_split_node", "GroundSplitNode",
                        inputs=_streams(T.SCAN), end_topic=END_OF(T.SCAN_SPLIT))
GROUND_CLUSTER = NodeSpec("ground_cluster", "salt_ground.ground_cluster_node", "GroundClusterNode",
                          inputs=_streams(T.SCAN_SPLIT), end_topic=END_OF(T.GROUND_LABELS))
BASELINE_ON_GROUND = NodeSpec("baseline_labeler", "salt_segmentation.baseline_node", "BaselineLabelerNode",
                              inputs=_streams(T.SCAN_SPLIT, T.GROUND_LABELS), end_topic=END_OF(T.LABELS))

SUPERFRAME = NodeSpec("superframe", "salt_aggregation.superframe_node", "SuperframeNode",
                      inputs=_streams(T.SCAN_SPLIT), end_topic=END_OF(T.SUPERFRAME))
PSEUDO_CAMERA = NodeSpec("pseudo_camera", "salt_alignment.pseudo_camera_node", "PseudoCameraNode",
                         inputs=_streams(T.SUPERFRAME), end_topic=END_OF(T.PSEUDO_IMAGE))
SEGMENTATION = NodeSpec("segmentation", "salt_segmentation.segmentation_node", "SegmentationNode",
                        inputs=_streams(T.SUPERFRAME, T.PSEUDO_IMAGE, T.GROUND_LABELS),
                        end_topic=END_OF(T.LABELS))

GRAPHS = {
    # Issue-2 baseline: per scan Patchwork++ ground (one segment) + voxel clusters.
    "baseline": GraphSpec("baseline", (ODOMETRY, BASELINE, WRITER), CONFIG_DIR / "baseline.yaml"),
    # The same clustering, with the ground stages: ground split node + fuzzy c-means ground ids.
    "baseline_ground": GraphSpec("baseline_ground", (ODOMETRY, GROUND_SPLIT, GROUND_CLUSTER, BASELINE_ON_GROUND,
                                                     WRITER), CONFIG_DIR / "baseline_ground.yaml"),
    # SALT: superframes -> pseudo-cameras -> prompts + segmenter + 3D/4D NMS, ground clusters.
    # The three light stages between the odometry and the pseudo-cameras share a process: ~100 ms of CPU
    # a frame together, and each process of its own cost the 2-core machine ~10-15 ms a frame more
    # (start-up, DDS threads, executor): +13-15 % frames/s side by side (BENCHMARKS.md).
    "salt": GraphSpec("salt", (ODOMETRY, GROUND_SPLIT, GROUND_CLUSTER, SUPERFRAME, PSEUDO_CAMERA, SEGMENTATION,
                               WRITER), CONFIG_DIR / "salt.yaml",
                      groups=(("ground_split", "ground_cluster", "superframe"),)),
}
