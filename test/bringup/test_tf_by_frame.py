"""Extrinsics by each cloud's frame_id through the bag's static TF tree (issue 19, item 5).

The campus bag's three LiDARs, with topics renamed the way real drivers name them, with chained
static transforms, or with frames /tf_static lacks: the extrinsics must be those of the bag's own
(``/lidar/<name>/points``) naming, and identity merges must be said, not done silently.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from salt_bringup.bag_index import summarise_bag
from salt_bringup.graph import GRAPHS
from salt_bringup.params_file import resolve_label_params
from salt_common.bag import BagWriter, read_messages
from salt_common.tf_tree import rigid_inverse, transform_matrix
from salt_common.transforms import matrix_to_quaternion, xyzquat_to_matrix
from salt_common.typestore import make_header, msg_class

CAMPUS = Path(__file__).resolve().parents[2] / "bags" / "campus3.mcap"
NAMES = ("hap", "mid360", "vlp32")
# how real drivers name their topics: nothing to learn from the topic name
RENAMED = {"/lidar/hap/points": "/livox/hap", "/lidar/mid360/points": "/livox/lidar",
           "/lidar/vlp32/points": "/velodyne_points"}
TF = "tf2_msgs/msg/TFMessage"

pytestmark = pytest.mark.skipif(not CAMPUS.exists(), reason="demo bag bags/campus3.mcap missing")


def tf_message(edges: list[tuple[str, str, np.ndarray]]):
    def stamped(parent: str, child: str, matrix: np.ndarray):
        qx, qy, qz, qw = matrix_to_quaternion(matrix[:3, :3])
        x, y, z = (float(v) for v in matrix[:3, 3])
        return msg_class("geometry_msgs/msg/TransformStamped")(
            header=make_header(0, parent), child_frame_id=child,
            transform=msg_class("geometry_msgs/msg/Transform")(
                translation=msg_class("geometry_msgs/msg/Vector3")(x=x, y=y, z=z),
                rotation=msg_class("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw)))
    return msg_class(TF)(transforms=[stamped(*edge) for edge in edges])


def campus_extrinsics() -> dict[str, np.ndarray]:
    """sensor name -> T_base_sensor, straight from the bag's /tf_static."""
    out = {}
    for _, _, _, msg in read_messages(CAMPUS, ["/tf_static"]):
        for t in msg.transforms:
            tr, q = t.transform.translation, t.transform.rotation
            out[t.child_frame_id] = transform_matrix((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w))
    return out


def rewrite_campus(out: Path, topics: dict[str, str] | None = None, frames: dict[str, str] | None = None,
                   tf_static=None, max_frames: int | None = 3) -> Path:
    """campus3.mcap with LiDAR topics renamed, cloud frame_ids renamed and /tf_static replaced
    (None: kept), cut to the first ``max_frames`` frames (None: all)."""
    topics, frames = topics or {}, frames or {}
    primary_stamps: list[int] = []
    with BagWriter(out, compression="zstd") as writer:
        for topic, msgtype, stamp, msg in read_messages(CAMPUS):
            if topic == "/lidar/vlp32/points":
                primary_stamps.append(stamp)
            if max_frames is not None and len(primary_stamps) > max_frames:
                break
            if topic == "/tf_static" and tf_static is not None:
                msg = tf_static
            if msgtype == "sensor_msgs/msg/PointCloud2" and msg.header.frame_id in frames:
                msg = dataclasses.replace(msg, header=dataclasses.replace(
                    msg.header, frame_id=frames[msg.header.frame_id]))
            writer.write(topics.get(topic, topic), msgtype, stamp, msg)
    return out


def extrinsics_by_topic(bag: Path, tmp_path: Path) -> tuple[dict[str, np.ndarray], list[str], dict]:
    summary = summarise_bag(bag)
    params = resolve_label_params(GRAPHS["salt"], {}, summary, bag, tmp_path / "run", None)
    odometry = params["odometry"]
    flat = odometry["lidar_extrinsics"]
    if flat == [0.0]:
        return {t: np.eye(4) for t in odometry["lidar_topics"]}, summary.notes, params
    return ({t: xyzquat_to_matrix(flat[7 * i: 7 * i + 7]) for i, t in enumerate(odometry["lidar_topics"])},
            summary.notes, params)


@pytest.fixture(scope="module")
def conventional(tmp_path_factory) -> tuple[dict[str, np.ndarray], list[str], dict]:
    bag = rewrite_campus(tmp_path_factory.mktemp("conventional") / "campus.mcap")
    return extrinsics_by_topic(bag, tmp_path_factory.mktemp("run"))


def assert_same_rig(by_topic: dict[str, np.ndarray], reference: dict[str, np.ndarray],
                    names: dict[str, str]) -> None:
    assert set(by_topic) == {names.get(t, t) for t in reference}
    for topic, matrix in reference.items():
        np.testing.assert_allclose(by_topic[names.get(topic, topic)], matrix, atol=1e-6, err_msg=topic)


def test_conventional_names_give_the_bags_extrinsics(conventional):
    by_topic, notes, _ = conventional
    truth = campus_extrinsics()
    for name in NAMES:
        np.testing.assert_allclose(by_topic[f"/lidar/{name}/points"], truth[name], atol=1e-6)
    assert not [n for n in notes if "identity" in n or "frame" in n], notes


def test_renamed_topics_get_the_extrinsics_of_their_frame_id(conventional, tmp_path):
    """`/livox/lidar` and friends: before, three LiDARs merged with identity and no word (PQ 62.6 -> 40.8)."""
    bag = rewrite_campus(tmp_path / "renamed.mcap", topics=RENAMED)
    by_topic, notes, params = extrinsics_by_topic(bag, tmp_path)
    assert_same_rig(by_topic, conventional[0], RENAMED)
    assert params["odometry"]["base_frame"] == "base_link"
    assert not [n for n in notes if "identity" in n], notes
    # the sensor height (from the primary cloud moved into base_link) is the conventional run's too
    assert params["ground_split"]["sensor_height_m"] == conventional[2]["ground_split"]["sensor_height_m"]


def test_a_chain_of_static_transforms_is_composed(conventional, tmp_path):
    """base_link -> sensor_mount -> <name>_link -> <name>_optical, clouds in the optical frames."""
    truth = campus_extrinsics()
    mount = transform_matrix((0.4, -0.1, 1.2), (0.0, 0.0, np.sin(0.3), np.cos(0.3)))
    link = transform_matrix((0.05, 0.0, 0.1), (np.sin(0.2), 0.0, 0.0, np.cos(0.2)))
    edges = [("base_link", "sensor_mount", mount)]
    for name in NAMES:
        # the optical frame's pose in <name>_link, chosen so the chain ends at the bag's extrinsic
        optical = rigid_inverse(mount @ link) @ truth[name]
        edges += [("sensor_mount", f"{name}_link", link), (f"{name}_link", f"{name}_optical", optical)]
    bag = rewrite_campus(tmp_path / "chained.mcap", topics=RENAMED,
                         frames={name: f"/{name}_optical" for name in NAMES}, tf_static=tf_message(edges))
    by_topic, notes, _ = extrinsics_by_topic(bag, tmp_path)
    assert_same_rig(by_topic, conventional[0], RENAMED)
    assert not [n for n in notes if "identity" in n], notes


def test_frames_missing_from_the_tree_are_named_and_identity_merges_warned(tmp_path):
    topics = {**RENAMED, "/lidar/hap/points": "/livox/front"}
    bag = rewrite_campus(tmp_path / "unknown.mcap", topics=topics,
                         frames={"hap": "livox_frame", "mid360": "mid360_frame"})
    by_topic, notes, _ = extrinsics_by_topic(bag, tmp_path)
    np.testing.assert_allclose(by_topic["/velodyne_points"], campus_extrinsics()["vlp32"], atol=1e-6)
    np.testing.assert_allclose(by_topic["/livox/front"], np.eye(4))
    missing = [n for n in notes if "is not in the bag's /tf_static tree" in n]
    assert len(missing) == 2 and any("'/livox/front': frame_id 'livox_frame'" in n for n in missing), notes
    merged = [n for n in notes if "would be merged with identity" in n]
    assert len(merged) == 1 and "2 of 3 LiDARs" in merged[0] and "odometry.lidar_extrinsics" in merged[0]


def test_a_frame_missing_from_the_tree_falls_back_to_the_topic_name_with_a_note(conventional, tmp_path):
    bag = rewrite_campus(tmp_path / "fallback.mcap", topics=RENAMED, frames={"hap": "livox_frame"})
    by_topic, notes, _ = extrinsics_by_topic(bag, tmp_path)
    assert_same_rig(by_topic, conventional[0], RENAMED)
    assert any("'/livox/hap': frame_id 'livox_frame' is not in /tf_static; took the transform of frame 'hap'" in n
               for n in notes), notes
    assert not [n for n in notes if "identity" in n], notes


def test_a_bag_without_tf_static_warns_for_a_rig_not_for_one_lidar(tmp_path):
    bag = rewrite_campus(tmp_path / "no_tf.mcap", topics=RENAMED, tf_static=msg_class(TF)(transforms=[]))
    _, notes, _ = extrinsics_by_topic(bag, tmp_path)
    assert any("3 of 3 LiDARs" in n and "identity" in n for n in notes), notes
    summary = summarise_bag(bag)
    params = resolve_label_params(GRAPHS["salt"], {}, summary, bag, tmp_path / "one", ["/velodyne_points"])
    assert params["odometry"]["lidar_extrinsics"] == [0.0]
    assert not [n for n in summary.notes if "identity" in n]  # one LiDAR, no TF: its frame is the base


def test_a_tree_without_base_link_uses_its_root_and_says_so(conventional, tmp_path):
    truth = campus_extrinsics()
    vehicle = transform_matrix((0.0, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0))  # base_link in 'vehicle'
    edges = [("vehicle", name, vehicle @ truth[name]) for name in NAMES]
    bag = rewrite_campus(tmp_path / "vehicle.mcap", tf_static=tf_message(edges))
    by_topic, notes, params = extrinsics_by_topic(bag, tmp_path)
    assert params["odometry"]["base_frame"] == "vehicle"
    np.testing.assert_allclose(by_topic["/lidar/hap/points"], vehicle @ truth["hap"], atol=1e-6)
    assert any("no 'base_link'" in n and "'vehicle'" in n for n in notes), notes
    # the user's base frame wins; the transforms follow it
    user = {"odometry": {"base_frame": "hap"}}
    summary = summarise_bag(bag)
    params = resolve_label_params(GRAPHS["salt"], user, summary, bag, tmp_path / "user", None)
    flat = params["odometry"]["lidar_extrinsics"]
    topics = params["odometry"]["lidar_topics"]
    hap = xyzquat_to_matrix(flat[7 * topics.index("/lidar/hap/points"):][:7])
    np.testing.assert_allclose(hap, np.eye(4), atol=1e-6)
    vlp = xyzquat_to_matrix(flat[7 * topics.index("/lidar/vlp32/points"):][:7])
    np.testing.assert_allclose(vlp, rigid_inverse(truth["hap"]) @ truth["vlp32"], atol=1e-6)


def test_a_users_extrinsics_silence_the_identity_warning(tmp_path):
    bag = rewrite_campus(tmp_path / "no_tf.mcap", topics=RENAMED, tf_static=msg_class(TF)(transforms=[]))
    summary = summarise_bag(bag)
    flat = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] * 3
    params = resolve_label_params(GRAPHS["salt"], {"odometry": {"lidar_extrinsics": flat}}, summary, bag,
                                  tmp_path / "run", None)
    assert params["odometry"]["lidar_extrinsics"] == flat
    assert not [n for n in summary.notes if "identity" in n], summary.notes
