"""Pseudo-camera rig: co-visible cameras, axes meeting at one point, ablation views."""

import numpy as np

from salt_alignment.rig import (
    DEFAULT_FOCAL,
    PseudoCameraRig,
    RigGeometry,
    axes_meeting_point,
    bev_rig,
    ground_frame,
    origin_view_rig,
    pitch_range,
)


def test_default_rig_has_eight_real_camera_like_cameras() -> None:
    rig = PseudoCameraRig.build()
    cams = rig.cameras(ground_frame([1, 0, 0], [0, 0, 1], 0.0), 6.0, np.deg2rad(20))
    assert len(cams) == 8
    for cam in cams:
        assert (cam.width, cam.height) == (640, 480)
        assert cam.k[0, 0] == cam.k[1, 1] == DEFAULT_FOCAL
        r = cam.pose[:3, :3]
        assert np.allclose(r.T @ r, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)


def test_optical_axes_meet_at_one_point_for_any_primary_pose() -> None:
    rig = PseudoCameraRig.build(RigGeometry(n_cameras=6, distance=10.0), t=5.0, alpha=np.deg2rad(25))
    ground = ground_frame([0.3, 1.0, 0.05], [0.05, 0.02, 1.0], 1.7)
    for t, alpha in ((5.0, np.deg2rad(25)), (9.0, np.deg2rad(40)), (2.0, np.deg2rad(5))):
        point, spread = axes_meeting_point(rig.cameras(ground, t, alpha))
        assert spread < 1e-9
    # At the build pose the meeting point lies above the platform on the ground normal.
    point, _ = axes_meeting_point(rig.cameras(np.eye(4), 5.0, np.deg2rad(25)))
    assert np.allclose(point[:2], 0.0, atol=1e-9)
    assert np.isclose(point[2], 5.0 - 10.0 * np.tan(np.deg2rad(25)))


def test_primary_follows_motion_direction_and_ground() -> None:
    ground = ground_frame([0.0, 2.0, 0.0], [0.0, 0.0, 1.0], 1.5)  # moving along +y, ground at z = -1.5
    cam = PseudoCameraRig.build().primary(ground, 6.0, np.deg2rad(30))
    axis = cam.pose[:3, 2]
    assert np.allclose(axis, [0.0, np.cos(np.deg2rad(30)), -np.sin(np.deg2rad(30))])
    assert np.isclose(cam.pose[2, 3], 6.0 - 1.5)  # t is the height above the ground
    assert np.allclose(cam.pose[:3, 0], [1.0, 0.0, 0.0])  # image right = platform right


def test_t_moves_along_the_ground_normal() -> None:
    rig = PseudoCameraRig.build()
    ground = ground_frame([1, 0, 0], [0.1, 0.0, 1.0], 0.0)
    a = rig.primary(ground, 4.0, 0.3).pose[:3, 3]
    b = rig.primary(ground, 7.0, 0.3).pose[:3, 3]
    assert np.allclose((b - a) / 3.0, ground[:3, 2])


def test_ablation_views() -> None:
    ground = ground_frame([1, 0, 0], [0, 0, 1], 0.0)
    bev = bev_rig(ground, height_m=30.0)
    assert np.allclose(bev.pose[:3, 2], [0, 0, -1]) and np.isclose(bev.pose[2, 3], 30.0)
    assert np.allclose(bev.pose[:3, 1], [-1, 0, 0])  # image up = forward
    sensor = np.eye(4)
    sensor[2, 3] = 1.8
    origin = origin_view_rig(sensor, ground)
    assert np.allclose(origin.pose[:3, 2], [1, 0, 0]) and np.allclose(origin.pose[:3, 3], [0, 0, 1.8])


def test_pitch_range_keeps_ground_visible() -> None:
    a, b = pitch_range(6.0, max_ground_range=60.0)
    assert np.isclose(np.tan(a) * 60.0, 6.0) and a < b <= np.deg2rad(80)


def test_cameras_for_mode_selects_rig_or_ablation() -> None:
    import pytest

    from salt_alignment.rig import cameras_for_mode

    rig = PseudoCameraRig.build()
    ground = ground_frame([1, 0, 0], [0, 0, 1], 0.0)
    assert len(cameras_for_mode("pseudo", rig, ground, 6.0, 0.3)) == 8
    assert len(cameras_for_mode("bev", rig, ground, 6.0, 0.3)) == 1
    assert len(cameras_for_mode("origin", rig, ground, 6.0, 0.3)) == 1
    with pytest.raises(ValueError):
        cameras_for_mode("fisheye", rig, ground, 6.0, 0.3)
