"""A rectified image's CameraInfo (no distortion, R and P beyond K: KITTI's image_2 as `salt convert-kitti`
writes it) projects as P · [R · X; 1], the same pixels as KITTI's P2 · R0_rect · Tr_velo_to_cam · X."""

from types import SimpleNamespace

import numpy as np

from salt_camera.camera_model import CameraModel

P2 = np.array([[707.0493, 0.0, 604.0814, 45.75831], [0.0, 707.0493, 180.5066, -0.3454157],
               [0.0, 0.0, 1.0, 0.004981016]])
R0 = np.array([[0.9999128, 0.01009263, -0.008511932], [-0.01012729, 0.9999406, -0.004037671],
               [0.008470675, 0.004123522, 0.9999556]])
TR = np.vstack([[[0.006927964, -0.9999722, -0.002757829, -0.02457729],
                 [-0.001162982, 0.002749836, -0.9999955, -0.06127237],
                 [0.9999753, 0.006931141, -0.001143899, -0.3321029]], [0, 0, 0, 1]])


def test_rectified_camera_info_projects_as_kitti():
    info = SimpleNamespace(width=1242, height=375, k=P2[:, :3].ravel(), d=np.zeros(5), distortion_model="plumb_bob",
                           r=R0.ravel(), p=P2.ravel())
    model = CameraModel.from_camera_info(info)
    rng = np.random.default_rng(0)
    lidar = np.c_[rng.uniform(5, 40, 500), rng.uniform(-10, 10, 500), rng.uniform(-1.5, 2, 500)]
    camera = lidar @ TR[:3, :3].T + TR[:3, 3]  # the TF the bag holds: Tr_velo_to_cam
    uv, inside = model.project(camera)
    kitti = (P2 @ np.vstack([R0 @ camera.T, np.ones(len(lidar))])).T
    expected = kitti[:, :2] / kitti[:, 2:]
    assert inside.sum() > 100
    np.testing.assert_allclose(uv[inside], expected[inside], atol=1e-6)
    # the same calibration through from_kitti_calib's K · T (rectification folded into T)
    shift = np.eye(4)
    shift[:3, 3] = np.linalg.solve(P2[:, :3], P2[:, 3])
    rect = np.eye(4)
    rect[:3, :3] = R0
    folded = shift @ rect @ TR
    pinhole = CameraModel(width=1242, height=375, K=P2[:, :3])
    uv_folded, inside_folded = pinhole.project(lidar @ folded[:3, :3].T + folded[:3, 3])
    np.testing.assert_array_equal(inside_folded, inside)
    np.testing.assert_allclose(uv_folded[inside], uv[inside], atol=1e-6)


def test_a_raw_image_with_distortion_keeps_the_k_d_path():
    info = SimpleNamespace(width=640, height=360, k=[320.0, 0, 320, 0, 320, 180, 0, 0, 1], d=[-0.1, 0.02, 0, 0, 0],
                           distortion_model="plumb_bob", r=np.eye(3).ravel(),
                           p=[320.0, 0, 320, 0, 0, 320, 180, 0, 0, 0, 1, 0])
    model = CameraModel.from_camera_info(info)
    uv, inside = model.project(np.array([[0.0, 0.0, 5.0], [1.0, 0.5, 5.0]]))
    assert inside.all()
    np.testing.assert_allclose(uv[0], [320, 180])
    r2 = 0.2 ** 2 + 0.1 ** 2
    scale = 1 - 0.1 * r2 + 0.02 * r2 ** 2
    np.testing.assert_allclose(uv[1], [320 + 320 * 0.2 * scale, 180 + 320 * 0.1 * scale], atol=1e-9)
