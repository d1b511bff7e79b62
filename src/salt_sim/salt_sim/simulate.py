"""Frame generation: rays of every LiDAR, cast into the scene at their firing time.

Each sweep is cut into time sectors; every sector is cast from the sensor pose (and
with the moving objects) at its own mid time, so clouds show the motion distortion
of a real rolling sensor. Points are reported in the sensor frame at their firing
time with ``time`` relative to the frame stamp, which is the start of the sweep.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from salt_sim import materials
from salt_sim.camera import DEFAULT_SIZE, CameraFrame, MountedCamera, make_cameras, render
from salt_sim.raycast import cast_rays
from salt_sim.scenarios import build_scene
from salt_sim.scene import Scene
from salt_sim.sensors import FRAME_PERIOD_S, MountedLidar, firing_pattern, make_rig

START_NS = 1_700_000_000_000_000_000
FRAME_NS = int(FRAME_PERIOD_S * 1e9)
IMU_RATE_HZ = 100
IMU_DIFF_S = 0.02   # finite-difference step of the IMU derivatives (smooths the 5 cm path polyline)
GRAVITY = np.array([0.0, 0.0, 9.80665])
RIG_REACH_M = 215.0  # moving objects farther than this from base_link are not drawn (beyond every max range)


def point_dtype(has_ring: bool) -> np.dtype:
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")]
    if has_ring:
        fields.append(("ring", "<u2"))
    fields.append(("time", "<f4"))
    return np.dtype(fields)


@dataclass
class SensorFrame:
    name: str
    stamp_ns: int
    points: np.ndarray        # structured: x y z intensity [ring] time, sensor frame
    semantic: np.ndarray      # (N,) uint16 SemanticKITTI class id
    instance: np.ndarray      # (N,) uint16 instance id (0 for stuff)
    extrinsic: np.ndarray     # 4x4 sensor in base_link

    @property
    def labels(self) -> np.ndarray:
        return (self.semantic.astype(np.uint32) & 0xFFFF) | (self.instance.astype(np.uint32) << 16)


@dataclass
class ImuSample:
    stamp_ns: int
    orientation: np.ndarray       # 3x3, base_link in world
    angular_velocity: np.ndarray  # rad/s, base_link frame
    linear_acceleration: np.ndarray  # m/s^2 specific force, base_link frame


@dataclass
class Frame:
    index: int
    stamp_ns: int
    pose: np.ndarray              # 4x4 base_link in world at stamp_ns
    sensors: list[SensorFrame]
    imu: list[ImuSample]
    cameras: list[CameraFrame] = field(default_factory=list)


@dataclass
class SimConfig:
    scenario: str
    lidar: str
    frames: int
    seed: int = 0
    density: float = 1.0
    imu: bool = True
    motion_distortion: bool = True
    sectors: int = 10
    start_frame: int = 0
    camera: str = "none"                        # salt_sim.camera.CAMERA_CHOICES
    camera_size: tuple[int, int] = DEFAULT_SIZE  # width, height


def _quantize(values: np.ndarray, step: float) -> np.ndarray:
    """Round to a power-of-two step: the sensor's resolution, and floats that compress well."""
    return (np.rint(values / step) * step).astype(np.float32)


def _cast_sensor(scene: Scene, sensor: MountedLidar, frame_index: int, config: SimConfig,
                 rng: np.random.Generator) -> SensorFrame:
    model = sensor.model
    pattern = firing_pattern(model, frame_index, config.density)
    n = pattern.directions.shape[0]
    sector = np.minimum((pattern.time / FRAME_PERIOD_S * config.sectors).astype(np.int64), config.sectors - 1)
    bounds = np.searchsorted(sector, np.arange(config.sectors + 1), "left")
    t_frame = frame_index * FRAME_PERIOD_S
    ranges = np.full(n, np.inf)
    world_points = np.zeros((n, 3))
    normals = np.zeros((n, 3))
    world_dirs = np.zeros((n, 3))
    semantic = np.zeros(n, np.int32)
    instance = np.zeros(n, np.int32)
    material = np.zeros(n, np.int32)
    scale = np.ones(n)
    diffuse = np.zeros(n, bool)
    for k in range(config.sectors):
        lo, hi = bounds[k], bounds[k + 1]
        if hi <= lo:
            continue
        # Sector mid times are shared by all sensors, so moving objects are built once per sector.
        t_mid = t_frame + ((k + 0.5) * FRAME_PERIOD_S / config.sectors if config.motion_distortion else 0.0)
        t_mid = round(t_mid, 9)
        base_pose = scene.ego_pose(t_mid)
        sensor_pose = base_pose @ sensor.extrinsic
        origin = sensor_pose[:3, 3]
        dirs = pattern.directions[lo:hi] @ sensor_pose[:3, :3].T
        prims = scene.primitives_at(t_mid, base_pose[:3, 3], RIG_REACH_M)
        hits = cast_rays(origin, dirs, prims, scene.ground, scene.ceiling, model.max_range, rng)
        ranges[lo:hi] = hits.t
        world_dirs[lo:hi] = dirs
        world_points[lo:hi] = origin + np.where(np.isfinite(hits.t), hits.t, 0.0)[:, None] * dirs
        normals[lo:hi] = hits.normal
        semantic[lo:hi], instance[lo:hi], material[lo:hi] = hits.semantic, hits.instance, hits.material
        scale[lo:hi], diffuse[lo:hi] = hits.scale, hits.diffuse

    # Everything below works on returns only (sky and out-of-range rays are gone).
    hit = np.flatnonzero(np.isfinite(ranges) & (ranges >= model.min_range))
    ranges, world_dirs, normals = ranges[hit], world_dirs[hit], normals[hit]
    material, scale, diffuse = material[hit], scale[hit], diffuse[hit]
    cos_incidence = np.abs(np.einsum("ij,ij->i", normals, world_dirs))
    cos_incidence[diffuse] = rng.uniform(0.25, 1.0, int(diffuse.sum()))
    # Dropouts: a base rate, more at grazing incidence and for dark surfaces far away.
    reflect = materials.reflectivity_of(material) * scale
    weak = np.clip((ranges / model.max_range) ** 2 * (0.15 / np.maximum(reflect, 0.02)), 0, 1)
    p_drop = model.dropout + 0.5 * (cos_incidence < 0.06) + 0.8 * weak
    keep = np.flatnonzero(rng.random(hit.size) >= np.clip(p_drop, 0.0, 0.95))
    idx = hit[keep]
    ranges, material, scale, cos_incidence = ranges[keep], material[keep], scale[keep], cos_incidence[keep]
    noisy_range = ranges + rng.normal(0.0, model.range_noise, idx.size)
    realism = scene.realism
    if realism is not None:
        beams, n_beams = realism.beams(model, pattern, idx)
        noisy_range = noisy_range + realism.range_bias(scene.seed, sensor.name, beams, n_beams)
    local = pattern.directions[idx] * noisy_range[:, None]
    value = materials.intensity(world_points[idx], material, scale, ranges,
                                cos_incidence if realism is None else realism.incidence(cos_incidence), rng,
                                scene.seed, model.intensity_noise)
    if realism is not None:
        value = realism.intensity(value, scene.seed, sensor.name, beams, n_beams, rng)
    points = np.zeros(idx.size, dtype=point_dtype(model.has_ring))
    step = 2.0 ** -9
    points["x"], points["y"], points["z"] = (_quantize(local[:, i], step) for i in range(3))
    points["intensity"] = value
    if model.has_ring:
        points["ring"] = pattern.ring[idx]
    points["time"] = _quantize(pattern.time[idx], 2.0 ** -20)
    stamp = START_NS + frame_index * FRAME_NS
    return SensorFrame(sensor.name, stamp, points, semantic[idx].astype(np.uint16), instance[idx].astype(np.uint16),
                       sensor.extrinsic)


def _imu_samples(scene: Scene, frame_index: int, rng: np.random.Generator) -> list[ImuSample]:
    """100 Hz IMU in base_link: yaw rate and accelerations from the path's analytic
    kinematics (speed profile and curvature), roll/pitch rates from the ground slope."""
    samples = []
    dt = 1.0 / IMU_RATE_HZ
    per_frame = int(round(FRAME_PERIOD_S * IMU_RATE_HZ))
    times = frame_index * FRAME_PERIOD_S + np.arange(per_frame) * dt
    heading, speed, accel_t, curvature = scene.ego.kinematics(times)
    tangent = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], axis=1)
    normal = np.stack([-np.sin(heading), np.cos(heading), np.zeros_like(heading)], axis=1)
    accel_world = accel_t[:, None] * tangent + (speed ** 2 * curvature)[:, None] * normal
    for j, t in enumerate(times):
        rot = scene.ego_pose(t)[:3, :3]
        before, after = scene.ego_pose(t - IMU_DIFF_S)[:3, :3], scene.ego_pose(t + IMU_DIFF_S)[:3, :3]
        # Body rates from the rotation derivative (skew(w) = R^T dR/dt); yaw rate analytic.
        d_rot = rot.T @ (after - before) / (2 * IMU_DIFF_S)
        omega = np.array([d_rot[2, 1] - d_rot[1, 2], d_rot[0, 2] - d_rot[2, 0], d_rot[1, 0] - d_rot[0, 1]]) / 2.0
        omega += rot.T @ np.array([0.0, 0.0, speed[j] * curvature[j]]) - rot.T @ (rot @ omega * [0, 0, 1])
        specific_force = rot.T @ (accel_world[j] + GRAVITY)
        samples.append(ImuSample(START_NS + frame_index * FRAME_NS + int(round(j * dt * 1e9)), rot,
                                 omega + rng.normal(0.0, 0.002, 3), specific_force + rng.normal(0.0, 0.02, 3)))
    return samples


def simulate(scenario: str, lidar: str, frames: int, seed: int = 0, *, density: float = 1.0, imu: bool = True,
             motion_distortion: bool = True, sectors: int = 10, start_frame: int = 0, workers: int = 1,
             camera: str = "none", camera_size: tuple[int, int] = DEFAULT_SIZE) -> Iterator[Frame]:
    """Frames of a procedurally generated sequence; the same arguments give the same data
    (whatever ``workers``: frames are independent, each seeded by (seed, frame, sensor))."""
    config = SimConfig(scenario, lidar, frames, seed, density, imu, motion_distortion, sectors, start_frame,
                       camera, tuple(camera_size))
    yield from simulate_config(config, workers)


def _check(config: SimConfig) -> None:
    if config.frames < 0 or config.start_frame < 0:
        raise ValueError("frames and start_frame must be >= 0")
    if not 0.0 < config.density <= 4.0:
        raise ValueError("density must be in (0, 4]")
    make_cameras(config.camera, 1.0, config.camera_size)  # ValueError for an unknown setting


def _render_cameras(scene: Scene, cameras: list[MountedCamera], config: SimConfig, timeline: int) -> list[CameraFrame]:
    """Images at the frame stamp (global shutter), each with its own seed: the LiDAR is untouched."""
    t_frame = round(timeline * FRAME_PERIOD_S, 9)
    base_pose = scene.ego_pose(t_frame)
    frames = []
    for camera_index, camera in enumerate(cameras):
        rng = np.random.default_rng([int(config.seed), timeline, 1000 + camera_index, 23])
        prims = scene.primitives_at(t_frame, base_pose[:3, 3], RIG_REACH_M)
        frames.append(render(scene, camera, base_pose, prims, START_NS + timeline * FRAME_NS, rng))
    return frames


def _make_frame(scene: Scene, rig: list[MountedLidar], config: SimConfig, index: int,
                cameras: list[MountedCamera] | None = None) -> Frame:
    # ``timeline`` counts frames from the start of the scenario's story (ego and objects
    # start moving at timeline 0); ``index`` counts frames of this output.
    timeline = config.start_frame + index
    t_frame = timeline * FRAME_PERIOD_S
    # Each frame starts from empty caches, so its numbers never depend on which frames were
    # made before it (or in which process).
    scene.clear_caches()
    times = [t_frame + (np.arange(config.sectors) + 0.5) * FRAME_PERIOD_S / config.sectors, [t_frame]]
    if config.imu:
        imu_offsets = np.arange(int(round(FRAME_PERIOD_S * IMU_RATE_HZ))) / IMU_RATE_HZ
        times += [t_frame + imu_offsets + o for o in (-IMU_DIFF_S, 0.0, IMU_DIFF_S)]
    scene.prepare(np.concatenate(times))
    sensors = []
    for sensor_index, sensor in enumerate(rig):
        rng = np.random.default_rng([int(config.seed), timeline, sensor_index, 17])
        sensors.append(_cast_sensor(scene, sensor, timeline, config, rng))
    imu_rng = np.random.default_rng([int(config.seed), timeline, 99])
    imu = _imu_samples(scene, timeline, imu_rng) if config.imu else []
    images = _render_cameras(scene, cameras, config, timeline) if cameras else []
    return Frame(index, START_NS + timeline * FRAME_NS, scene.ego_pose(t_frame), sensors, imu, images)


_WORKER: dict = {}


def _worker_init(config: SimConfig) -> None:
    scene = build_scene(config.scenario, config.seed)
    _WORKER.update(config=config, scene=scene, rig=make_rig(config.lidar, scene.mount_height),
                   cameras=make_cameras(config.camera, scene.mount_height, config.camera_size))


def _worker_frame(index: int) -> Frame:
    return _make_frame(_WORKER["scene"], _WORKER["rig"], _WORKER["config"], index, _WORKER["cameras"])


def simulate_config(config: SimConfig, workers: int = 1) -> Iterator[Frame]:
    _check(config)
    if workers > 1 and config.frames > 1:
        import multiprocessing

        context = multiprocessing.get_context("fork")
        with context.Pool(min(workers, config.frames), _worker_init, (config,)) as pool:
            yield from pool.imap(_worker_frame, range(config.frames))
        return
    scene = build_scene(config.scenario, config.seed)
    rig = make_rig(config.lidar, scene.mount_height)
    cameras = make_cameras(config.camera, scene.mount_height, config.camera_size)
    for index in range(config.frames):
        yield _make_frame(scene, rig, config, index, cameras)


def rig_for(config: SimConfig) -> list[MountedLidar]:
    return make_rig(config.lidar, build_scene(config.scenario, config.seed).mount_height)


def cameras_for(config: SimConfig) -> list[MountedCamera]:
    return make_cameras(config.camera, build_scene(config.scenario, config.seed).mount_height, config.camera_size)
