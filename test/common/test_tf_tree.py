"""The static TF tree: quaternions, chains and lookups between branches, against hand computations."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from salt_common.tf_tree import StaticTfTree, quaternion_to_matrix, rigid_inverse, transform_matrix

S = np.sqrt(0.5)
RZ90 = (0.0, 0.0, S, S)      # 90 deg about z: (x, y) -> (-y, x)
RX180 = (1.0, 0.0, 0.0, 0.0)  # 180 deg about x: (y, z) -> (-y, -z)


def rig() -> StaticTfTree:
    tree = StaticTfTree()
    tree.add("base_link", "sensor_mount", transform_matrix((1.0, 0.0, 2.0), RZ90))
    tree.add("sensor_mount", "velodyne", transform_matrix((0.5, 0.0, 0.0), RX180))
    tree.add("/base_link", "imu", transform_matrix((0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)))
    return tree


def test_quaternions_match_hand_computed_rotations():
    np.testing.assert_allclose(quaternion_to_matrix(*RZ90), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(quaternion_to_matrix(*RX180), np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    # unnormalised quaternions are normalised (as tf2 does), like scipy's
    q = np.array([0.3, -0.2, 0.9, 1.7])
    np.testing.assert_allclose(quaternion_to_matrix(*q), Rotation.from_quat(q).as_matrix(), atol=1e-12)
    with pytest.raises(ValueError, match="zero length"):
        quaternion_to_matrix(0.0, 0.0, 0.0, 0.0)


def test_a_chain_composes_parent_first():
    tree = rig()
    t = tree.lookup("base_link", "velodyne")
    # by hand: R = Rz90 @ Rx180, t = Rz90 @ (0.5, 0, 0) + (1, 0, 2)
    np.testing.assert_allclose(t[:3, :3], [[0, 1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(t[:3, 3], [1.0, 0.5, 2.0], atol=1e-12)
    # the point (1, 2, 3) of the LiDAR: mount (1.5, -2, -3), base (3, 1.5, -1)
    np.testing.assert_allclose(t @ [1.0, 2.0, 3.0, 1.0], [3.0, 1.5, -1.0, 1.0], atol=1e-12)


def test_lookups_between_branches_and_backwards():
    tree = rig()
    np.testing.assert_allclose(tree.lookup("imu", "velodyne") @ [1.0, 2.0, 3.0, 1.0], [3.0, 1.5, -2.0, 1.0],
                               atol=1e-12)
    forward = tree.lookup("base_link", "velodyne")
    np.testing.assert_allclose(tree.lookup("velodyne", "base_link"), rigid_inverse(forward), atol=1e-12)
    np.testing.assert_allclose(forward @ rigid_inverse(forward), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(tree.lookup("/velodyne", "velodyne"), np.eye(4))


def test_frames_of_other_trees_or_unknown_have_no_transform():
    tree = rig()
    tree.add("odom", "gps", np.eye(4))
    assert tree.lookup("base_link", "gps") is None
    assert tree.lookup("base_link", "livox_frame") is None
    assert tree.roots == ["base_link", "odom"] and tree.root("velodyne") == "base_link"
    assert "sensor_mount" in tree and "base_link" in tree and "nowhere" not in tree


def test_a_loop_is_refused_and_a_repeated_child_replaced():
    tree = rig()
    with pytest.raises(ValueError, match="loop"):
        tree.add("velodyne", "base_link", np.eye(4))
    tree.add("base_link", "imu", transform_matrix((0.0, 0.0, 3.0), (0.0, 0.0, 0.0, 1.0)))
    np.testing.assert_allclose(tree.lookup("base_link", "imu")[:3, 3], [0.0, 0.0, 3.0])
