"""A synthetic `salt label` run folder written with numpy: a street scanned by a moving LiDAR.

Scene (world frame, z up, ground z = 0): ground patches every 20 m along x (segments 100+k),
two building walls at y = +-12 m cut into 25 m blocks (segments 200+k / 300+k), parked cars
(boxes, segments 1..), and a tiny cluster (segment 77, fewer than 30 points over the run).
The sensor drives along +x; presegment ids are temporally consistent, as SALT's are.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

SENSOR_HEIGHT = 1.73
TINY_SEGMENT = 77
TINY_POINTS_PER_FRAME = 4


@dataclass(frozen=True)
class Box:
    segment: int
    low: tuple[float, float, float]
    high: tuple[float, float, float]


DEFAULT_CARS = (
    Box(1, (6.0, 3.0, 0.0), (10.5, 4.8, 1.5)),
    Box(2, (14.0, -5.0, 0.0), (18.5, -3.2, 1.5)),
    Box(3, (22.0, 3.2, 0.0), (26.0, 5.0, 1.6)),
)


def _ray_box(origin: np.ndarray, dirs: np.ndarray, box: Box) -> np.ndarray:
    low = np.asarray(box.low) - origin
    high = np.asarray(box.high) - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = low / dirs
        t2 = high / dirs
    near = np.nanmax(np.minimum(t1, t2), axis=1)
    far = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (far >= near) & (far > 0)
    return np.where(hit, np.maximum(near, 0.0), np.inf)


def scan(position: np.ndarray, beams: int, azimuths: int, cars: tuple[Box, ...], max_range: float,
         rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Sensor-frame x y z intensity (float32) and presegment ids of one scan at ``position``."""
    elevation = np.deg2rad(np.linspace(-24.8, 2.0, beams))
    azimuth = np.linspace(-np.pi, np.pi, azimuths, endpoint=False)
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)
    origin = np.array([position[0], position[1], SENSOR_HEIGHT])
    candidates = [np.where(dirs[:, 2] < 0, -origin[2] / np.where(dirs[:, 2] < 0, dirs[:, 2], -1), np.inf)]
    for wall_y in (12.0, -12.0):
        toward = np.sign(dirs[:, 1]) == np.sign(wall_y - origin[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wall_y - origin[1]) / dirs[:, 1]
        z = origin[2] + t * dirs[:, 2]
        candidates.append(np.where(toward & (z < 14.0), t, np.inf))
    candidates += [_ray_box(origin, dirs, car) for car in cars]
    stacked = np.stack(candidates)
    which = np.argmin(stacked, axis=0)
    t = stacked[which, np.arange(len(dirs))]
    keep = np.isfinite(t) & (t < max_range)
    t, which, dirs = t[keep], which[keep], dirs[keep]
    t = t + rng.normal(0.0, 0.01, t.shape)
    world = origin + dirs * t[:, None]
    segment = np.zeros(len(t), dtype=np.uint32)
    ground = which == 0
    segment[ground] = 100 + np.floor(world[ground, 0] / 20.0).clip(-50, 50).astype(np.int64) + 50
    for k, offset in ((1, 200), (2, 300)):
        on_wall = which == k
        segment[on_wall] = offset + np.floor(world[on_wall, 0] / 25.0).clip(-40, 40).astype(np.int64) + 40
    for k, car in enumerate(cars):
        segment[which == 3 + k] = car.segment
    # A small cluster segment near the road: too small to become an instance.
    tiny = np.array([4.0, -2.0, 0.4]) + rng.normal(0, 0.05, (TINY_POINTS_PER_FRAME, 3))
    world = np.vstack([world, tiny])
    segment = np.concatenate([segment, np.full(TINY_POINTS_PER_FRAME, TINY_SEGMENT, np.uint32)])
    local = world - origin + np.array([0.0, 0.0, SENSOR_HEIGHT])  # sensor frame = base_link here
    local[:, 2] -= SENSOR_HEIGHT
    intensity = rng.uniform(0, 1, (len(local), 1))
    return np.hstack([local, intensity]).astype(np.float32), segment


def make_run(run_dir: Path, frames: int = 4, beams: int = 16, azimuths: int = 360, step: float = 1.0,
             cars: tuple[Box, ...] = DEFAULT_CARS, max_range: float = 60.0, seed: int = 0,
             presegments_folder: bool = True) -> Path:
    """Writes RUN/semantic_kitti/sequences/00 like `salt label`; returns the sequence folder."""
    rng = np.random.default_rng(seed)
    sequence = Path(run_dir) / "semantic_kitti" / "sequences" / "00"
    for folder in ("velodyne", "presegments", "labels"):
        (sequence / folder).mkdir(parents=True, exist_ok=True)
    poses = []
    for index in range(frames):
        position = np.array([index * step, 0.0])
        points, segment = scan(position, beams, azimuths, cars, max_range, rng)
        name = f"{index:06d}"
        points.tofile(sequence / "velodyne" / f"{name}.bin")
        if presegments_folder:
            segment.tofile(sequence / "presegments" / f"{name}.label")
        (segment.astype(np.uint32) << 16).tofile(sequence / "labels" / f"{name}.label")
        pose = np.eye(4)
        pose[:3, 3] = [position[0], position[1], SENSOR_HEIGHT]
        poses.append(pose)
    if not presegments_folder:
        (sequence / "presegments").rmdir()
    (sequence / "poses.txt").write_text(
        "".join(" ".join(f"{v:.9e}" for v in pose[:3].reshape(-1)) + "\n" for pose in poses))
    tr = " ".join(f"{v:.1f}" for v in np.eye(4)[:3].reshape(-1))
    (sequence / "calib.txt").write_text(f"Tr: {tr}\n")
    (sequence / "times.txt").write_text("".join(f"{0.1 * i:.6e}\n" for i in range(frames)))
    return sequence


def read_frames(sequence: Path, folder: str) -> list[np.ndarray]:
    return [np.fromfile(p, dtype=np.uint32) for p in sorted((sequence / folder).glob("*.label"))]
