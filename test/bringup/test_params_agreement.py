"""Parameters that must agree across nodes come from one place (issue 19, item 6): a user sets any
one of them and the others follow; two set differently are refused, naming both keys. Before, a
``segmentation.cameras`` that differed from ``pseudo_camera.cameras`` ran with ``problems: []``
(PQ 19.9, LSTQ 0); that count is now carried by the pseudo-images themselves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from salt_bringup.bag_index import summarise_bag
from salt_bringup.graph import GRAPHS
from salt_bringup.params_file import resolve_label_params
from salt_common.bag import read_messages
from salt_common.tf_tree import transform_matrix
from salt_common.transforms import xyzquat_to_matrix

CAMPUS = Path(__file__).resolve().parents[2] / "bags" / "campus3.mcap"


def live(user: dict, graph: str = "salt") -> dict:
    return resolve_label_params(GRAPHS[graph], user, None, None, Path("/tmp/salt-agreement-run"), None)


def test_the_camera_count_is_said_once_the_segmentation_takes_it_from_the_images():
    """Each PseudoImage carries camera_count: no second count exists to disagree (a mismatch ran at PQ 19.9)."""
    params = live({"pseudo_camera": {"cameras": 6}})
    assert params["pseudo_camera"]["cameras"] == 6 and "cameras" not in params["segmentation"]
    with pytest.raises(ValueError, match=r"segmentation\.cameras is no longer a parameter.*pseudo_camera\.cameras"):
        live({"pseudo_camera": {"cameras": 8}, "segmentation": {"cameras": 4}})


def test_sensor_height_and_ground_height_follow_each_other():
    params = live({"ground_split": {"sensor_height_m": 1.73}})
    assert params["pseudo_camera"]["ground_height_m"] == -1.73
    params = live({"pseudo_camera": {"ground_height_m": -0.4}})
    assert params["ground_split"]["sensor_height_m"] == 0.4
    live({"ground_split": {"sensor_height_m": 1.0}, "pseudo_camera": {"ground_height_m": -1.0}})
    with pytest.raises(ValueError, match=r"ground_split\.sensor_height_m = 1\.73 disagrees with "
                                         r"pseudo_camera\.ground_height_m = 0\.0"):
        live({"ground_split": {"sensor_height_m": 1.73}, "pseudo_camera": {"ground_height_m": 0.0}})


def test_a_users_sensor_height_overrides_the_estimate_on_both_nodes(tmp_path):
    summary = summarise_bag(CAMPUS)
    params = resolve_label_params(GRAPHS["salt"], {"ground_split": {"sensor_height_m": 1.5}}, summary, CAMPUS,
                                  tmp_path, None)
    assert params["ground_split"]["sensor_height_m"] == 1.5 and params["pseudo_camera"]["ground_height_m"] == -1.5


def test_live_lidar_topics_from_any_node_reach_every_node():
    params = live({"writer": {"lidar_topics": ["/velodyne_points"]}}, graph="baseline")
    assert params["odometry"]["lidar_topics"] == params["writer"]["lidar_topics"] == ["/velodyne_points"]


def test_lidar_topics_set_on_one_node_set_all_and_the_extrinsics_follow_their_order(tmp_path):
    order = ["/lidar/vlp32/points", "/lidar/hap/points"]
    summary = summarise_bag(CAMPUS)
    params = resolve_label_params(GRAPHS["salt"], {"odometry": {"lidar_topics": order}}, summary, CAMPUS,
                                  tmp_path, None)
    assert params["player"]["lidar_topics"] == params["writer"]["lidar_topics"] == order
    truth = {}
    for _, _, _, msg in read_messages(CAMPUS, ["/tf_static"]):
        for t in msg.transforms:
            tr, q = t.transform.translation, t.transform.rotation
            truth[t.child_frame_id] = transform_matrix((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w))
    flat = params["odometry"]["lidar_extrinsics"]
    assert len(flat) == 14
    np.testing.assert_allclose(xyzquat_to_matrix(flat[:7]), truth["vlp32"], atol=1e-6)
    np.testing.assert_allclose(xyzquat_to_matrix(flat[7:]), truth["hap"], atol=1e-6)


def test_different_lidar_topics_are_refused_naming_both(tmp_path):
    summary = summarise_bag(CAMPUS)
    with pytest.raises(ValueError, match=r"odometry\.lidar_topics = \['/lidar/hap/points'\].*"
                                         r"--lidar-topics = \['/lidar/vlp32/points'\]"):
        resolve_label_params(GRAPHS["salt"], {"odometry": {"lidar_topics": ["/lidar/hap/points"]}}, summary,
                             CAMPUS, tmp_path, ["/lidar/vlp32/points"])


def test_salt_live_names_the_parameters_it_cannot_infer():
    """`salt label` infers extrinsics, sensor height, beams and the IMU from the bag; live says what it
    uses instead of each one the user did not give (issue 19, item 5)."""
    from salt_bringup.params_file import live_parameter_notes

    user = {"odometry": {"lidar_topics": ["/livox/lidar"]}}
    notes = live_parameter_notes(live(user), user)
    text = "\n".join(notes)
    for key in ("odometry.lidar_extrinsics", "odometry.imu_topic", "ground_split.sensor_height_m",
                "ground_split.beams"):
        assert key in text, notes
    assert "from /tf_static by each cloud's frame_id" in text
    user = {"odometry": {"lidar_topics": ["/a"], "imu_topic": "/imu", "lidar_extrinsics": [0.0] * 6 + [1.0]},
            "ground_split": {"sensor_height_m": 1.73, "beams": 32}}
    assert live_parameter_notes(live(user), user) == []


def test_a_window_of_frames_in_flight_too_small_for_the_stages_is_refused(tmp_path):
    """player.window_frames 13 on the salt graph (superframe 7 // 2 + segmentation 10 = 13 frames held)
    labelled nothing and gave up after the stall timeout; 14 labels every frame."""
    summary = summarise_bag(CAMPUS)

    def label(user):
        return resolve_label_params(GRAPHS["salt"], user, summary, CAMPUS, tmp_path, None)

    with pytest.raises(ValueError, match=r"player\.window_frames = 13 must be larger than .*"
                                         r"superframe\.window_frames // 2 \+ segmentation\.fusion\.window_frames = 13"):
        label({"player": {"window_frames": 13}})
    assert label({"player": {"window_frames": 14}})["player"]["window_frames"] == 14
    with pytest.raises(ValueError, match=r"player\.window_frames = 15 .* = 15"):
        label({"player": {"window_frames": 15}, "segmentation": {"fusion": {"window_frames": 12}}})
    with pytest.raises(ValueError, match=r"odometry\.in_flight_frames = 10 must be larger"):
        live({"odometry": {"lidar_topics": ["/a"], "in_flight_frames": 10}})
    live({"odometry": {"lidar_topics": ["/a"], "in_flight_frames": 0}})  # 0 = no limit
    live({"odometry": {"lidar_topics": ["/a"], "in_flight_frames": 2}}, graph="baseline")  # no stage holds frames
