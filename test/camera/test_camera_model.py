"""CameraModel: projection against OpenCV and a hand-computed pixel, distortion round trips, calib parsing."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from salt_camera.camera_model import CameraModel

K = np.array([[500.0, 0.0, 320.0], [0.0, 400.0, 240.0], [0.0, 0.0, 1.0]])


def random_points(n: int = 500, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    z = rng.uniform(1.0, 30.0, n)
    x = rng.uniform(-0.5, 0.5, n) * z
    y = rng.uniform(-0.4, 0.4, n) * z
    return np.stack([x, y, z], axis=1)


def test_pinhole_hand_computed_pixel():
    model = CameraModel(width=640, height=480, K=K)
    uv, ok = model.project(np.array([[1.0, -0.5, 5.0], [0.0, 0.0, -2.0], [100.0, 0.0, 1.0]]))
    np.testing.assert_allclose(uv[0], [320 + 500 * 0.2, 240 - 400 * 0.1])
    assert ok.tolist() == [True, False, False]  # behind the camera; outside the image
    assert np.isnan(uv[1]).all()


@pytest.mark.parametrize("model_name, D", [
    ("plumb_bob", [-0.28, 0.07, 0.001, -0.0005, 0.0]),
    ("rational_polynomial", [-0.3, 0.1, 0.0005, 0.0002, -0.01, 0.05, 0.01, 0.002]),
])
def test_plumb_bob_and_rational_match_cv2(model_name, D):
    model = CameraModel(width=640, height=480, K=K, D=D, distortion_model=model_name)
    pts = random_points()
    uv, ok = model.project(pts)
    ref, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.asarray(D))
    np.testing.assert_allclose(uv[ok], ref.reshape(-1, 2)[ok], atol=1e-6)
    assert ok.sum() > 100


def test_equidistant_matches_cv2_fisheye():
    D = np.array([0.05, -0.01, 0.002, -0.0005])
    model = CameraModel(width=640, height=480, K=K, D=D, distortion_model="equidistant")
    pts = random_points()
    uv, ok = model.project(pts)
    ref, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
    np.testing.assert_allclose(uv[ok], ref.reshape(-1, 2)[ok], atol=1e-6)


@pytest.mark.parametrize("model_name, D", [
    ("plumb_bob", [-0.28, 0.07, 0.001, -0.0005, 0.0]),
    ("equidistant", [0.05, -0.01, 0.002, -0.0005]),
    ("", []),
])
def test_distortion_round_trip(model_name, D):
    model = CameraModel(width=640, height=480, K=K, D=D, distortion_model=model_name)
    pts = random_points(seed=3)
    uv, ok = model.project(pts)
    back = model.undistort_pixels(uv[ok])
    np.testing.assert_allclose(back, pts[ok, :2] / pts[ok, 2:3], atol=1e-6)


def test_points_outside_the_fov_do_not_fold_back():
    """Strong barrel distortion: the polynomial maps a far-off-axis point back into the image."""
    model = CameraModel(width=640, height=480, K=K, D=[-0.3, 0, 0, 0, 0], distortion_model="plumb_bob")
    far = np.array([[2.0, 0.0, 1.0]])  # 63 degrees off axis: radial factor 1 - 0.3 * 4 < 0
    ref, _ = cv2.projectPoints(far.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, model.D)
    assert 0 <= ref.reshape(2)[0] < 640  # plain cv2 would put it inside the image
    _, ok = model.project(far)
    assert not ok[0]


def test_from_camera_info_message_like_object():
    msg = SimpleNamespace(width=640, height=480, k=K.ravel().tolist(), d=[0.1, 0.0, 0.0, 0.0, 0.0],
                          distortion_model="plumb_bob", r=[0.0] * 9, p=[0.0] * 12)
    model = CameraModel.from_camera_info(msg)
    np.testing.assert_array_equal(model.K, K)
    np.testing.assert_array_equal(model.R, np.eye(3))  # all-zero R / P: CameraInfo's "not set"
    assert model.P.shape == (3, 4) and model.distortion_model == "plumb_bob"
    with pytest.raises(ValueError, match="distortion_model"):
        CameraModel(width=4, height=4, K=K, D=[1.0], distortion_model="kannala")


def test_from_kitti_calib_equals_kitti_projection(tmp_path):
    P2 = np.array([[721.5, 0.0, 609.6, 44.86], [0.0, 721.5, 172.9, 0.2164], [0.0, 0.0, 1.0, 0.002746]])
    R0 = np.array([[0.9999, 0.0098, -0.0074], [-0.0099, 0.9999, -0.0043], [0.0074, 0.0044, 1.0]])
    Tr = np.array([[0.0075, -0.9999, -0.0006, -0.0040], [0.0148, 0.0007, -0.9999, -0.0763],
                   [0.9999, 0.0075, 0.0148, -0.2718]])
    lines = [f"P{i}: " + " ".join(f"{v:.6e}" for v in P2.ravel()) for i in range(4)]
    lines += ["R0_rect: " + " ".join(f"{v:.6e}" for v in R0.ravel()),
              "Tr_velo_to_cam: " + " ".join(f"{v:.6e}" for v in Tr.ravel())]
    path = tmp_path / "000000.txt"
    path.write_text("\n".join(lines) + "\n")
    model, T = CameraModel.from_kitti_calib(path)
    assert (model.width, model.height) == (1242, 375)
    lidar = np.array([[10.0, 1.0, -0.5], [25.0, -3.0, 0.2]])
    rect = np.eye(4)
    rect[:3, :3] = R0
    velo = np.vstack([Tr, [0, 0, 0, 1]])
    ref = (P2 @ rect @ velo @ np.c_[lidar, np.ones(2)].T).T
    ref = ref[:, :2] / ref[:, 2:3]
    uv, ok = model.project(lidar @ T[:3, :3].T + T[:3, 3])
    np.testing.assert_allclose(uv, ref, atol=1e-6)
    assert ok.all()
