"""Keyframe selection from poses (SALT Sec. 3.2; pure core).

Frame 0 is a keyframe. Frame i becomes the next keyframe when, relative to the last
keyframe, it has moved >= ``keyframe_translation_m`` or turned >= ``keyframe_rotation_deg``, or when
``max_frames_between`` (sn - 1) frames have passed since the last keyframe without one
(as in the SALT code: with sn = 7 and a still robot, every 7th frame is a keyframe, so
the +/- floor(sn/2) superframes of the keyframes cover the sequence).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from salt_common.config import check_knobs, knob


@dataclass
class KeyframeConfig:
    """The keyframe rule's parameters (``SuperframeConfig`` extends them: the ``superframe`` node
    declares every knob under these names)."""

    keyframe_translation_m: float = knob(10.0, "translation since the last keyframe that makes a new keyframe, m",
                                         min_value=0.01, max_value=10000.0)
    keyframe_rotation_deg: float = knob(45.0, "rotation since the last keyframe that makes a new keyframe, degrees",
                                        min_value=0.01, max_value=180.0)
    window_frames: int = knob(7, "sn: frames in a superframe (centre +/- floor(sn/2)); also the largest keyframe "
                              "spacing", min_value=1, max_value=101)

    @property
    def max_frames_between(self) -> int:
        return self.window_frames - 1

    def validate(self) -> None:
        check_knobs(self)


def relative_motion(pose_a: np.ndarray, pose_b: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation deg) of pose_b relative to pose_a (4x4, base in odom)."""
    delta = np.linalg.solve(np.asarray(pose_a, dtype=np.float64), np.asarray(pose_b, dtype=np.float64))
    translation = float(np.linalg.norm(delta[:3, 3]))
    cos_angle = np.clip((np.trace(delta[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return translation, float(np.degrees(np.arccos(cos_angle)))


class KeyframeSelector:
    """Streaming keyframe rule: feed frames in order, get whether each is a keyframe."""

    def __init__(self, config: KeyframeConfig | None = None):
        self.config = config or KeyframeConfig()
        self.config.validate()
        self.last_keyframe: int | None = None
        self._last_pose: np.ndarray | None = None

    def push(self, frame_index: int, pose: np.ndarray) -> tuple[bool, int]:
        """(is_keyframe, index of the latest keyframe at or before this frame)."""
        if self.last_keyframe is None or self._last_pose is None:
            is_key = True
        else:
            translation, rotation = relative_motion(self._last_pose, pose)
            is_key = (
                translation >= self.config.keyframe_translation_m
                or rotation >= self.config.keyframe_rotation_deg
                or frame_index - self.last_keyframe > self.config.max_frames_between
            )
        if is_key:
            self.last_keyframe = int(frame_index)
            self._last_pose = np.array(pose, dtype=np.float64)
        assert self.last_keyframe is not None
        return is_key, self.last_keyframe


def select_keyframes(poses: np.ndarray, config: KeyframeConfig | None = None) -> np.ndarray:
    """Indices of the keyframes of a whole sequence of 4x4 poses (offline helper)."""
    selector = KeyframeSelector(config)
    return np.array([i for i, pose in enumerate(poses) if selector.push(i, pose)[0]], dtype=np.int64)
