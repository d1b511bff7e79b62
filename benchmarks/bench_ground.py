"""Ground split and ground clustering: speed (ms/frame) and quality against simulator truth.

    .venv/bin/python benchmarks/bench_ground.py [--frames 30] [--repeat 20] [--no-sim]

Speed: median ms/frame of the ground split (Patchwork++ via GroundSplitter, and with the
uint8 `ground` field appended as the node does) on the real KITTI scans
(/work/shared/data/kitti-00-real, ~124k points) and on simulated urban HDL-64 scans; median
ms/frame of the streaming ground clustering (GroundClusterer.add_frame) on a simulated
urban drive with its ground-truth poses (first frame = the initial fit, reported apart).

Quality (simulated bags, salt_sim, every LiDAR merged in base_link as the odometry node
does): ground split precision / recall per scenario (ground = road, parking, sidewalk,
other-ground/floor, lane-marking, terrain), ceiling precision / recall indoors; ground
clustering purity (share of ground points whose cluster's majority class is their own
class) and id consistency (share of points in an already-seen cell that get the id the
cell had before).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _package in ("salt_common", "salt_ground", "salt_sim"):
    sys.path.insert(0, str(ROOT / "src" / _package))

from salt_common.pointcloud import structured  # noqa: E402
from salt_common.transforms import transform_points  # noqa: E402
from salt_common.wire import POINT_CEILING, POINT_GROUND  # noqa: E402
from salt_ground.cloud_fields import with_uint8_field  # noqa: E402
from salt_ground.ground_cluster import GroundClusterer  # noqa: E402
from salt_ground.ground_split import GroundSplitConfig, GroundSplitter  # noqa: E402

KITTI_DIR = Path("/work/shared/data/kitti-00-real/velodyne")
GROUND_CLASSES = (40, 44, 48, 49, 60, 72)
CEILING_CLASS = 53
# scenario -> (lidar rig, beams of the primary LiDAR, indoor)
SCENARIOS = {"urban": ("hdl64", 64, False), "campus": ("campus_rig", 32, False), "indoor": ("vlp16", 16, True)}


def median_ms(samples: list[float]) -> float:
    return float(np.median(samples) * 1e3)


def min_ms(samples: list[float]) -> float:
    return float(np.min(samples) * 1e3)


def kitti_scans() -> list[np.ndarray]:
    return [np.fromfile(p, dtype=np.float32).reshape(-1, 4) for p in sorted(KITTI_DIR.glob("*.bin"))]


def sim_frames(scenario: str, lidar: str, n_frames: int):
    """(base xyz float32, intensity in [0, 1] per LiDAR, semantic, pose) per simulated frame."""
    from salt_sim.simulate import simulate

    scales: dict[str, float] = {}
    for frame in simulate(scenario, lidar, n_frames, imu=False):
        xyz, intensity, semantic = [], [], []
        for sensor in frame.sensors:
            local = np.stack([sensor.points[c] for c in "xyz"], 1).astype(np.float64)
            xyz.append(transform_points(sensor.extrinsic, local).astype(np.float32))
            raw = sensor.points["intensity"].astype(np.float32)
            scale = scales.setdefault(sensor.name, float(np.percentile(raw, 99)) or 1.0)
            intensity.append(np.clip(raw / scale, 0.0, 1.0))
            semantic.append(sensor.semantic)
        yield np.concatenate(xyz), np.concatenate(intensity), np.concatenate(semantic), frame.pose


def time_split(scans: list[np.ndarray], config: GroundSplitConfig, repeat: int) -> tuple[float, float, float]:
    splitter = GroundSplitter(config)
    split, split_and_field = [], []
    for k in range(repeat):
        xyz = scans[k % len(scans)]
        started = time.perf_counter()
        labels = splitter.classify(xyz)
        split.append(time.perf_counter() - started)
        cloud = structured(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], intensity=np.zeros(len(xyz), np.float32))
        started = time.perf_counter()
        with_uint8_field(cloud, "ground", splitter.classify(xyz))
        split_and_field.append(time.perf_counter() - started)
        del labels
    return median_ms(split), median_ms(split_and_field), min_ms(split)


def precision_recall(predicted: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    hits = int(np.count_nonzero(predicted & truth))
    return hits / max(int(np.count_nonzero(predicted)), 1), hits / max(int(np.count_nonzero(truth)), 1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30, help="simulated frames per scenario")
    parser.add_argument("--repeat", type=int, default=20, help="timed runs of the split")
    parser.add_argument("--no-sim", action="store_true", help="KITTI only (no salt_sim)")
    args = parser.parse_args(argv)

    print(f"== ground split speed (ms/frame, median; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} CPUs) ==")
    scans = kitti_scans()
    if scans:
        xyz = [s[:, :3] for s in scans]
        split, with_field, fastest = time_split(xyz, GroundSplitConfig(sensor_height_m=1.73), args.repeat)
        splitter = GroundSplitter(GroundSplitConfig(sensor_height_m=1.73))
        share = np.mean([np.mean(splitter.classify(x) == POINT_GROUND) for x in xyz])
        print(f"KITTI real ({len(scans)} scans, {np.mean([len(s) for s in scans]):.0f} pts): "
              f"split {split:.1f} ms (min {fastest:.1f}), split + field {with_field:.1f} ms; ground share {share:.2f} "
              "(no labels: qualitative only)")
    else:
        print(f"KITTI scans not found in {KITTI_DIR}")

    try:
        import salt_sim  # noqa: F401
    except ImportError:
        args.no_sim = True
        print("salt_sim not importable: simulator figures left out")
    if args.no_sim:
        return 0

    frames = {name: list(sim_frames(name, rig, args.frames)) for name, (rig, _, _) in SCENARIOS.items()}
    urban_xyz = [f[0] for f in frames["urban"]]
    split, with_field, fastest = time_split(urban_xyz, GroundSplitConfig(beams=64, sensor_height_m=0.0), args.repeat)
    print(f"sim urban hdl64 ({np.mean([len(x) for x in urban_xyz]):.0f} pts): split {split:.1f} ms "
          f"(min {fastest:.1f}), "
          f"split + field {with_field:.1f} ms")

    print("\n== ground split quality vs simulator truth (all frames pooled) ==")
    cluster_inputs: dict[str, list] = {}
    for name, (rig, beams, indoor) in SCENARIOS.items():
        # as the ground_split node configures it: its defaults (base_link on the ground; flat band indoors)
        config = GroundSplitConfig(beams=beams, indoor=indoor)
        splitter = GroundSplitter(config)
        labels = [splitter.classify(f[0]) for f in frames[name]]
        predicted = np.concatenate(labels)
        semantic = np.concatenate([f[2] for f in frames[name]])
        precision, recall = precision_recall(predicted == POINT_GROUND, np.isin(semantic, GROUND_CLASSES))
        line = f"{name:7s} ({rig}, {len(frames[name])} frames): ground P {precision:.3f} R {recall:.3f}"
        if indoor:
            c_precision, c_recall = precision_recall(predicted == POINT_CEILING, semantic == CEILING_CLASS)
            line += f"; ceiling P {c_precision:.3f} R {c_recall:.3f}"
        print(line)
        cluster_inputs[name] = [(f, lab) for f, lab in zip(frames[name], labels, strict=True)]

    print("\n== ground clustering (20 clusters, 0.2 m cells, 5x5 window, 10 bins) ==")
    for name, inputs in cluster_inputs.items():
        clusterer = GroundClusterer()
        times, ids_all, classes_all = [], [], []
        consistent = seen = 0
        for (xyz, intensity, semantic, pose), labels in inputs:
            on_ground = labels == POINT_GROUND
            world = transform_points(pose, xyz[on_ground])
            before = clusterer.ids_of(world)
            started = time.perf_counter()
            ids = clusterer.add_frame(world, intensity[on_ground])
            times.append(time.perf_counter() - started)
            known = before > 0
            seen += int(known.sum())
            consistent += int(np.count_nonzero(ids[known] == before[known]))
            ids_all.append(ids)
            classes_all.append(semantic[on_ground])
        ids, classes = np.concatenate(ids_all), np.concatenate(classes_all)
        _, class_index = np.unique(classes, return_inverse=True)
        table = np.zeros((int(ids.max()) + 1, int(class_index.max()) + 1), np.int64)
        np.add.at(table, (ids, class_index), 1)
        purity = table.max(axis=1).sum() / max(len(ids), 1)
        print(f"{name:7s}: first frame (fit) {times[0] * 1e3:.0f} ms, then median {median_ms(times[1:]):.1f} ms"
              f"/frame (min {min_ms(times[1:]):.1f}; {np.mean([len(i) for i in ids_all]):.0f} ground pts), "
              f"{clusterer.refits} refits; "
              f"purity {purity:.3f}; id consistency {consistent / max(seen, 1):.3f}; {clusterer.n_cells} cells")
    return 0


if __name__ == "__main__":
    sys.exit(main())
