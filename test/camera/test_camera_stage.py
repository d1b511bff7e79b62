"""CameraStage: images matched to frames by stamp, the camera-made ids stable over frames, and every image
that cannot be used said (not dropped silently)."""

from types import SimpleNamespace

import numpy as np

from salt_camera.camera_model import CameraModel
from salt_camera.camera_stage import CameraFeed, CameraStage, StableIds
from salt_camera.frame_refine import CameraStageConfig, CameraView, label_with_cameras
from salt_camera.refine import RefineConfig
from salt_common.wire import FIRST_CAMERA_OBJECT_ID, UNSEGMENTED_OBJECT_ID

W, H, F = 160, 120, 80.0
# the camera looks along the base frame's +x (optical: z forward, x right, y down)
CAMERA_FROM_BASE = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0, 0, 0, 1.0]])


def header(stamp_ns, frame_id="cam_optical"):
    return SimpleNamespace(stamp=SimpleNamespace(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
                           frame_id=frame_id)


def camera_info():
    return SimpleNamespace(header=header(0), width=W, height=H, k=[F, 0, W / 2, 0, F, H / 2, 0, 0, 1],
                           d=[0.0] * 5, distortion_model="plumb_bob", r=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                           p=[F, 0, W / 2, 0, 0, F, H / 2, 0, 0, 0, 1, 0])


def image(stamp_ns, split_column=W // 2):
    """Left half dark red, right half bright green: two image segments."""
    pixels = np.zeros((H, W, 3), np.uint8)
    pixels[:, :split_column] = (120, 20, 20)
    pixels[:, split_column:] = (20, 220, 20)
    return SimpleNamespace(header=header(stamp_ns), height=H, width=W, encoding="rgb8", step=W * 3,
                           is_bigendian=0, data=pixels.tobytes())


def scene(seed=0):
    """Two unsegmented boxes in front of the camera, one left (+y) at 6 m, one right (-y) at 9 m."""
    rng = np.random.default_rng(seed)
    left = rng.uniform((5.8, 0.5, -0.5), (6.2, 1.5, 0.5), (300, 3))
    right = rng.uniform((8.8, -1.5, -0.5), (9.2, -0.5, 0.5), (300, 3))
    return np.vstack([left, right])


def stage(**config):
    feed = CameraFeed("/cam/image_raw", "/cam/camera_info")
    return CameraStage([feed], CameraStageConfig(**config), lambda topic, frame_id: CAMERA_FROM_BASE)


def test_unsegmented_points_get_camera_ids_that_stay_over_frames():
    cameras = stage()
    cameras.push("/cam/camera_info", camera_info())
    results = []
    for frame in range(3):
        stamp = frame * 100_000_000
        cameras.push("/cam/image_raw", image(stamp))
        xyz = scene(frame)
        pose = np.eye(4)
        labels = np.full(len(xyz), UNSEGMENTED_OBJECT_ID, np.uint32)
        results.append(cameras.refine(frame, stamp, xyz, pose, labels))
    for out in results:
        assert (out >= FIRST_CAMERA_OBJECT_ID).all()
        assert len(np.unique(out[:300])) == 1 and len(np.unique(out[300:])) == 1 and out[0] != out[300]
    assert results[0][0] == results[1][0] == results[2][0]  # the same box keeps its id
    assert results[0][300] == results[2][300]
    assert cameras.cameras_of_frame == {0: ["/cam/image_raw"], 1: ["/cam/image_raw"], 2: ["/cam/image_raw"]}
    assert cameras.summary()["cameras"][0]["frames_used"] == 3


def test_frames_without_a_usable_image_keep_their_labels_and_say_why():
    cameras = stage(stamp_tolerance_ms=30.0)
    xyz = scene()
    labels = np.full(len(xyz), UNSEGMENTED_OBJECT_ID, np.uint32)
    np.testing.assert_array_equal(cameras.refine(0, 0, xyz, np.eye(4), labels), labels)  # no CameraInfo yet
    cameras.push("/cam/camera_info", camera_info())
    cameras.push("/cam/image_raw", image(0))
    np.testing.assert_array_equal(cameras.refine(1, 100_000_000, xyz, np.eye(4), labels), labels)  # 100 ms off
    bad = image(200_000_000)
    bad.encoding = "yuv422_yuy2"
    cameras.push("/cam/image_raw", bad)
    np.testing.assert_array_equal(cameras.refine(2, 200_000_000, xyz, np.eye(4), labels), labels)
    said = "\n".join(cameras.problems)
    assert "no CameraInfo on '/cam/camera_info'" in said
    assert "frame 1: no image within 30 ms" in said and "100 ms away" in said
    assert "frame 2" in said and "'yuv422_yuy2'" in said
    assert cameras.cameras_of_frame == {0: [], 1: [], 2: []}


def test_stable_ids_reuse_an_earlier_id_once_per_frame():
    ids = StableIds(voxel_m=0.5, min_share=0.3, first_id=FIRST_CAMERA_OBJECT_ID)
    world = np.r_[np.zeros((10, 3)), np.full((10, 3), 5.0)]
    first = ids.assign(world, np.r_[np.full(10, 7), np.full(10, 8)].astype(np.uint32), np.array([7, 8]))
    assert first[0] == FIRST_CAMERA_OBJECT_ID and first[10] == FIRST_CAMERA_OBJECT_ID + 1
    # the next frame: both pieces made again under other ids, plus one piece in a new place
    world2 = np.r_[world, np.full((5, 3), -9.0)]
    again = ids.assign(world2, np.r_[np.full(10, 3), np.full(10, 4), np.full(5, 5)].astype(np.uint32),
                       np.array([3, 4, 5]))
    assert again[0] == first[0] and again[10] == first[10] and again[20] == FIRST_CAMERA_OBJECT_ID + 2
    # two pieces on the voxels of one earlier id: only the first takes it
    split = ids.assign(world[:10], np.r_[np.full(5, 1), np.full(5, 2)].astype(np.uint32), np.array([1, 2]))
    assert len(np.unique(split)) == 2 and first[0] in split


def test_a_dark_image_is_not_used_and_said():
    cameras = stage()
    cameras.push("/cam/camera_info", camera_info())
    dark = image(0)
    dark.data = (np.frombuffer(dark.data, np.uint8) // 20).tobytes()  # night: mean luma ~4
    cameras.push("/cam/image_raw", dark)
    xyz = scene()
    labels = np.full(len(xyz), UNSEGMENTED_OBJECT_ID, np.uint32)
    np.testing.assert_array_equal(cameras.refine(0, 0, xyz, np.eye(4), labels), labels)
    assert cameras.dark_frames == 1 and cameras.cameras_of_frame == {0: []}
    assert any("darker than camera.min_brightness" in problem for problem in cameras.problems)


def test_the_frame_passes_the_points_image_colours_to_the_colour_knobs():
    rng = np.random.default_rng(3)
    box = rng.uniform((5.8, 0.5, -0.5), (6.2, 1.5, 0.5), (300, 3))  # dark red, left half of the image
    base = rng.uniform((5.8, 0.5, -0.62), (6.2, 1.5, -0.58), (40, 3))  # ground just under it, red too
    lawn = rng.uniform((6.0, -2.0, -0.62), (8.0, -0.5, -0.58), (200, 3))  # ground in the green half
    xyz = np.vstack([box, base, lawn])
    labels = np.r_[np.full(300, 1005), np.full(240, 7)].astype(np.uint32)
    model = CameraModel.from_camera_info(camera_info())
    view = CameraView(np.frombuffer(image(0).data, np.uint8).reshape(H, W, 3), model, CAMERA_FROM_BASE)

    def run(**knobs):
        config = CameraStageConfig(refine=RefineConfig(refine_ground=False, **knobs))
        return label_with_cameras(xyz, labels, [view], is_ground=labels < 1000, config=config)

    joined = run(ground_to_objects_m=0.5)
    assert joined.stats.ground_points_to_objects > 30
    assert (joined.labels[300:340] == 1005).mean() > 0.75 and (joined.labels[340:] == 7).all()
    np.testing.assert_array_equal(run().labels, labels)  # off by default
