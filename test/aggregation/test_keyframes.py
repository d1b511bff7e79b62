"""Keyframe rule: translation >= 10 m, rotation >= 45 deg, or sn - 1 frames without one."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from salt_aggregation.keyframes import (
    KeyframeConfig,
    KeyframeSelector,
    relative_motion,
    select_keyframes,
)


def poses_along(steps_m: list[float] | None = None, yaw_deg: list[float] | None = None) -> np.ndarray:
    n = len(steps_m if steps_m is not None else yaw_deg)
    out = np.repeat(np.eye(4)[None], n, axis=0)
    if steps_m is not None:
        out[:, 0, 3] = np.cumsum(steps_m)
    if yaw_deg is not None:
        out[:, :3, :3] = Rotation.from_euler("z", np.cumsum(yaw_deg)[:, None], degrees=True).as_matrix()
    return out


def test_still_robot_gets_a_keyframe_every_sn_frames():
    np.testing.assert_array_equal(select_keyframes(poses_along([0.0] * 20)), [0, 7, 14])
    np.testing.assert_array_equal(select_keyframes(poses_along([0.0] * 10), KeyframeConfig(window_frames=3)),
                                  [0, 3, 6, 9])


def test_translation_threshold_is_inclusive():
    # 2.5 m per frame: 10 m (exactly the threshold) after 4 frames
    np.testing.assert_array_equal(select_keyframes(poses_along([0.0] + [2.5] * 9)), [0, 4, 8])
    np.testing.assert_array_equal(select_keyframes(poses_along([0.0] + [2.4] * 9)), [0, 5])


def test_rotation_threshold():
    np.testing.assert_array_equal(select_keyframes(poses_along(yaw_deg=[0.0] + [20.0] * 6)), [0, 3, 6])
    translation, rotation = relative_motion(np.eye(4), poses_along(yaw_deg=[45.0])[0])
    assert translation == pytest.approx(0.0) and rotation == pytest.approx(45.0)


def test_selector_reports_latest_keyframe():
    selector = KeyframeSelector()
    results = [selector.push(i, pose) for i, pose in enumerate(poses_along([0.0] * 9))]
    assert [key for key, _ in results] == [True] + [False] * 6 + [True, False]
    assert [latest for _, latest in results] == [0] * 7 + [7, 7]


def test_bad_config_is_refused():
    for bad, name in (({"window_frames": 0}, "window_frames"),
                      ({"keyframe_translation_m": 0.0}, "keyframe_translation_m"),
                      ({"keyframe_rotation_deg": 270.0}, "keyframe_rotation_deg")):
        with pytest.raises(ValueError, match=name):
            KeyframeSelector(KeyframeConfig(**bad))
