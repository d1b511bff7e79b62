"""The optional camera mode (salt_camera) on the real scans with a calibrated camera image.

Each real frame is labelled LiDAR-only once (`salt convert-kitti` + `salt label --composed`, cached in
--work), then the camera stage (salt_camera.label_with_cameras: image segmentation, association with a
depth buffer, refinement) is applied to those labels, and both are scored side by side:

- RELLIS-3D off-road (../shared/data/real-labelled/rellis3d-offroad, per-point labels): PQ, points to
  fix, clicks (salt_eval's zero-shot protocol, classes semantic-kitti), and the camera stage's ms
  against the LiDAR-only graph's ms per frame;
- KITTI object (../shared/data/real-camera/kitti-object, 3 single frames with 3D boxes): per box the
  share of its object points in the box's majority segment and the segments holding >= 10 % of them
  (a car should stay one segment, with and without the camera).

    .venv/bin/python benchmarks/bench_camera_real.py
    .venv/bin/python benchmarks/bench_camera_real.py --work /tmp/salt-camera --repeat 5
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _package in sorted((ROOT / "src").glob("*/pyproject.toml")):  # before the editable install, too
    if str(_package.parent) not in sys.path:
        sys.path.insert(0, str(_package.parent))

from salt_camera import CameraModel, CameraStageConfig, CameraView, RefineConfig, label_with_cameras  # noqa: E402
from salt_common.wire import OBJECT_ID_BASE  # noqa: E402
from salt_eval.metrics import evaluate_sequence  # noqa: E402

SHARED = ROOT / ".." / "shared" / "data"
RELLIS = SHARED / "real-labelled" / "rellis3d-offroad"
KITTI_OBJECT = SHARED / "real-camera" / "kitti-object"
SALT = [sys.executable, "-m", "salt_bringup.cli"]
BOX_TYPES = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram")


def label_lidar_only(velodyne: Path, name: str, work: Path, force: bool) -> tuple[np.ndarray, np.ndarray, dict]:
    """(points (N, 4) of the run, LiDAR-only presegment ids (N,), run.json) of the single scan ``name``."""
    scan_dir = work / f"{name}_scan" / "velodyne"
    run = work / f"{name}_run"
    seq = run / "semantic_kitti" / "sequences" / "00"
    if force or not (seq / "presegments" / "000000.label").is_file():
        scan_dir.mkdir(parents=True, exist_ok=True)
        target = scan_dir / "000000.bin"
        target.unlink(missing_ok=True)
        target.symlink_to(velodyne.resolve())
        bag = work / f"{name}.mcap"
        subprocess.run([*SALT, "convert-kitti", str(scan_dir), "--out", str(bag)], check=True, capture_output=True)
        subprocess.run([*SALT, "label", str(bag), "--out", str(run), "--force", "--composed"], check=True,
                       capture_output=True)
    points = np.fromfile(seq / "velodyne" / "000000.bin", dtype=np.float32).reshape(-1, 4)
    labels = np.fromfile(seq / "presegments" / "000000.label", dtype=np.uint32)
    return points, labels, json.loads((run / "run.json").read_text())


def lidar_ms_per_frame(run: dict) -> float:
    """The LiDAR-only graph's time per frame: the sum of its stages' median ms (one frame each here)."""
    return float(sum(run["stage_ms_median"].values()))


def score(gt: np.ndarray, labels: np.ndarray) -> dict:
    result = evaluate_sequence(np.zeros(labels.size, dtype=np.int64), gt, labels, class_map="semantic-kitti",
                               pred_is_ground=labels < OBJECT_ID_BASE).to_dict()
    return result["summary"]


def camera_pass(points: np.ndarray, labels: np.ndarray, image_path: Path, calib: Path, config: CameraStageConfig,
                repeat: int, grey: bool = False):
    """``grey``: the control, a uniform grey image of the same size (what the refinement does without colour)."""
    model, T = CameraModel.from_kitti_calib(calib)
    image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    if grey:
        image = np.full_like(image, 128)
    view = CameraView(image=image, model=model, T_cam_from_lidar=T, bgr=True)
    label_with_cameras(points[:, :3], labels, [view], config=config)  # warm-up (numba load, caches)
    runs = [label_with_cameras(points[:, :3], labels, [view], config=config) for _ in range(max(1, repeat))]
    ms = {k: float(np.median([r.ms[k] for r in runs])) for k in runs[0].ms}
    return runs[0], ms


def boxes_in_lidar(label_file: Path, calib: Path) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(type, 4x4 LiDAR -> box frame, half extents (l/2, h/2, w/2)) of the KITTI 3D boxes (rectified camera-0
    frame: location = bottom centre, rotation_y about the camera's y axis)."""
    values = {}
    for line in calib.read_text().splitlines():
        key, _, rest = line.partition(":")
        if rest.split():
            values[key.strip()] = np.array([float(v) for v in rest.split()])
    rect = np.eye(4)
    rect[:3, :3] = values["R0_rect"].reshape(3, 3)
    velo = np.eye(4)
    velo[:3, :4] = values["Tr_velo_to_cam"].reshape(3, 4)
    cam_from_lidar = rect @ velo
    out = []
    for line in label_file.read_text().splitlines():
        f = line.split()
        if not f or f[0] not in BOX_TYPES:
            continue
        h, w, length = map(float, f[8:11])
        x, y, z, ry = map(float, f[11:15])
        c, s = np.cos(ry), np.sin(ry)
        box_from_cam = np.eye(4)
        rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # box -> camera
        box_from_cam[:3, :3] = rot.T
        box_from_cam[:3, 3] = -rot.T @ np.array([x, y - h / 2, z])  # box centre at the origin
        out.append((f[0], box_from_cam @ cam_from_lidar, np.array([length / 2, h / 2, w / 2])))
    return out


def box_consistency(points: np.ndarray, labels: np.ndarray, boxes, min_points: int = 20) -> list[dict]:
    """Per box with >= ``min_points`` object points inside (the lowest 15 cm left out: the ground):
    share in the majority segment and the number of segments with >= 10 % of its points."""
    rows = []
    for kind, T, half in boxes:
        local = points[:, :3] @ T[:3, :3].T + T[:3, 3]
        inside = np.all(np.abs(local) <= half, axis=1) & (local[:, 1] < half[1] - 0.15)  # y down: bottom
        inside &= labels >= OBJECT_ID_BASE
        if inside.sum() < min_points:
            continue
        _, counts = np.unique(labels[inside], return_counts=True)
        rows.append({"type": kind, "points": int(inside.sum()), "majority_share": float(counts.max() / inside.sum()),
                     "segments": int((counts >= 0.1 * inside.sum()).sum())})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--work", type=Path, default=None, help="folder for bags and runs (default: a temp dir)")
    parser.add_argument("--force", action="store_true", help="label the scans again even when cached in --work")
    parser.add_argument("--repeat", type=int, default=3, help="camera stage runs per frame (median ms)")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args()
    if not RELLIS.is_dir():
        sys.exit(f"{RELLIS} is missing: the real data live in ../shared/data next to the checkout")
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-bench-camera-"))
    work.mkdir(parents=True, exist_ok=True)
    variants = {"camera": CameraStageConfig(),  # the defaults
                "camera+merge": CameraStageConfig(refine=RefineConfig(merge_objects=True)),
                "grey control": CameraStageConfig()}  # a uniform image: what the colour adds is camera - this
    results: dict = {}

    points, labels, run = label_lidar_only(RELLIS / "velodyne" / "000000.bin", "rellis3d-offroad", work, args.force)
    gt = np.fromfile(RELLIS / "labels" / "000000.label", dtype=np.uint32)
    lidar_ms = lidar_ms_per_frame(run)
    before = score(gt, labels)
    rows = [("LiDAR-only", before, lidar_ms, None)]
    results["rellis3d-offroad"] = {"lidar_only": before, "lidar_only_ms_per_frame": lidar_ms}
    for name, config in variants.items():
        camera, ms = camera_pass(points, labels, RELLIS / "image_2" / "000000.png", RELLIS / "calib" / "000000.txt",
                                 config, args.repeat, grey=name == "grey control")
        after = score(gt, camera.labels)
        rows.append((name, after, ms["total"], camera))
        results["rellis3d-offroad"][name] = {"scores": after, "ms": ms, "stats": vars(camera.stats),
                                             "points_seen_by_camera": int((camera.point_segment >= 0).sum())}
    seen = int((rows[1][3].point_segment >= 0).sum())
    print(f"RELLIS-3D off-road, 1 frame, 1 camera 1920x1200; {seen} of {points.shape[0]} points seen by the camera")
    header = ["PQ", "PQ_th", "PQ_st", "mIoU"]
    print(f"{'':13s} " + " ".join(f"{h:>6s}" for h in header) + f" {'to fix %':>9s} {'clicks':>7s} {'ms/frame':>9s}")
    for name, s, frame_ms, camera in rows:
        extra = "" if camera is None else f"  (+{100 * frame_ms / lidar_ms:.1f} % of the LiDAR-only frame)"
        print(f"{name:13s} " + " ".join(f"{s[h]:6.2f}" for h in header)
              + f" {s['points_to_fix']:9.2f} {s['clicks']:7d} {frame_ms:9.1f}{extra}")
        if camera is not None:
            stage_ms = results["rellis3d-offroad"][name]["ms"]
            print(f"{'':13s} camera stage ms: {', '.join(f'{k} {v:.1f}' for k, v in stage_ms.items())}; "
                  f"changes: {vars(camera.stats)}")

    print("\nKITTI object, 3 single frames: object points inside each 3D box (share in the majority segment, "
          "segments with >= 10 % of them)")
    for i in range(3):
        name = f"{i:06d}"
        velodyne = KITTI_OBJECT / "velodyne" / f"{name}.bin"
        if not velodyne.is_file():
            continue
        points, labels, run = label_lidar_only(velodyne, f"kitti-object-{name}", work, args.force)
        calib = KITTI_OBJECT / "calib" / f"{name}.txt"
        boxes = boxes_in_lidar(KITTI_OBJECT / "label_2" / f"{name}.txt", calib)
        lidar_ms = lidar_ms_per_frame(run)
        per_variant = {"LiDAR-only": box_consistency(points, labels, boxes)}
        results[f"kitti-object-{name}"] = {"lidar_only_ms_per_frame": lidar_ms}
        line = []
        for variant, config in variants.items():
            camera, ms = camera_pass(points, labels, KITTI_OBJECT / "image_2" / f"{name}.png", calib, config,
                                     args.repeat, grey=variant == "grey control")
            per_variant[variant] = box_consistency(points, camera.labels, boxes)
            results[f"kitti-object-{name}"][variant] = {"ms": ms, "stats": vars(camera.stats)}
            line.append(f"{variant} {ms['total']:.1f} ms wall, {ms['cpu_total']:.1f} ms CPU "
                        f"(+{100 * ms['total'] / lidar_ms:.1f} %)")
        results[f"kitti-object-{name}"]["boxes"] = per_variant
        print(f"frame {name}: LiDAR-only {lidar_ms:.0f} ms/frame; " + ", ".join(line))
        for k, box in enumerate(per_variant["LiDAR-only"]):
            cells = [f"{v} {100 * rows_[k]['majority_share']:5.1f} % / {rows_[k]['segments']}"
                     for v, rows_ in per_variant.items()]
            print(f"  {box['type']:10s} {box['points']:5d} points: " + " | ".join(cells))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))


if __name__ == "__main__":
    main()
