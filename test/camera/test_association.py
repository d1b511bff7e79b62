"""associate(): projection through the LiDAR -> camera transform and the depth buffer's occlusion test."""

import numpy as np

from salt_camera.association import associate, point_segments, point_values
from salt_camera.camera_model import CameraModel
from salt_camera.matching import match_image

K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
# LiDAR x forward, y left, z up -> camera x right, y down, z forward
T_CAM_FROM_LIDAR = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                             [0.0, 0.0, 0.0, 1.0]])


def plane(x_m: float, half_m: float, step_m: float) -> np.ndarray:
    """A wall facing the sensor at x = x_m (LiDAR frame), a grid of points like a scan's."""
    y, z = np.meshgrid(np.arange(-half_m, half_m + 1e-9, step_m), np.arange(-half_m, half_m + 1e-9, step_m))
    return np.stack([np.full(y.size, x_m), y.ravel(), z.ravel()], axis=1)


def test_a_near_plane_hides_a_far_one():
    model = CameraModel(width=320, height=240, K=K)
    near = plane(5.0, 1.0, 0.1)  # covers pixels 100..220 x 60..180
    far = plane(15.0, 6.0, 0.2)  # larger; its middle is behind the near plane
    points = np.vstack([near, far])
    result = associate(points, T_CAM_FROM_LIDAR, model, depth_tolerance_m=0.5, splat_px=8)
    is_near = np.arange(len(points)) < len(near)
    assert result.visible[is_near].all()
    far_uv = result.pixel_rc[~is_near]
    behind = (np.abs(far[:, 1]) < 0.9 * 15 / 5) & (np.abs(far[:, 2]) < 0.9 * 15 / 5)  # inside the near plane's view
    far_visible = result.visible[~is_near]
    assert not far_visible[behind].any()
    in_image = (far_uv[:, 0] > 0) & (far_uv[:, 0] < 239) & (far_uv[:, 1] > 0) & (far_uv[:, 1] < 319)
    # the rest of the far plane stays visible (beyond the splat radius of the near plane's rim)
    clear = (np.abs(far[:, 1]) > 1.3 * 15 / 5) | (np.abs(far[:, 2]) > 1.3 * 15 / 5)
    assert far_visible[clear & in_image].all()
    np.testing.assert_allclose(result.depth_m[is_near], 5.0, atol=1e-5)
    # without the depth buffer every projected point counts
    assert associate(points, T_CAM_FROM_LIDAR, model, splat_px=0).visible[~is_near][behind].all()


def test_pixels_behind_and_no_return_points():
    model = CameraModel(width=320, height=240, K=K)
    points = np.array([[10.0, 0.0, 0.0], [-10.0, 0.0, 0.0], [0.0, 0.0, 0.0], [10.0, 10.0, 0.0]])
    result = associate(points, T_CAM_FROM_LIDAR, model)
    assert result.visible.tolist() == [True, False, False, False]
    assert result.pixel_rc[0].tolist() == [120, 160]
    assert result.pixel_rc.dtype == np.int32 and result.depth_m.shape == (4,)
    assert np.isnan(result.depth_m[1])


def test_point_segments_scales_a_smaller_segment_image():
    model = CameraModel(width=320, height=240, K=K)
    points = np.array([[10.0, 1.0, 0.0], [10.0, -1.0, 0.0], [-10.0, 0.0, 0.0]])  # left half, right half, behind
    result = associate(points, T_CAM_FROM_LIDAR, model)
    segments = np.zeros((60, 80), dtype=np.int32)
    segments[:, 40:] = 7
    assert point_segments(result, segments).tolist() == [0, 7, -1]


def test_match_image_nearest_within_tolerance():
    stamps = [100, 200, 300]
    assert match_image(190, stamps, 20) == 1
    assert match_image(250, stamps, 60) == 1  # a tie goes to the earlier image
    assert match_image(260, stamps, 50) == 2
    assert match_image(150, stamps, 10) is None
    assert match_image(150, [], 10) is None
    assert match_image(300, np.array([300, 100], dtype=np.int64), 0) == 0


def test_point_values_samples_a_colour_image_with_a_fill_for_unseen_points():
    model = CameraModel(width=320, height=240, K=K)
    points = np.array([[10.0, 1.0, 0.0], [10.0, -1.0, 0.0], [-10.0, 0.0, 0.0]])  # left half, right half, behind
    result = associate(points, T_CAM_FROM_LIDAR, model)
    colours = np.zeros((60, 80, 3), dtype=np.float32)
    colours[:, 40:] = (50.0, 120.0, 130.0)
    values = point_values(result, colours, fill=np.nan)
    assert values.shape == (3, 3) and values.dtype == np.float32
    np.testing.assert_array_equal(values[:2], [[0.0, 0.0, 0.0], [50.0, 120.0, 130.0]])
    assert np.isnan(values[2]).all()
