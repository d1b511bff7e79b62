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
