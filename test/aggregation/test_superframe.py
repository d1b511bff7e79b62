"""Superframes: voxelisation, point -> voxel round trip, streaming emission and flush."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from salt_aggregation.superframe import (
    NO_VOXEL,
    SuperframeBuilder,
    SuperframeConfig,
    voxelise,
)


def brute_force_voxels(xyz: np.ndarray, intensity: np.ndarray, size: float) -> dict:
    out: dict[tuple, list] = {}
    for key, value in zip(map(tuple, np.floor(xyz / size).astype(np.int64)), intensity, strict=True):
        entry = out.setdefault(key, [-np.inf, 0])
        entry[0] = max(entry[0], value)
        entry[1] += 1
    return out


@pytest.mark.parametrize("spread_m,size", [(20.0, 0.2), (2e4, 0.01), (3e6, 0.001)])
def test_voxelise_matches_brute_force(spread_m, size):
    # the three cases take the packed-sort, key-argsort and lexsort paths
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-spread_m, spread_m, (3000, 3))
    xyz[1500:] = xyz[:1500] + rng.uniform(0, size * 0.3, (1500, 3))  # many shared voxels
    intensity = rng.random(3000).astype(np.float32)
    voxels = voxelise(xyz, intensity, size)
    expected = brute_force_voxels(xyz, intensity, size)
    assert len(voxels.count) == len(expected) and voxels.count.sum() == len(xyz)
    for key, value, count in zip(map(tuple, voxels.keys.tolist()), voxels.intensity, voxels.count, strict=True):
        assert expected[key][0] == pytest.approx(value) and expected[key][1] == count
    np.testing.assert_array_equal(voxels.keys[voxels.point_voxel], np.floor(xyz / size).astype(np.int64))


def test_voxel_max_intensity_and_centres():
    xyz = np.array([[0.01, 0.01, 0.01], [0.15, 0.1, 0.05], [0.25, 0.0, 0.0]])
    voxels = voxelise(xyz, np.array([0.2, 0.9, 0.5], np.float32), 0.2)
    np.testing.assert_array_equal(voxels.count, [2, 1])
    np.testing.assert_allclose(voxels.intensity, [0.9, 0.5])
    np.testing.assert_allclose(voxels.centres, [[0.1, 0.1, 0.1], [0.3, 0.1, 0.1]], atol=1e-6)
    np.testing.assert_array_equal(voxels.point_voxel, [0, 0, 1])
    assert voxelise(np.zeros((0, 3)), np.zeros(0), 0.2).count.shape == (0,)


def random_stream(n_frames: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for index in range(n_frames):
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_euler("xyz", [0.02 * index, -0.01 * index, 0.3 * index]).as_matrix()
        pose[:3, 3] = [1.5 * index, 0.4 * index, 0.05 * index]
        n = int(rng.integers(500, 1500))
        xyz = rng.uniform(-30, 30, (n, 3)).astype(np.float32)
        intensity = rng.random(n).astype(np.float32)
        is_object = rng.random(n) < 0.6
        yield index, pose, xyz, intensity, is_object


def test_every_object_point_maps_to_a_voxel_that_contains_it():
    frames = {f[0]: f for f in random_stream(12)}
    builder = SuperframeBuilder(SuperframeConfig(window_frames=5, voxel_size_m=0.5))
    superframes = [s for f in frames.values() for s in builder.push(*f)] + builder.flush()
    assert [s.frame_index for s in superframes] == list(range(12))
    for superframe in superframes:
        centre_pose = frames[superframe.frame_index][1]
        size, voxels = superframe.voxel_size_m, superframe.voxels
        mapped = 0
        for member in superframe.member_frames:
            _, pose, xyz, intensity, is_object = frames[member]
            point_voxel = superframe.point_voxel[member]
            assert point_voxel.shape == (len(xyz),)
            assert np.all(point_voxel[~is_object] == NO_VOXEL) and np.all(point_voxel[is_object] < len(voxels.count))
            relative = np.linalg.inv(centre_pose) @ pose
            moved = xyz[is_object] @ relative[:3, :3].T + relative[:3, 3]
            centres = voxels.centres[point_voxel[is_object]]
            assert np.all(np.abs(moved - centres) <= size / 2 + 1e-4)
            # voxel max intensity is at least each member point's intensity
            assert np.all(voxels.intensity[point_voxel[is_object]] >= intensity[is_object])
            mapped += int(is_object.sum())
        assert voxels.count.sum() == mapped  # every voxel point is one original point
        np.testing.assert_array_equal(superframe.centre_point_voxel, superframe.point_voxel[superframe.frame_index])


def test_streaming_emission_order_window_and_flush():
    builder = SuperframeBuilder(SuperframeConfig(window_frames=7))
    emitted = []
    for index, pose, xyz, intensity, is_object in random_stream(10):
        out = builder.push(index, pose, xyz, intensity, is_object, meta=f"header {index}")
        emitted.append([s.frame_index for s in out])
        assert builder.buffered_frames <= 7  # memory bounded by the window
        for s in out:
            assert s.meta == f"header {s.frame_index}"
            assert s.member_frames == [i for i in range(s.frame_index - 3, s.frame_index + 4) if 0 <= i < 10]
    # superframe t goes out when frame t + 3 arrives
    assert emitted == [[], [], [], [0], [1], [2], [3], [4], [5], [6]]
    tail = builder.flush()
    assert [s.frame_index for s in tail] == [7, 8, 9]
    assert [s.member_frames for s in tail] == [[4, 5, 6, 7, 8, 9], [5, 6, 7, 8, 9], [6, 7, 8, 9]]
    assert builder.flush() == [] and builder.buffered_frames == 0


def test_keyframes_and_gaps():
    builder = SuperframeBuilder(SuperframeConfig(window_frames=3))
    out = []
    for index, pose, xyz, intensity, is_object in random_stream(12):
        if index in (4, 5):  # frames the odometry skipped
            continue
        out += builder.push(index, pose, xyz, intensity, is_object)
    out += builder.flush()
    assert [s.frame_index for s in out] == [0, 1, 2, 3, 6, 7, 8, 9, 10, 11]
    by_index = {s.frame_index: s for s in out}
    assert by_index[3].member_frames == [2, 3] and by_index[6].member_frames == [6, 7]
    # the robot moves ~1.55 m and turns 17 deg per frame: rotation triggers at 3 frames
    keyframes = [s.frame_index for s in out if s.is_keyframe]
    assert keyframes[0] == 0 and all(s.keyframe_index <= s.frame_index for s in out)
    assert all(by_index[k].keyframe_index == k for k in keyframes)


def test_single_frame_window_and_bad_input():
    builder = SuperframeBuilder(SuperframeConfig(window_frames=1))
    index, pose, xyz, intensity, is_object = next(random_stream(1))
    (only,) = builder.push(index, pose, xyz, intensity, is_object)
    assert only.member_frames == [0]
    with pytest.raises(ValueError, match="increasing order"):
        builder.push(0, pose, xyz, intensity, is_object)
    with pytest.raises(ValueError, match="lengths differ"):
        builder.push(1, pose, xyz, intensity[:-1], is_object)
    with pytest.raises(ValueError, match="voxel_size_m"):
        SuperframeBuilder(SuperframeConfig(voxel_size_m=0.0))
    empty = SuperframeBuilder(SuperframeConfig(window_frames=1)).push(
        0, np.eye(4), np.zeros((3, 3)), np.zeros(3), np.zeros(3, bool))
    assert len(empty[0].voxels.count) == 0 and np.all(empty[0].centre_point_voxel == NO_VOXEL)
