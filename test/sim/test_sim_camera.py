"""`salt sim --camera`: calibrated images (pinhole + plumb_bob), CameraInfo and TF in the bag."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from salt_common.bag import list_topics, read_messages
from salt_common.pointcloud import pointcloud2_to_array
from salt_common.tf_tree import StaticTfTree, rigid_inverse
from salt_common.typestore import stamp_to_ns
from salt_sim.bag_output import write_outputs
from salt_sim.camera import camera_model, distort_normalized, make_cameras, parse_size, pixel_rays, undistort_normalized
from salt_sim.cli import main
from salt_sim.simulate import SimConfig, cameras_for, rig_for, simulate_config

BASE = ["--scenario", "urban", "--lidar", "hdl64", "--frames", "2", "--seed", "0", "--density", "0.1",
        "--start-frame", "15", "--quiet", "--no-imu"]


def _sim_bag(tmp_path, name, camera, size=(320, 180)):
    """Frames (with their in-memory camera ground truth) and the bag written from them."""
    config = SimConfig("urban", "hdl64", 2, 0, 0.15, False, False, start_frame=15, camera=camera, camera_size=size)
    frames = list(simulate_config(config))
    out = tmp_path / name
    write_outputs(frames, rig_for(config), out, cameras=cameras_for(config))
    return frames, out


@pytest.fixture(scope="module")
def day(tmp_path_factory):
    return _sim_bag(tmp_path_factory.mktemp("cam"), "day.mcap", "front")


def _camera_info(bag):
    return next(m for _, _, _, m in read_messages(bag, ["/camera/front/camera_info"]))


def test_camera_none_is_the_bag_without_camera(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    assert main([*BASE, "--out", str(tmp_path / "a" / "x.mcap")]) == 0
    assert main([*BASE, "--camera", "none", "--out", str(tmp_path / "b" / "x.mcap")]) == 0
    assert (tmp_path / "a" / "x.mcap").read_bytes() == (tmp_path / "b" / "x.mcap").read_bytes()


def test_a_camera_changes_nothing_else():
    plain = SimConfig("urban", "hdl64", 2, 0, 0.1, True, True, start_frame=15)
    with_camera = SimConfig("urban", "hdl64", 2, 0, 0.1, True, True, start_frame=15, camera="front",
                            camera_size=(64, 36))
    for a, b in zip(simulate_config(plain), simulate_config(with_camera), strict=True):
        assert not a.cameras and len(b.cameras) == 1
        for sa, sb in zip(a.sensors, b.sensors, strict=True):
            assert sa.points.tobytes() == sb.points.tobytes() and np.array_equal(sa.labels, sb.labels)
        assert len(a.imu) == len(b.imu) == 10
        assert all(np.array_equal(x.linear_acceleration, y.linear_acceleration)
                   for x, y in zip(a.imu, b.imu, strict=True))
        assert np.array_equal(a.pose, b.pose)


def test_images_are_deterministic_whatever_the_workers():
    config = SimConfig("indoor", "vlp16", 2, 3, 0.1, False, start_frame=4, camera="front", camera_size=(48, 27))
    one, two = list(simulate_config(config)), list(simulate_config(config, workers=2))
    for a, b in zip(one, two, strict=True):
        assert a.cameras[0].image.tobytes() == b.cameras[0].image.tobytes()
        assert np.array_equal(a.cameras[0].semantic, b.cameras[0].semantic)
    assert one[0].cameras[0].image.tobytes() != one[1].cameras[0].image.tobytes()
    assert (one[0].cameras[0].semantic > 0).all()   # indoors every ray meets a wall, floor or ceiling


def test_bag_has_image_camera_info_and_tf(day):
    frames, bag = day
    topics = list_topics(bag)
    assert topics["/camera/front/image_raw"] == "sensor_msgs/msg/Image"
    assert topics["/camera/front/camera_info"] == "sensor_msgs/msg/CameraInfo"
    images = list(read_messages(bag, ["/camera/front/image_raw"]))
    infos = list(read_messages(bag, ["/camera/front/camera_info"]))
    clouds = list(read_messages(bag, ["/lidar/hdl64/points"]))
    assert len(images) == len(infos) == len(clouds) == 2
    for (_, _, t_img, img), (_, _, t_info, info), (_, _, t_cloud, _), frame in zip(images, infos, clouds, frames,
                                                                                     strict=True):
        assert t_img == t_info == t_cloud == stamp_to_ns(img.header.stamp) == stamp_to_ns(info.header.stamp)
        assert img.header.frame_id == info.header.frame_id == "camera_front_optical"
        assert (img.width, img.height) == (info.width, info.height) == (320, 180)
        assert img.encoding == "rgb8" and img.step == 3 * img.width and img.is_bigendian == 0
        pixels = np.asarray(img.data, np.uint8).reshape(img.height, img.width, 3)
        assert np.array_equal(pixels, frame.cameras[0].image)
        assert info.distortion_model == "plumb_bob" and len(info.d) == 5 and np.abs(info.d).max() > 0.01
        k = np.asarray(info.k).reshape(3, 3)
        assert np.allclose(np.asarray(info.p).reshape(3, 4), np.hstack([k, np.zeros((3, 1))]))
        assert np.allclose(np.asarray(info.r), np.eye(3).ravel())
    (_, _, _, tf), = list(read_messages(bag, ["/tf_static"]))
    tree = StaticTfTree()
    assert tree.add_message(tf) == []
    assert tree.edges["camera_front_optical"][0] == "base_link"
    (camera,) = make_cameras("front", 1.73, (320, 180))
    assert np.allclose(tree.lookup("base_link", "camera_front_optical"), camera.extrinsic, atol=1e-9)
    # Optical frame: z forward (along base_link x, a little down), x right (base_link -y), y down.
    rotation = camera.extrinsic[:3, :3]
    assert rotation[:, 2] @ [1, 0, 0] > 0.99 and rotation[:, 2][2] < 0
    assert rotation[:, 0] @ [0, -1, 0] > 0.99 and rotation[:, 1] @ [0, 0, -1] > 0.99


def test_distortion_round_trip_through_opencv(day):
    """Every pixel's 3D hit point, projected by cv2.projectPoints with the bag's K and D, lands
    back on that pixel: the CameraInfo describes the rendered (distorted) image."""
    frames, bag = day
    info = _camera_info(bag)
    k, d = np.asarray(info.k).reshape(3, 3), np.asarray(info.d)
    depth = frames[0].cameras[0].depth
    model = make_cameras("front", 1.73, (info.width, info.height))[0].model
    rays = pixel_rays(model)
    hit = np.isfinite(depth.ravel())
    assert hit.mean() > 0.5
    points = rays[hit] * (depth.ravel()[hit] / rays[hit, 2])[:, None]
    projected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), k, d)
    v, u = np.mgrid[0:info.height, 0:info.width]
    expected = np.column_stack([u.ravel(), v.ravel()])[hit]
    assert np.abs(projected.reshape(-1, 2) - expected).max() < 1e-3
    # The distortion is real: the corners move by pixels, and ours inverts OpenCV's.
    corners = np.array([[0.0, 0.0], [info.width - 1.0, info.height - 1.0]])
    xy = undistort_normalized(model, corners[:, 0], corners[:, 1])
    assert np.abs(distort_normalized(model, xy) - corners).max() < 1e-6
    pinhole = xy * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
    assert np.abs(pinhole - corners).max() > 5.0
    opencv = cv2.undistortPoints(corners.reshape(-1, 1, 2), k, d, None, None, None,
                                 (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12))
    assert np.abs(opencv.reshape(-1, 2) - xy).max() < 1e-4


def test_lidar_points_land_on_pixels_of_their_class(day):
    """The bag's cloud, moved into the camera by the bag's /tf_static and projected with the bag's
    K and D, lands on pixels that render the point's class (and road looks grey, vegetation green)."""
    frames, bag = day
    info = _camera_info(bag)
    k, d = np.asarray(info.k).reshape(3, 3), np.asarray(info.d)
    tree = StaticTfTree()
    for _, _, _, msg in read_messages(bag, ["/tf_static"]):
        tree.add_message(msg)
    camera_from_lidar = tree.lookup("camera_front_optical", "hdl64")
    assert np.allclose(camera_from_lidar, rigid_inverse(tree.lookup("hdl64", "camera_front_optical")))
    (_, _, _, cloud), _ = list(read_messages(bag, ["/lidar/hdl64/points"]))
    (_, _, _, labels), _ = list(read_messages(bag, ["/gt/hdl64/labels"]))
    points = pointcloud2_to_array(cloud)
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)
    semantic = np.asarray(labels.labels) & 0xFFFF
    in_camera = xyz @ camera_from_lidar[:3, :3].T + camera_from_lidar[:3, 3]
    ahead = in_camera[:, 2] > 2.0
    pixels, _ = cv2.projectPoints(in_camera[ahead], np.zeros(3), np.zeros(3), k, d)
    pixels = np.rint(pixels.reshape(-1, 2)).astype(int)
    inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < info.width) & (pixels[:, 1] >= 0) & (pixels[:, 1] < info.height)
    pixels, semantic = pixels[inside], semantic[ahead][inside]
    assert len(pixels) > 500
    rendered = frames[0].cameras[0].semantic[pixels[:, 1], pixels[:, 0]]
    agree = rendered == semantic
    assert agree.mean() > 0.9, f"only {agree.mean():.1%} of the projected points see their own class"
    image = frames[0].cameras[0].image.astype(float)
    colour = image[pixels[:, 1], pixels[:, 0]]
    road = colour[agree & (semantic == 40)]
    green = colour[agree & np.isin(semantic, (70, 72))]
    assert len(road) > 100 and np.abs(road[:, 0] - road[:, 2]).mean() < 12   # grey
    assert len(green) > 20 and (green[:, 1] > green[:, 0]).mean() > 0.8


def test_night_images_are_dark_and_noisy(tmp_path, day):
    frames, _ = day
    night_frames, bag = _sim_bag(tmp_path, "night.mcap", "front-night")
    assert "/camera/front/image_raw" in list_topics(bag)
    day_image = frames[0].cameras[0].image.astype(float)
    night_image = night_frames[0].cameras[0].image.astype(float)
    assert np.array_equal(frames[0].cameras[0].semantic, night_frames[0].cameras[0].semantic)
    assert day_image.mean() > 80 and night_image.mean() < 12
    # What little is left is mostly noise: neighbouring pixels barely agree.
    diff = np.abs(np.diff(night_image, axis=1)).mean()
    assert diff > 3 * np.abs(np.diff(day_image, axis=1)).mean() * night_image.mean() / day_image.mean()
    assert night_image.std() < 10


def test_camera_demo_bag_is_current():
    """bags/urban64_camera.mcap (bags/make_demo_bags.sh): its first image is what the simulator renders today."""
    bag = Path(__file__).resolve().parents[2] / "bags" / "urban64_camera.mcap"
    assert bag.is_file(), f"{bag} missing: run bags/make_demo_bags.sh"
    recipe = next(line for line in (bag.parent / "make_demo_bags.sh").read_text().splitlines()
                  if line.startswith("sim ") and "--camera " in line)
    tokens = recipe.split()[1:]
    args = {tokens[i].lstrip("-"): tokens[i + 1] for i in range(0, len(tokens) - 1, 2)}
    assert args["out"] == "bags/urban64_camera.mcap"
    config = SimConfig(args["scenario"], args["lidar"], 1, 0, float(args["density"]),
                       start_frame=int(args["start-frame"]), camera=args["camera"],
                       camera_size=parse_size(args["camera-size"]))
    (frame,) = simulate_config(config)
    images = list(read_messages(bag, ["/camera/front/image_raw"]))
    assert len(images) == int(args["frames"]) == sum(1 for _ in read_messages(bag, ["/camera/front/camera_info"]))
    _, _, stamp, image = images[0]
    assert stamp == frame.stamp_ns and (image.width, image.height) == config.camera_size
    assert np.asarray(image.data).tobytes() == frame.cameras[0].image.tobytes(), (
        "the demo bag's image differs from the simulator; regenerate with bags/make_demo_bags.sh")


def test_camera_model_and_cli_checks(tmp_path, capsys):
    model = camera_model(640, 360)
    assert model.fx == 320.0 and 300 < model.cx < 340 and 160 < model.cy < 200
    with pytest.raises(ValueError):
        make_cameras("rear", 1.7)
    with pytest.raises(SystemExit):
        main([*BASE, "--camera-size", "big", "--out", str(tmp_path / "x.mcap")])
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    out = tmp_path / "night.mcap"
    loud = [a for a in BASE if a != "--quiet"]
    assert main([*loud, "--camera", "front-night", "--camera-size", "64x36", "--out", str(out)]) == 0
    assert "camera front: 2 images" in capsys.readouterr().out
    infos = [m for _, _, _, m in read_messages(out, ["/camera/front/camera_info"])]
    assert [(i.width, i.height) for i in infos] == [(64, 36)] * 2
