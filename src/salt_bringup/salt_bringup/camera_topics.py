"""Which cameras of a bag (or a robot) the camera mode uses: `--cameras none|auto|TOPIC,...` (pure, no ROS).

A camera is an image topic (``sensor_msgs/Image`` or ``CompressedImage``) with its ``CameraInfo``: the
CameraInfo topic in the image topic's namespace or the nearest one above it
(``/camera/front/image_raw`` and ``/camera/front/image_raw/compressed`` -> ``/camera/front/camera_info``),
as camera drivers and image_transport name them.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CAMERA_INFO_TYPE", "IMAGE_TYPES", "CameraTopic", "choose_cameras", "find_cameras"]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
GROUND_TRUTH_PREFIX = "/gt/"


@dataclass(frozen=True)
class CameraTopic:
    image_topic: str
    image_type: str  # one of IMAGE_TYPES
    info_topic: str

    @property
    def compressed(self) -> bool:
        return self.image_type.endswith("CompressedImage")


def _namespace(topic: str) -> str:
    return topic.rsplit("/", 1)[0]


def _info_topic(image_topic: str, infos: list[str]) -> str | None:
    """The CameraInfo topic whose namespace is the longest prefix of the image topic's."""
    namespace = _namespace(image_topic)
    while True:
        found = [info for info in infos if _namespace(info) == namespace]
        if found:
            return sorted(found)[0]
        if not namespace:
            return None
        namespace = _namespace(namespace)


def find_cameras(topics: dict[str, str]) -> tuple[list[CameraTopic], list[str]]:
    """(cameras, notes) of ``topics`` (topic -> message type): every image topic with a CameraInfo. A camera
    with both a raw and a compressed image topic is used once, raw; an image without CameraInfo is noted."""
    infos = sorted(t for t, ty in topics.items() if ty == CAMERA_INFO_TYPE and not t.startswith(GROUND_TRUTH_PREFIX))
    cameras: dict[str, CameraTopic] = {}
    notes: list[str] = []
    for topic, msgtype in sorted(topics.items(), key=lambda item: (item[1] != IMAGE_TYPES[0], item[0])):
        if msgtype not in IMAGE_TYPES or topic.startswith(GROUND_TRUTH_PREFIX):
            continue
        info = _info_topic(topic, infos)
        if info is None:
            notes.append(f"image topic '{topic}' has no CameraInfo topic in its namespace: not used as a camera")
        elif info in cameras:
            notes.append(f"image topic '{topic}': camera '{info}' is already read from '{cameras[info].image_topic}'")
        else:
            cameras[info] = CameraTopic(topic, msgtype, info)
    return sorted(cameras.values(), key=lambda camera: camera.image_topic), notes


def choose_cameras(choice: str, topics: dict[str, str], where: str) -> tuple[list[CameraTopic], list[str]]:
    """`--cameras`: ``none``, ``auto`` (every camera found) or a comma-separated list of image topics. A named
    topic that is not a camera of ``where`` (e.g. "bag X") is an error naming what is there."""
    choice = choice.strip()
    if choice == "none":
        return [], []
    cameras, notes = find_cameras(topics)
    if choice == "auto":
        return cameras, notes
    by_topic = {camera.image_topic: camera for camera in cameras}
    chosen: list[CameraTopic] = []
    for topic in (t.strip() for t in choice.split(",")):
        if not topic:
            continue
        if topic not in by_topic:
            what = (f"a {topics[topic]}, not an image" if topic in topics and topics[topic] not in IMAGE_TYPES
                    else "an image without CameraInfo" if topic in topics else "not a topic there")
            known = ", ".join(by_topic) or "none"
            raise ValueError(f"--cameras {choice}: '{topic}' is {what} of {where}; its cameras: {known}")
        if by_topic[topic] not in chosen:
            chosen.append(by_topic[topic])
    if not chosen:
        raise ValueError(f"--cameras '{choice}': give none, auto or image topics separated by commas")
    return chosen, notes
