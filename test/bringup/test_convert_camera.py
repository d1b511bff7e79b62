"""`salt convert-kitti --images DIR --calib DIR`: Image, CameraInfo and the LiDAR->camera /tf_static.

TF direction under test: parent = the LiDAR frame, child = camera_<name>_optical, transform =
T_lidar_camera = inverse(Tr_velo_to_cam), so pixel ~ P · [R · inverse(T) · X; 1] = P2 · R0_rect · Tr · X.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from salt_bringup.convert import camera_in_lidar, main, read_kitti_calib, read_png
from salt_common.bag import list_topics, read_messages
from salt_common.pointcloud import pointcloud2_to_array
from salt_common.tf_tree import StaticTfTree, rigid_inverse
from salt_common.typestore import stamp_to_ns

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
KITTI_OBJECT = SHARED / "real-camera" / "kitti-object"
RELLIS = SHARED / "real-labelled" / "rellis3d-offroad"
NO_SHARED = "../shared/data (the real KITTI object / RELLIS-3D frames) is not next to this checkout"

# KITTI's own numbers (object benchmark, drive of frame 000000): P2 has a baseline column.
P2 = np.array([[707.0493, 0.0, 604.0814, 45.75831], [0.0, 707.0493, 180.5066, -0.3454157],
               [0.0, 0.0, 1.0, 0.004981016]])
R0 = np.array([[0.9999128, 0.01009263, -0.008511932], [-0.01012729, 0.9999406, -0.004037671],
               [0.008470675, 0.004123522, 0.9999556]])
TR = np.array([[0.006927964, -0.9999722, -0.002757829, -0.02457729],
               [-0.001162982, 0.002749836, -0.9999955, -0.06127237],
               [0.9999753, 0.006931141, -0.001143899, -0.3321029]])


def _calib_text(p2: np.ndarray, r0: np.ndarray, tr: np.ndarray) -> str:
    def row(values):
        return " ".join(f"{v:.12e}" for v in np.asarray(values).ravel())
    p0 = np.hstack([p2[:, :3], np.zeros((3, 1))])
    return (f"P0: {row(p0)}\nP1: {row(p0)}\nP2: {row(p2)}\nP3: {row(p2)}\nR0_rect: {row(r0)}\n"
            f"Tr_velo_to_cam: {row(tr)}\nTr_imu_to_velo: {row(np.eye(4)[:3])}\n\n")


def _kitti_folder(root: Path, n: int = 3) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """n scans with images and calibrations; the last scan's calibration differs."""
    rng = np.random.default_rng(4)
    for name in ("velodyne", "image_2", "calib"):
        (root / name).mkdir(parents=True)
    images, trs = [], []
    for i in range(n):
        scan = rng.normal(0, 10, (500, 4)).astype(np.float32)
        scan.tofile(root / "velodyne" / f"{i:06d}.bin")
        v, u = np.mgrid[0:37, 0:61]
        image = np.stack([u * 4, v * 6, (u + v + 40 * i) % 256], axis=2).astype(np.uint8)
        image[5:9, 10:20] = rng.integers(0, 256, (4, 10, 3))
        cv2.imwrite(str(root / "image_2" / f"{i:06d}.png"), image[:, :, ::-1])  # cv2 writes BGR
        tr = TR.copy()
        if i == n - 1:
            tr[:, 3] += (0.1, -0.05, 0.2)
        (root / "calib" / f"{i:06d}.txt").write_text(_calib_text(P2, R0, tr))
        images.append(image)
        trs.append(np.vstack([tr, [0, 0, 0, 1]]))
    return images, trs


def _convert(root: Path, out: Path, *extra: str) -> Path:
    assert main([str(root / "velodyne"), "--out", str(out), "--images", str(root / "image_2"),
                 "--calib", str(root / "calib"), *extra]) == 0
    return out


def _tf_messages(bag: Path) -> list:
    return [(stamp, msg) for _, _, stamp, msg in read_messages(bag, ["/tf_static"])]


def test_images_camera_info_and_tf_static(tmp_path):
    images, trs = _kitti_folder(tmp_path / "kitti")
    bag = _convert(tmp_path / "kitti", tmp_path / "cam.mcap")
    assert list_topics(bag) == {"/lidar/velodyne/points": "sensor_msgs/msg/PointCloud2",
                                "/camera/front/image_raw": "sensor_msgs/msg/Image",
                                "/camera/front/camera_info": "sensor_msgs/msg/CameraInfo",
                                "/tf_static": "tf2_msgs/msg/TFMessage"}
    clouds = list(read_messages(bag, ["/lidar/velodyne/points"]))
    shown = list(read_messages(bag, ["/camera/front/image_raw"]))
    infos = list(read_messages(bag, ["/camera/front/camera_info"]))
    assert len(clouds) == len(shown) == len(infos) == 3
    for (_, _, t_cloud, cloud), (_, _, t_image, msg), (_, _, t_info, info), image in zip(
            clouds, shown, infos, images, strict=True):
        assert t_cloud == t_image == t_info == stamp_to_ns(msg.header.stamp) == stamp_to_ns(info.header.stamp)
        assert cloud.header.frame_id == "velodyne"
        assert msg.header.frame_id == info.header.frame_id == "camera_front_optical"
        assert (msg.encoding, msg.width, msg.height, msg.step) == ("rgb8", 61, 37, 61 * 3)
        assert np.array_equal(np.asarray(msg.data).reshape(37, 61, 3), image)
        assert (info.width, info.height, info.distortion_model) == (61, 37, "plumb_bob")
        assert np.array_equal(info.d, np.zeros(5))
        assert np.allclose(np.asarray(info.k).reshape(3, 3), P2[:, :3], atol=1e-9)
        assert np.allclose(np.asarray(info.r).reshape(3, 3), R0, atol=1e-12)
        assert np.allclose(np.asarray(info.p).reshape(3, 4), P2, atol=1e-12)
    # /tf_static: once at the first scan, again where the calibration changes (the last scan).
    tfs = _tf_messages(bag)
    assert [stamp for stamp, _ in tfs] == [clouds[0][2], clouds[2][2]]
    for (_, msg), tr in zip(tfs, (trs[0], trs[2]), strict=True):
        (edge,) = msg.transforms
        assert (edge.header.frame_id, edge.child_frame_id) == ("velodyne", "camera_front_optical")
        tree = StaticTfTree()
        assert tree.add_message(msg) == []
        lidar_camera = tree.lookup("velodyne", "camera_front_optical")   # T_lidar_camera
        assert np.allclose(lidar_camera, np.linalg.inv(tr), atol=2e-6)
        assert np.allclose(rigid_inverse(lidar_camera), tr, atol=2e-6)  # = Tr_velo_to_cam
        # The documented projection equals KITTI's P2 · R0_rect · Tr_velo_to_cam.
        x = np.array([[5.0, 1.0, -0.5, 1.0], [20.0, -4.0, 1.0, 1.0]]).T
        ours = P2 @ np.vstack([R0 @ (rigid_inverse(lidar_camera) @ x)[:3], np.ones(2)])
        kitti = P2 @ np.vstack([R0 @ (tr @ x)[:3], np.ones(2)])
        assert np.allclose(ours[:2] / ours[2], kitti[:2] / kitti[2], atol=1e-3)


def test_camera_name_compression_and_without_camera(tmp_path):
    _kitti_folder(tmp_path / "kitti", 2)
    bag = _convert(tmp_path / "kitti", tmp_path / "left.mcap", "--camera", "left", "--compression", "zstd")
    topics = list_topics(bag)
    assert "/camera/left/image_raw" in topics and "/camera/left/camera_info" in topics
    assert {msg.transforms[0].child_frame_id for _, msg in _tf_messages(bag)} == {"camera_left_optical"}
    assert main([str(tmp_path / "kitti" / "velodyne"), "--out", str(tmp_path / "plain.mcap")]) == 0
    assert set(list_topics(tmp_path / "plain.mcap")) == {"/lidar/velodyne/points"}


def test_bad_camera_arguments(tmp_path, capsys):
    _kitti_folder(tmp_path / "kitti", 2)
    velodyne = str(tmp_path / "kitti" / "velodyne")
    with pytest.raises(SystemExit):
        main([velodyne, "--out", str(tmp_path / "a.mcap"), "--images", str(tmp_path / "kitti" / "image_2")])
    assert "--images and --calib go together" in capsys.readouterr().err
    (tmp_path / "kitti" / "image_2" / "000001.png").unlink()
    with pytest.raises(SystemExit):
        _convert(tmp_path / "kitti", tmp_path / "b.mcap")
    assert "000001.png" in capsys.readouterr().err
    (tmp_path / "kitti" / "calib" / "000000.txt").write_text("P2: 1 2 3\n")
    with pytest.raises(ValueError, match="R0_rect"):
        read_kitti_calib(tmp_path / "kitti" / "calib" / "000000.txt")


@pytest.mark.parametrize("kind", ["rgb", "grey", "rgba", "grey16", "rgb16", "palette", "flat"])
def test_png_reader_matches_opencv(tmp_path, kind):
    """numpy + zlib PNG decoding (every filter type appears in libpng's adaptive choice)."""
    rng = np.random.default_rng(1)
    v, u = np.mgrid[0:29, 0:47]
    smooth = np.stack([u * 5, v * 8, (u * v) % 256], axis=2)
    image = np.clip(smooth + rng.integers(0, 30, smooth.shape), 0, 255).astype(np.uint8)
    path = tmp_path / f"{kind}.png"
    if kind == "palette":
        from PIL import Image
        Image.fromarray(image).convert("P", palette=Image.Palette.ADAPTIVE, colors=200).save(path)
        expected = np.asarray(Image.open(path).convert("RGB"))
    else:
        data = {"rgb": image, "grey": image[:, :, 0], "rgba": np.dstack([image, image[:, :, :1]]),
                "grey16": image[:, :, 0].astype(np.uint16) * 257 + 3, "rgb16": image.astype(np.uint16) * 251,
                "flat": np.full_like(image, 77)}[kind]
        written = data[:, :, [2, 1, 0, 3][:data.shape[2]]] if data.ndim == 3 else data
        assert cv2.imwrite(str(path), written)
        expected = data[:, :, :3] if data.ndim == 3 else data[:, :, None]
    pixels, encoding = read_png(path)
    assert encoding == {"rgb": "rgb8", "grey": "mono8", "rgba": "rgb8", "grey16": "mono16", "rgb16": "rgb16",
                        "palette": "rgb8", "flat": "rgb8"}[kind]
    assert np.array_equal(pixels, expected.reshape(pixels.shape)) and pixels.dtype == expected.dtype
    (tmp_path / "x.png").write_bytes(b"nope")
    with pytest.raises(ValueError, match="not a PNG"):
        read_png(tmp_path / "x.png")


def test_camera_in_lidar_is_the_rigid_inverse():
    tr = np.vstack([TR, [0, 0, 0, 1]])
    inverse = camera_in_lidar(tr)
    assert np.allclose(inverse @ tr, np.eye(4), atol=2e-6)
    assert np.allclose(inverse[:3, :3] @ inverse[:3, :3].T, np.eye(3), atol=1e-12)


def _boxes(path: Path) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """(2D box, dimensions h w l, bottom centre in the rectified camera, rotation_y) of KITTI objects."""
    boxes = []
    for line in path.read_text().splitlines():
        fields = line.split()
        if fields and fields[0] != "DontCare":
            values = np.array([float(v) for v in fields[1:]])
            boxes.append((values[3:7], values[7:10], values[10:13], float(values[13])))
    return boxes


@pytest.mark.skipif(not KITTI_OBJECT.is_dir(), reason=NO_SHARED)
def test_real_kitti_object_frames_end_to_end(tmp_path):
    """The real KITTI frames: images decode as OpenCV does, and the LiDAR points inside each labelled
    3D box, moved by the bag's /tf_static and projected by its CameraInfo, fall in the object's 2D box."""
    bag = _convert(KITTI_OBJECT, tmp_path / "kitti.mcap", "--compression", "zstd")
    clouds = list(read_messages(bag, ["/lidar/velodyne/points"]))
    shown = list(read_messages(bag, ["/camera/front/image_raw"]))
    infos = list(read_messages(bag, ["/camera/front/camera_info"]))
    tfs = _tf_messages(bag)
    assert len(clouds) == len(shown) == len(infos) == 3
    assert len(tfs) == 2  # frame 000000 has its own calibration, 000001 and 000002 share one
    inside_total = 0
    for index, ((_, _, stamp, cloud), (_, _, _, image), (_, _, _, info)) in enumerate(
            zip(clouds, shown, infos, strict=True)):
        stem = f"{index:06d}"
        expected = cv2.cvtColor(cv2.imread(str(KITTI_OBJECT / "image_2" / f"{stem}.png")), cv2.COLOR_BGR2RGB)
        assert (image.height, image.width) == expected.shape[:2] == (info.height, info.width)
        assert np.array_equal(np.asarray(image.data).reshape(expected.shape), expected)
        calib = read_kitti_calib(KITTI_OBJECT / "calib" / f"{stem}.txt")
        assert np.allclose(np.asarray(info.p).reshape(3, 4), calib["P2"])
        tree = StaticTfTree()
        for tf_stamp, msg in tfs:
            if tf_stamp <= stamp:
                tree.add_message(msg)
        camera_from_lidar = tree.lookup("camera_front_optical", cloud.header.frame_id)
        assert np.allclose(camera_from_lidar, calib["Tr_velo_to_cam"], atol=2e-6)
        points = pointcloud2_to_array(cloud)
        xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)
        rect = (xyz @ camera_from_lidar[:3, :3].T + camera_from_lidar[:3, 3]) @ np.asarray(info.r).reshape(3, 3).T
        p = np.asarray(info.p).reshape(3, 4)
        for box2d, (h, w, length), bottom, ry in _boxes(KITTI_OBJECT / "label_2" / f"{stem}.txt"):
            centre = bottom - (0.0, h / 2.0, 0.0)
            c, s = np.cos(ry), np.sin(ry)
            d = rect - centre
            local = np.stack([c * d[:, 0] - s * d[:, 2], d[:, 1], s * d[:, 0] + c * d[:, 2]], axis=1)
            inside = np.all(np.abs(local) <= (length / 2, h / 2 * 0.9, w / 2), axis=1)
            if inside.sum() < 10:
                continue
            homogeneous = np.column_stack([rect[inside], np.ones(int(inside.sum()))]) @ p.T
            uv = homogeneous[:, :2] / homogeneous[:, 2:]
            margin = 3.0
            in_box = ((uv[:, 0] >= box2d[0] - margin) & (uv[:, 0] <= box2d[2] + margin)
                      & (uv[:, 1] >= box2d[1] - margin) & (uv[:, 1] <= box2d[3] + margin))
            assert in_box.mean() > 0.95, f"{stem}: {in_box.mean():.0%} of a box's points project into its 2D box"
            inside_total += int(inside.sum())
    assert inside_total > 200


@pytest.mark.skipif(not RELLIS.is_dir(), reason=NO_SHARED)
def test_real_rellis_frame(tmp_path):
    bag = _convert(RELLIS, tmp_path / "rellis.mcap", "--compression", "zstd")
    (_, _, _, image), = list(read_messages(bag, ["/camera/front/image_raw"]))
    (_, _, _, info), = list(read_messages(bag, ["/camera/front/camera_info"]))
    (_, _, _, cloud), = list(read_messages(bag, ["/lidar/velodyne/points"]))
    assert (image.width, image.height, image.encoding) == (1920, 1200, "rgb8") == (info.width, info.height, "rgb8")
    expected = cv2.cvtColor(cv2.imread(str(RELLIS / "image_2" / "000000.png")), cv2.COLOR_BGR2RGB)
    assert np.array_equal(np.asarray(image.data).reshape(expected.shape), expected)
    calib = read_kitti_calib(RELLIS / "calib" / "000000.txt")
    assert np.allclose(np.asarray(info.k).reshape(3, 3), calib["P2"][:, :3])
    (_, msg), = _tf_messages(bag)
    tree = StaticTfTree()
    tree.add_message(msg)
    camera_from_lidar = tree.lookup("camera_front_optical", "velodyne")
    points = pointcloud2_to_array(cloud)
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)
    xyz = xyz[np.linalg.norm(xyz, axis=1) > 0.5]
    cam = xyz @ camera_from_lidar[:3, :3].T + camera_from_lidar[:3, 3]
    ahead = cam[:, 2] > 1.0
    uv = cam[ahead] @ np.asarray(info.k).reshape(3, 3).T
    uv = uv[:, :2] / uv[:, 2:]
    seen = (uv[:, 0] >= 0) & (uv[:, 0] < 1920) & (uv[:, 1] >= 0) & (uv[:, 1] < 1200)
    assert seen.sum() > 5000   # the camera looks where the LiDAR does
