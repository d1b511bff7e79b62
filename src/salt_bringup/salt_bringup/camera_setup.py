"""`--cameras` on a bag: the ``camera`` parameter section (topics, extrinsics from the bag's /tf_static) and
the salt graph with the camera node between the segmentation and the writer."""

from __future__ import annotations

import dataclasses

from salt_bringup.bag_index import BagSummary, first_frame_ids
from salt_bringup.camera_topics import choose_cameras
from salt_bringup.graph import GraphSpec, NodeSpec
from salt_bringup.params_file import extrinsics_param
from salt_common import topics as graph_topics
from salt_common.tf_tree import normalise_frame

__all__ = ["CAMERA_NODE", "camera_section", "labels_producer", "live_camera_section", "with_cameras"]

CAMERA_NODE = "camera"


def camera_section(choice: str, summary: BagSummary, base_frame: str) -> tuple[dict, list[str]]:
    """(the ``camera`` parameters of the chosen cameras, notes). A camera whose frame has no transform to the
    base frame in the bag's /tf_static is left out, with a note naming its frame."""
    cameras, notes = choose_cameras(choice, summary.topics, f"bag {summary.path}")
    frames = first_frame_ids(summary.path, [camera.image_topic for camera in cameras])
    base = normalise_frame(base_frame)
    kept, extrinsics = [], {}
    for camera in cameras:
        frame = frames.get(camera.image_topic, "")
        matrix = summary.tf_tree.lookup(base, frame) if frame and frame in summary.tf_tree else None
        if matrix is None:
            notes.append(f"camera '{camera.image_topic}' (frame_id '{frame}'): no transform to the base frame "
                         f"'{base}' in the bag's /tf_static; labelled without it (record the camera's transform "
                         "on /tf_static)")
            continue
        kept.append(camera)
        extrinsics[camera.image_topic] = matrix
    if not kept:
        return {}, notes
    topics = [camera.image_topic for camera in kept]
    return {"image_topics": topics, "image_types": [camera.image_type for camera in kept],
            "info_topics": [camera.info_topic for camera in kept],
            "camera_extrinsics": extrinsics_param(extrinsics, topics), "base_frame": base}, notes


def live_camera_section(choice: str, base_frame: str) -> dict:
    """`salt live --cameras TOPIC,...`: the ``camera`` parameters of a robot's image topics (no bag to read:
    CameraInfo at ``<namespace>/camera_info``, ``.../compressed`` a CompressedImage, transforms from the
    robot's /tf_static)."""
    choice = choice.strip()
    if choice == "none":
        return {}
    topics = [topic.strip() for topic in choice.split(",") if topic.strip()]
    if choice == "auto" or not topics or not all(topic.startswith("/") for topic in topics):
        raise ValueError(f"salt live --cameras '{choice}': give the robot's image topics (absolute names, "
                         "separated by commas), or none")
    types, infos = [], []
    for topic in topics:
        compressed = topic.endswith("/compressed")
        image = topic.rsplit("/", 1)[0] if compressed else topic
        types.append("sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image")
        infos.append(image.rsplit("/", 1)[0] + "/camera_info")
    return {"image_topics": topics, "image_types": types, "info_topics": infos, "camera_extrinsics": [0.0],
            "base_frame": normalise_frame(base_frame)}


def with_cameras(graph: GraphSpec, section: dict) -> GraphSpec:
    """The graph with the camera node: the segmentation's labels go to it (``LIDAR_ONLY_LABELS``), its
    refined labels to the writer (``LABELS``); it waits for the images and CameraInfo the player replays."""
    T, end_of = graph_topics, graph_topics.end_of
    camera = NodeSpec(CAMERA_NODE, "salt_camera.camera_node", "CameraNode",
                      inputs=(T.SCAN, T.LIDAR_ONLY_LABELS, end_of(T.SCAN), end_of(T.LIDAR_ONLY_LABELS),
                              *section["image_topics"], *section["info_topics"]),
                      end_topic=end_of(T.LABELS))
    nodes = []
    for node in graph.nodes:
        if node.end_topic == end_of(T.LABELS):  # the LiDAR path's last stage now feeds the camera node
            node = dataclasses.replace(node, end_topic=end_of(T.LIDAR_ONLY_LABELS))
        if node.name == "writer":
            nodes.append(camera)
        nodes.append(node)
    return dataclasses.replace(graph, nodes=tuple(nodes))


def labels_producer(graph: GraphSpec) -> str:
    """The node that publishes the LiDAR path's labels (its ``output_topic`` moves to LIDAR_ONLY_LABELS)."""
    return next(node.name for node in graph.nodes if node.end_topic == graph_topics.end_of(graph_topics.LABELS))
