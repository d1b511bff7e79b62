"""The camera mode as one streaming stage (pure core, no rclpy): a LiDAR frame's labels in, sharpened by the
images of its cameras, out.

Images and CameraInfo arrive as messages (rclpy or rosbags) through ``push_info`` / ``push_image``, in any
order with the clouds; a frame's labels come later (the batch profile finishes a frame a few frames after
its cloud), so images are kept for ``keep_images_s``. ``refine`` takes the frame's points in the base frame
and its labels, picks each camera's image nearest the frame's stamp (within ``stamp_tolerance_ms``) and
runs ``frame_refine.label_with_cameras``. The ids it makes are kept stable over frames (``StableIds``): a
new segment takes the id its world voxels had in an earlier frame, else a fresh one from the camera mode's
own range (``FIRST_CAMERA_OBJECT_ID`` up: never an id of the LiDAR path).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from salt_common.transforms import transform_points
from salt_common.wire import FIRST_CAMERA_OBJECT_ID, OBJECT_ID_BASE

from .camera_model import CameraModel
from .frame_refine import CameraStageConfig, CameraView, label_with_cameras, make_image_segmenter
from .image_codec import ImageDecodeError, decode_image
from .matching import match_image

__all__ = ["CameraFeed", "CameraStage", "StableIds"]


@dataclass
class CameraFeed:
    """One camera: its topics, intrinsics (from its CameraInfo), frame and the images waiting for frames."""

    image_topic: str
    info_topic: str
    models: list = field(default_factory=list)  # (stamp_ns, CameraModel) of each CameraInfo that changed it

    @property
    def model(self) -> CameraModel | None:
        return self.models[-1][1] if self.models else None

    def model_at(self, stamp: int) -> CameraModel | None:
        """The CameraInfo in force at ``stamp`` (the last one at or before it; the first before any)."""
        chosen = self.models[0][1] if self.models else None
        for since, model in self.models:
            if since <= stamp:
                chosen = model
        return chosen
    frame_id: str = ""
    images: deque = field(default_factory=deque)  # (stamp_ns, message), in arrival order
    frames_used: int = 0


def stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


class StableIds:
    """Camera-made object ids kept over frames by world voxel (sorted packed keys, vectorised lookups)."""

    def __init__(self, voxel_m: float, min_share: float, first_id: int = FIRST_CAMERA_OBJECT_ID) -> None:
        self.voxel_m, self.min_share = voxel_m, min_share
        self.keys = np.zeros(0, dtype=np.int64)  # sorted
        self.ids = np.zeros(0, dtype=np.uint32)
        self.next_id = int(first_id)

    def _keys(self, world: np.ndarray) -> np.ndarray:
        cells = np.floor(np.asarray(world) / self.voxel_m).astype(np.int64) + (1 << 20)
        return (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]

    def _earlier_id(self, member_keys: np.ndarray, taken: set[int]) -> int | None:
        if not len(self.keys):
            return None
        where = np.minimum(np.searchsorted(self.keys, member_keys), len(self.keys) - 1)
        known = self.keys[where] == member_keys
        if not known.any():
            return None
        values, counts = np.unique(self.ids[where[known]], return_counts=True)
        for best in np.argsort(-counts, kind="stable"):
            if counts[best] < self.min_share * len(member_keys):
                return None
            if int(values[best]) not in taken:
                return int(values[best])
        return None

    def assign(self, world: np.ndarray, labels: np.ndarray, made: np.ndarray) -> np.ndarray:
        """``labels`` with each id of ``made`` (the ids the refinement made in this frame) replaced by a stable
        one; a segment a few points long per frame keeps one id while the map holds its voxels."""
        out = labels.copy()
        if not len(made):
            return out
        keys = self._keys(world)
        taken: set[int] = set()
        frame_keys, frame_ids = [], []
        for made_id in made:  # a few per frame: the loop is over segments, not points
            members = np.flatnonzero(labels == made_id)
            member_keys = np.unique(keys[members])
            stable = self._earlier_id(member_keys, taken)
            if stable is None:
                stable, self.next_id = self.next_id, self.next_id + 1
            taken.add(stable)
            out[members] = stable
            frame_keys.append(member_keys)
            frame_ids.append(np.full(len(member_keys), stable, dtype=np.uint32))
        # this frame's ids win over what the map held for the same voxels
        merged_keys = np.concatenate([*frame_keys, self.keys])
        merged_ids = np.concatenate([*frame_ids, self.ids])
        self.keys, first = np.unique(merged_keys, return_index=True)
        self.ids = merged_ids[first]
        return out


class CameraStage:
    """``push_info`` / ``push_image`` as they arrive; ``refine`` per labelled frame, in frame order.

    ``camera_from_base(image_topic, frame_id)``: the 4x4 transform from the base frame to that camera's
    optical frame (from the bag's /tf_static, or the robot's), None while unknown. What cannot be used (no
    CameraInfo, no transform, no image near the stamp, an image that does not decode) is said in
    ``problems`` and the frame keeps its LiDAR labels."""

    def __init__(self, feeds: list[CameraFeed], config: CameraStageConfig,
                 camera_from_base: Callable[[str, str], np.ndarray | None]) -> None:
        config.validate()
        self.config = config
        self.feeds = {feed.image_topic: feed for feed in feeds}
        self.by_info = {feed.info_topic: feed for feed in feeds}
        self.camera_from_base = camera_from_base
        self.stable = StableIds(config.stable_voxel_m, config.stable_min_share)
        self.segmenter = make_image_segmenter(config)  # SAM2 loads its checkpoint once, here
        self.problems: list[str] = []
        self._said: set[str] = set()
        self.cameras_of_frame: dict[int, list[str]] = {}
        self.ms: list[float] = []
        self.dark_frames = 0  # frames whose image was too dark to use
        self._lock = threading.Lock()  # images come in on one thread, frames are refined on another

    @property
    def topics(self) -> list[str]:
        return [*self.feeds, *self.by_info]

    def _say_once(self, problem: str, key: str | None = None) -> None:
        """``problem`` once (per ``key``, default the text itself)."""
        key = problem if key is None else key
        if key not in self._said:
            self._said.add(key)
            self.problems.append(problem)

    def push(self, topic: str, msg: Any) -> None:
        """An image or a CameraInfo of one of the cameras (other topics are ignored)."""
        if topic in self.by_info:
            self.push_info(topic, msg)
        elif topic in self.feeds:
            self.push_image(topic, msg)

    def push_info(self, topic: str, msg: Any) -> None:
        feed = self.by_info[topic]
        try:
            model = CameraModel.from_camera_info(msg)
        except (ValueError, TypeError) as error:
            self._say_once(f"camera info '{topic}' (frame '{msg.header.frame_id}'): {error}")
            return
        with self._lock:  # a driver repeats one CameraInfo with every image: only a change is kept
            if feed.model is None or not model.same_as(feed.model):
                feed.models.append((stamp_ns(msg), model))

    def push_image(self, topic: str, msg: Any) -> None:
        feed = self.feeds[topic]
        stamp = stamp_ns(msg)
        horizon = stamp - int(self.config.keep_images_s * 1e9)
        with self._lock:
            feed.frame_id = feed.frame_id or str(msg.header.frame_id).lstrip("/")
            feed.images.append((stamp, msg))
            while feed.images and feed.images[0][0] < horizon:
                feed.images.popleft()

    def _view(self, feed: CameraFeed, frame_index: int, frame_stamp_ns: int) -> CameraView | None:
        """The feed's image for the frame, or None (why: in ``problems``)."""
        where = f"camera '{feed.image_topic}'"
        if feed.model is None:
            self._say_once(f"{where}: no CameraInfo on '{feed.info_topic}' (yet): its frames keep the LiDAR labels")
            return None
        with self._lock:
            images = list(feed.images)
        stamps = [stamp for stamp, _ in images]
        index = match_image(frame_stamp_ns, stamps, int(self.config.stamp_tolerance_ms * 1e6))
        if index is None:
            gap = (f"the nearest {min(abs(s - frame_stamp_ns) for s in stamps) / 1e6:.0f} ms away" if stamps
                   else "none kept")
            self.problems.append(f"{where}, frame {frame_index}: no image within "
                                 f"{self.config.stamp_tolerance_ms:g} ms of the cloud's stamp ({gap}); "
                                 "the frame keeps its LiDAR labels there")
            return None
        transform = self.camera_from_base(feed.image_topic, feed.frame_id)
        if transform is None:
            self._say_once(f"{where}: no transform from the base frame to its frame '{feed.frame_id}' on "
                           "/tf_static: its frames keep the LiDAR labels")
            return None
        model = feed.model_at(images[index][0])
        try:
            rgb = decode_image(images[index][1])
        except ImageDecodeError as error:
            self.problems.append(f"{where}, frame {frame_index}: {error}")
            return None
        if rgb.shape[:2] != (model.height, model.width):
            self.problems.append(f"{where}, frame {frame_index}: image of {rgb.shape[1]}x{rgb.shape[0]} but its "
                                 f"CameraInfo says {model.width}x{model.height}; the frame keeps its LiDAR labels")
            return None
        brightness = float(rgb[::8, ::8].mean())
        if brightness < self.config.min_brightness:
            self.dark_frames += 1
            self._say_once(f"{where}: images darker than camera.min_brightness {self.config.min_brightness:g} "
                           f"(mean {brightness:.1f} of 255 at frame {frame_index}, e.g. at night) are not used: "
                           "those frames keep their LiDAR labels (run.json: dark_frames)", key=f"{where} dark")
            return None
        feed.frames_used += 1
        return CameraView(rgb, model, np.asarray(transform, dtype=np.float64))

    def refine(self, frame_index: int, frame_stamp_ns: int, xyz_base: np.ndarray, pose: np.ndarray,
               labels: np.ndarray) -> np.ndarray:
        """The frame's labels (one per point of ``xyz_base``, the merged cloud in the base frame; ``pose``: the
        base frame in the odometry frame) refined with the cameras that have an image for it."""
        labels = np.asarray(labels, dtype=np.uint32)
        views = {topic: view for topic, feed in self.feeds.items()
                 if (view := self._view(feed, frame_index, frame_stamp_ns)) is not None}
        self.cameras_of_frame[frame_index] = list(views)
        if not views:
            return labels
        result = label_with_cameras(xyz_base, labels, list(views.values()), config=self.config,
                                    segmenter=self.segmenter)
        self.ms.append(result.ms["total"])
        refined = np.asarray(result.labels, dtype=np.uint32)
        made = np.setdiff1d(np.unique(refined[refined >= OBJECT_ID_BASE]), np.unique(labels))
        xyz = np.asarray(xyz_base, dtype=np.float64)
        world = transform_points(np.asarray(pose, dtype=np.float64), xyz)
        return self.stable.assign(world, refined, made)

    def summary(self) -> dict:
        """run.json's ``cameras``: per camera its topics and frames used; the stage's median ms."""
        return {"cameras": [{"image_topic": feed.image_topic, "info_topic": feed.info_topic,
                             "frame_id": feed.frame_id, "frames_used": feed.frames_used}
                            for feed in self.feeds.values()],
                "camera_ms_median": round(float(np.median(self.ms)), 1) if self.ms else None,
                "dark_frames": self.dark_frames}
