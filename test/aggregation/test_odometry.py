"""Odometry core: deskewing and KISS-ICP registration on synthetic scenes with known motion."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from salt_aggregation.odometry import Odometry, OdometryConfig, deskew_points


def _motion(rotvec: list[float], translation: list[float]) -> np.ndarray:
    delta = np.eye(4)
    delta[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    delta[:3, 3] = translation
    return delta


def test_deskew_matches_one_rotation_per_point():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(2000, 3)) * 30.0
    fraction = rng.random(2000)
    delta = _motion([0.01, -0.02, 0.12], [0.7, 0.1, -0.05])
    offset = (fraction - 0.5)[:, None]
    rotvec = Rotation.from_matrix(delta[:3, :3]).as_rotvec()
    expected = Rotation.from_rotvec(offset * rotvec).apply(points) + offset * delta[:3, 3]
    moved = deskew_points(points, fraction, delta)
    assert moved.dtype == np.float32
    np.testing.assert_allclose(moved, expected, atol=2e-4 * 30)


def test_deskew_without_rotation_is_a_shift_and_mid_sweep_points_stay():
    points = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    delta = _motion([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    moved = deskew_points(points, np.array([0.0, 0.5]), delta)
    np.testing.assert_allclose(moved, [[0.5, 2.0, 3.0], [4.0, 5.0, 6.0]], atol=1e-6)


def _room(rng: np.random.Generator) -> np.ndarray:
    """A street-like corridor in the world frame: ground, two facades with pillars, boxes."""
    parts = [np.c_[rng.uniform(-30, 60, 8000), rng.uniform(-10, 10, 8000), np.zeros(8000)]]
    for y in (-10.0, 10.0):
        parts.append(np.c_[rng.uniform(-30, 60, 6000), np.full(6000, y), rng.uniform(0, 8, 6000)])
    for x in np.arange(-25.0, 60.0, 7.0):  # pillars break the corridor's sliding symmetry
        parts.append(np.c_[x + rng.uniform(-0.4, 0.4, 400), rng.uniform(-9.5, -8.7, 400), rng.uniform(0, 4, 400)])
        parts.append(np.c_[x + 3 + rng.uniform(-0.4, 0.4, 400), rng.uniform(8.7, 9.5, 400), rng.uniform(0, 3, 400)])
    return np.concatenate(parts)


def test_kiss_icp_recovers_a_known_straight_drive():
    rng = np.random.default_rng(1)
    world = _room(rng)
    odometry = Odometry(OdometryConfig(voxel_size_m=1.0))
    step = np.array([0.8, 0.05, 0.0])
    for frame in range(12):
        position = frame * step + np.array([0.0, 0.0, 1.7])
        local = world - position
        visible = np.linalg.norm(local, axis=1) < 40.0
        pose, valid = odometry.register(local[visible] + rng.normal(0, 0.01, (visible.sum(), 3)))
        assert valid
    np.testing.assert_allclose(pose[:3, 3], 11 * step, atol=0.15)
    assert np.allclose(pose[:3, :3], np.eye(3), atol=0.01)


def test_too_few_points_keep_the_last_pose_and_are_reported():
    odometry = Odometry(OdometryConfig(min_points=100))
    pose, valid = odometry.register(np.zeros((10, 3)))
    assert not valid and np.allclose(pose, np.eye(4))


def test_deskewed_cloud_of_a_moving_sensor_is_straightened():
    """A sweep taken while driving at 8 m/s is smeared by 0.8 m; once the motion is known,
    deskewed() moves every point back to where it was seen from the mid-sweep pose."""
    rng = np.random.default_rng(2)
    world = _room(rng)
    odometry = Odometry(OdometryConfig(voxel_size_m=1.0))
    step = np.array([0.8, 0.0, 0.0])
    for frame in range(10):
        fraction = rng.random(len(world))
        # The sensor at fraction s of the sweep is at (frame - 0.5 + s) * step; mid-sweep = frame.
        positions = (frame - 0.5 + fraction)[:, None] * step + np.array([0.0, 0.0, 1.7])
        local = world - positions
        mid_sweep = world - (frame * step + np.array([0.0, 0.0, 1.7]))
        odometry.register(local, fraction * 0.1)  # times in seconds over a 10 Hz sweep
    straightened = odometry.deskewed(local)
    raw_error = np.linalg.norm(local - mid_sweep, axis=1).mean()
    error = np.linalg.norm(straightened - mid_sweep, axis=1).mean()
    assert raw_error > 0.15 and error < 0.3 * raw_error


def _yaw(degrees: float) -> np.ndarray:
    return Rotation.from_euler("z", degrees, degrees=True).as_matrix()


def test_gyro_integrates_a_constant_yaw_rate_between_two_stamps():
    from salt_aggregation.imu_prior import GyroIntegrator

    gyro = GyroIntegrator(max_gap_s=0.05)
    for k in range(101):  # 100 Hz, 1 s at 0.5 rad/s
        gyro.add(k * 10_000_000, [0.0, 0.0, 0.5])
    rotation = gyro.rotation_between(100_000_000, 300_000_000)
    np.testing.assert_allclose(rotation, _yaw(np.rad2deg(0.1)), atol=1e-9)
    # Between samples the rate is held: 5 ms more add 2.5 mrad.
    rotation = gyro.rotation_between(100_000_000, 305_000_000)
    np.testing.assert_allclose(Rotation.from_matrix(rotation).as_rotvec()[2], 0.1025, atol=1e-9)


def test_gyro_refuses_uncovered_or_gappy_intervals_and_bad_samples():
    from salt_aggregation.imu_prior import GyroIntegrator

    gyro = GyroIntegrator(max_gap_s=0.05)
    for k in (0, 1, 2, 10, 11):  # a 80 ms hole between 20 and 100 ms
        gyro.add(k * 10_000_000, [0.0, 0.0, 1.0])
    assert gyro.rotation_between(0, 20_000_000) is not None
    assert gyro.rotation_between(0, 110_000_000) is None  # across the hole
    assert gyro.rotation_between(100_000_000, 400_000_000) is None  # not arrived yet
    assert gyro.rotation_between(-50_000_000, 10_000_000) is None  # before the first sample
    assert not gyro.add(120_000_000, [np.nan, 0.0, 0.0])
    assert not gyro.add(50_000_000, [0.0, 0.0, 0.0])  # out of order
    assert gyro.rejected == 2


def test_gyro_rates_are_turned_into_the_base_frame():
    from salt_aggregation.imu_prior import GyroIntegrator

    # IMU mounted rolled by 90 deg: its y axis is the base's z axis.
    mount = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    gyro = GyroIntegrator(imu_to_base=mount)
    for k in range(11):
        gyro.add(k * 10_000_000, [0.0, 1.0, 0.0])
    rotation = gyro.rotation_between(0, 100_000_000)
    np.testing.assert_allclose(Rotation.from_matrix(rotation).as_rotvec(), [0.0, 0.0, 0.1], atol=1e-9)


def _spin_sequence(with_prior: bool) -> list[float]:
    """Driving straight, then turning on the spot at 45 deg per frame; yaw error per frame, deg."""
    rng = np.random.default_rng(3)
    world = _room(rng)
    yaws = [0.0] * 6 + [45.0 * k for k in range(1, 5)]
    odometry = Odometry(OdometryConfig(voxel_size_m=1.0))
    errors = []
    for k, yaw in enumerate(yaws):
        position = np.array([0.8 * min(k, 5), 0.0, 1.7])
        rotation = _yaw(yaw)
        local = (world - position) @ rotation  # world -> sensor: R^T (p - t), row vectors
        visible = np.linalg.norm(local, axis=1) < 40.0
        prior = _yaw(yaw - yaws[k - 1]) if with_prior and k else None
        pose, valid = odometry.register(local[visible], rotation_prior=prior)
        assert valid
        errors.append(float(np.rad2deg(abs(Rotation.from_matrix(rotation.T @ pose[:3, :3]).as_rotvec()[2]))))
    assert odometry.prior_frames == (len(yaws) - 1 if with_prior else 0)
    return errors


def test_rotation_prior_keeps_registration_right_through_a_sudden_turn():
    """The constant-velocity guess is 45 deg off at the first turning frame and KISS-ICP locks onto
    a wrong alignment; with the gyroscope's rotation as the prediction every frame stays right."""
    with_prior = _spin_sequence(with_prior=True)
    assert max(with_prior) < 0.5, with_prior
    without = _spin_sequence(with_prior=False)
    assert max(without) > 5.0, without  # the case the prior is for


def test_gyro_is_complete_only_once_a_sample_at_the_end_has_arrived():
    from salt_aggregation.imu_prior import GyroIntegrator

    gyro = GyroIntegrator(max_gap_s=0.05)
    for k in range(10):  # 0 .. 90 ms
        gyro.add(k * 10_000_000, [0.0, 0.0, 1.0])
    assert gyro.covers(100_000_000) and not gyro.complete_until(100_000_000)
    early = gyro.rotation_between(0, 100_000_000)
    gyro.add(100_000_000, [0.0, 0.0, 5.0])  # the sample at the end does not enter the integral
    assert gyro.complete_until(100_000_000)
    np.testing.assert_allclose(gyro.rotation_between(0, 100_000_000), early)


def test_deskew_to_float64_gives_the_float32_values() -> None:
    rng = np.random.default_rng(1)
    points = (rng.normal(size=(500, 3)) * 30.0).astype(np.float32)
    fraction = rng.random(500)
    for delta in (_motion([0.01, -0.02, 0.12], [0.7, 0.1, -0.05]), _motion([0.0, 0.0, 0.0], [0.4, 0.0, 0.0])):
        single = deskew_points(points, fraction, delta)
        double = deskew_points(points, fraction, delta, out_dtype=np.float64)
        assert double.dtype == np.float64
        np.testing.assert_array_equal(double, single.astype(np.float64))


def test_first_point_per_cell_keeps_the_first_point_of_each_cell_within_the_range_band() -> None:
    from salt_aggregation.merge_kernels import first_point_per_cell

    rng = np.random.default_rng(3)
    points = (rng.random((20000, 3)) * [80.0, 80.0, 10.0] - [40.0, 40.0, 2.0]).astype(np.float32)
    points[5] = [np.nan, 0.0, 0.0]
    keep = first_point_per_cell(points, 0.75, 0.5, 30.0)
    cells = np.floor(points / np.float32(0.75)).astype(np.int64)
    squared = np.einsum("ij,ij->i", points, points)
    inside = np.flatnonzero((squared >= 0.25) & (squared <= 900.0))
    _, first = np.unique(cells[inside], axis=0, return_index=True)
    np.testing.assert_array_equal(keep, np.sort(inside[first]))
    assert len(first_point_per_cell(np.zeros((0, 3), np.float32), 0.75, 0.5, 30.0)) == 0


def test_prevoxel_thinning_keeps_the_registration_and_kiss_icp_takes_the_knobs() -> None:
    rng = np.random.default_rng(1)
    world = _room(rng)
    config = OdometryConfig(voxel_size_m=1.0, prevoxel_m=0.5, threads=1, convergence=1e-3, max_iterations=50,
                            points_per_voxel=8)
    odometry = Odometry(config)
    step = np.array([0.5, 0.05, 0.0])  # (0.8 m in the first, unpredicted step: either converges off in x)
    for frame in range(12):
        local = world - (frame * step + np.array([0.0, 0.0, 1.7]))
        visible = np.linalg.norm(local, axis=1) < 40.0
        pose, valid = odometry.register(local[visible] + rng.normal(0, 0.01, (visible.sum(), 3)))
        assert valid
    np.testing.assert_allclose(pose[:3, 3], 11 * step, atol=0.15)
    registration = odometry._pipeline.config.registration
    assert (registration.max_num_threads, registration.convergence_criterion,
            registration.max_num_iterations, odometry._pipeline.config.mapping.max_points_per_voxel) == (1, 1e-3, 50, 8)
