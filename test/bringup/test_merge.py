"""Multi-LiDAR merge: known extrinsics put a known object at the same place in the base frame."""

import numpy as np

from salt_aggregation.merge import IntensityNormaliser, SourceCloud, merge_clouds
from salt_common.pointcloud import structured
from salt_common.transforms import pose_to_matrix


def box_points(centre: np.ndarray, n: int = 500, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return centre + rng.uniform(-0.5, 0.5, (n, 3))


def as_cloud(xyz: np.ndarray, intensity_scale: float) -> np.ndarray:
    return structured(x=xyz[:, 0].astype(np.float32), y=xyz[:, 1].astype(np.float32),
                      z=xyz[:, 2].astype(np.float32),
                      intensity=np.full(len(xyz), intensity_scale, np.float32))


def test_known_object_lands_at_the_same_place_from_two_lidars():
    box_in_base = np.array([10.0, 2.0, 0.5])
    # LiDAR a: 1.5 m up, looking forward; LiDAR b: at the back, turned 90 degrees about z.
    a_in_base = pose_to_matrix((0.0, 0.0, 1.5), (0.0, 0.0, 0.0, 1.0))
    b_in_base = pose_to_matrix((-2.0, 0.5, 1.0), (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)))
    box = box_points(box_in_base)

    def seen_from(sensor_in_base: np.ndarray) -> np.ndarray:
        inverse = np.linalg.inv(sensor_in_base)
        return box @ inverse[:3, :3].T + inverse[:3, 3]

    sources = [SourceCloud("/lidar/a/points", as_cloud(seen_from(a_in_base), 200.0), 0),
               SourceCloud("/lidar/b/points", as_cloud(seen_from(b_in_base), 2.0), 0)]
    merged = merge_clouds(sources, {"/lidar/a/points": a_in_base, "/lidar/b/points": b_in_base},
                          IntensityNormaliser(), frame_index=0)
    points = merged.points
    assert not merged.warnings
    for lidar in (0, 1):
        mine = points[points["lidar_id"] == lidar]
        xyz = np.stack([mine["x"], mine["y"], mine["z"]], axis=1)
        np.testing.assert_allclose(xyz, box, atol=1e-4)
        np.testing.assert_array_equal(mine["point_index"], np.arange(len(box)))
    # Sensors that scale intensity differently (200 vs 2) agree after normalisation.
    np.testing.assert_allclose(points["intensity"][points["lidar_id"] == 0], 1.0)
    np.testing.assert_allclose(points["intensity"][points["lidar_id"] == 1], 1.0)


def test_unreadable_lidar_is_reported_and_the_other_merged():
    good = SourceCloud("/lidar/a/points", as_cloud(box_points(np.zeros(3)), 1.0), 0)
    bad = SourceCloud("/lidar/b/points", structured(x=np.zeros(3, np.float32)), 0)
    merged = merge_clouds([good, bad], {}, IntensityNormaliser(), frame_index=7)
    assert len(merged.points) == 500
    assert any("frame 7" in w and "/lidar/b/points" in w and "'y'" in w for w in merged.warnings)


def _numpy_merge(points: np.ndarray, transform: np.ndarray | None, scale: float) -> dict[str, np.ndarray]:
    """The merge of a dense cloud written with numpy passes (what merge_kernels.merge_dense replaces)."""
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float32)
    if transform is not None:
        xyz = xyz @ transform[:3, :3].T.astype(np.float32) + transform[:3, 3].astype(np.float32)
    intensity = np.nan_to_num(np.clip(points["intensity"] / np.float32(scale), 0, 1), nan=0.0)
    return {"xyz": xyz.astype(np.float32), "intensity": intensity.astype(np.float32),
            "time": np.nan_to_num(points["time"]).astype(np.float32)}


def test_dense_merge_pass_matches_the_numpy_passes() -> None:
    rng = np.random.default_rng(3)
    n = 5000
    cloud = structured(x=rng.normal(0, 20, n).astype(np.float32), y=rng.normal(0, 20, n).astype(np.float32),
                       z=rng.normal(0, 2, n).astype(np.float32),
                       intensity=rng.uniform(-5, 300, n).astype(np.float32),
                       ring=rng.integers(0, 64, n).astype(np.uint16), time=rng.uniform(0, 0.1, n).astype(np.float32))
    cloud["intensity"][:3] = [np.nan, np.inf, -np.inf]
    cloud["time"][:3] = [np.nan, np.inf, -np.inf]
    turned = pose_to_matrix((0.3, -1.0, 1.7), (0.0, 0.1, np.sin(0.4), np.cos(0.4)))
    for transform in (None, turned):
        normaliser = IntensityNormaliser(fixed_scales={"/l": 250.0})
        merged = merge_clouds([SourceCloud("/l", cloud, 0)], {} if transform is None else {"/l": transform},
                              normaliser, frame_index=0)
        expected = _numpy_merge(cloud, transform, 250.0)
        assert not merged.warnings and len(merged.points) == n
        got = np.stack([merged.points["x"], merged.points["y"], merged.points["z"]], axis=1)
        np.testing.assert_array_equal(got, merged.xyz)
        np.testing.assert_array_equal(got, expected["xyz"])
        np.testing.assert_array_equal(merged.points["intensity"], expected["intensity"])
        np.testing.assert_array_equal(merged.points["time"], expected["time"])
        np.testing.assert_array_equal(merged.points["ring"], cloud["ring"])
        np.testing.assert_array_equal(merged.points["point_index"], np.arange(n))


def test_points_with_non_finite_coordinates_are_left_out_with_a_warning() -> None:
    xyz = box_points(np.zeros(3), n=10)
    cloud = as_cloud(xyz, 1.0)
    cloud["y"][[2, 7]] = np.nan
    merged = merge_clouds([SourceCloud("/lidar/a/points", cloud, 0)], {}, IntensityNormaliser(), frame_index=4)
    assert len(merged.points) == 8 and merged.xyz.shape == (8, 3)
    np.testing.assert_array_equal(merged.points["point_index"], [0, 1, 3, 4, 5, 6, 8, 9])
    np.testing.assert_array_equal(merged.xyz[:, 0], cloud["x"][merged.points["point_index"]])
    assert any("frame 4" in w and "2 of 10 points" in w for w in merged.warnings)
