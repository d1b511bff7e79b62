"""`--cameras none|auto|TOPIC,...`: the cameras of a bag's topics (salt_bringup.camera_topics)."""

import pytest

from salt_bringup.camera_topics import choose_cameras, find_cameras

IMAGE, COMPRESSED, INFO = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/CameraInfo"
TOPICS = {
    "/lidar/top/points": "sensor_msgs/msg/PointCloud2",
    "/camera/front/image_raw": IMAGE,
    "/camera/front/image_raw/compressed": COMPRESSED,
    "/camera/front/camera_info": INFO,
    "/camera/left/image_color/compressed": COMPRESSED,
    "/camera/left/camera_info": INFO,
    "/camera/rear/image_raw": IMAGE,  # no CameraInfo
    "/gt/camera/image_raw": IMAGE,
}


def test_auto_finds_each_camera_once_with_its_info():
    cameras, notes = find_cameras(TOPICS)
    assert [(c.image_topic, c.info_topic, c.compressed) for c in cameras] == [
        ("/camera/front/image_raw", "/camera/front/camera_info", False),
        ("/camera/left/image_color/compressed", "/camera/left/camera_info", True),
    ]
    assert any("/camera/rear/image_raw" in note and "no CameraInfo" in note for note in notes)
    assert any("/camera/front/image_raw/compressed" in note and "already read" in note for note in notes)


def test_none_and_named():
    assert choose_cameras("none", TOPICS, "bag b") == ([], [])
    chosen, _ = choose_cameras("/camera/left/image_color/compressed", TOPICS, "bag b")
    assert [c.info_topic for c in chosen] == ["/camera/left/camera_info"]
    chosen, _ = choose_cameras("auto", TOPICS, "bag b")
    assert len(chosen) == 2


@pytest.mark.parametrize(("topic", "why"), [
    ("/lidar/top/points", "a sensor_msgs/msg/PointCloud2, not an image"),
    ("/camera/rear/image_raw", "an image without CameraInfo"),
    ("/nope", "not a topic there"),
])
def test_a_named_topic_that_is_no_camera_is_refused_by_name(topic, why):
    with pytest.raises(ValueError, match=why) as error:
        choose_cameras(topic, TOPICS, "bag b")
    assert "/camera/front/image_raw" in str(error.value) and "bag b" in str(error.value)


def test_a_bag_without_cameras():
    assert find_cameras({"/lidar/points": "sensor_msgs/msg/PointCloud2"}) == ([], [])


def test_live_cameras_name_their_info_and_type():
    from salt_bringup.camera_setup import live_camera_section

    section = live_camera_section("/cam/front/image_raw, /cam/left/image_color/compressed", "/base_link")
    assert section["info_topics"] == ["/cam/front/camera_info", "/cam/left/camera_info"]
    assert section["image_types"] == ["sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"]
    assert section["camera_extrinsics"] == [0.0] and section["base_frame"] == "base_link"  # from /tf_static
    assert live_camera_section("none", "base_link") == {}
    for bad in ("auto", "cam/image_raw", ","):
        with pytest.raises(ValueError, match="give the robot's image topics"):
            live_camera_section(bad, "base_link")
