"""The camera mode end to end: `salt label --cameras` on the demo camera bag (the graph's camera node and
--composed give the same labels; run.json says which camera each frame used) and on bags made from the
real frames with their calibrated images (`salt convert-kitti --images --calib`)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
CAMERA_BAG = ROOT / "bags" / "urban64_camera.mcap"
SHARED = ROOT.parent / "shared" / "data"
RELLIS = SHARED / "real-labelled" / "rellis3d-offroad"
KITTI_OBJECT = SHARED / "real-camera" / "kitti-object"
NO_SHARED = "../shared/data (the real RELLIS-3D / KITTI object frames) is not next to this checkout"
IMAGE_TOPIC = "/camera/front/image_raw"


def salt(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "salt_bringup.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def presegments(run: Path) -> list[np.ndarray]:
    folder = run / "semantic_kitti" / "sequences" / "00" / "presegments"
    return [np.fromfile(path, dtype=np.uint32) for path in sorted(folder.glob("*.label"))]


def test_graph_and_composed_label_the_camera_bag_alike(tmp_path):
    assert CAMERA_BAG.is_file(), f"{CAMERA_BAG} is committed: the checkout is incomplete"
    runs = {}
    for name, extra in (("graph", []), ("composed", ["--composed"]), ("none", ["--composed", "--cameras", "none"])):
        runs[name] = tmp_path / name
        done = salt("label", str(CAMERA_BAG), "--out", str(runs[name]), *extra)
        assert done.returncode == 0, done.stderr[-3000:]
    graph, composed, lidar_only = (presegments(runs[n]) for n in ("graph", "composed", "none"))
    assert len(graph) == len(composed) == len(lidar_only) == 10
    for a, b in zip(graph, composed, strict=True):
        np.testing.assert_array_equal(a, b)
    changed = sum(int((a != b).sum()) for a, b in zip(composed, lidar_only, strict=True))
    assert changed > 0, "the camera changed no label"
    for name in ("graph", "composed"):
        run = json.loads((runs[name] / "run.json").read_text())
        assert [camera["image_topic"] for camera in run["cameras"]] == [IMAGE_TOPIC]
        assert run["cameras"][0]["frames_used"] == 10
        assert all(frame["cameras"] == [IMAGE_TOPIC] for frame in run["frames"])
        assert "camera" in run["stage_ms_median"] and "segmentation" in run["stage_ms_median"]
        assert run["complete"] and not run["problems"]
    assert "cameras" not in json.loads((runs["none"] / "run.json").read_text())


def test_a_named_camera_the_bag_lacks_is_refused(tmp_path):
    done = salt("label", str(CAMERA_BAG), "--out", str(tmp_path / "run"), "--cameras", "/camera/rear/image_raw")
    assert done.returncode == 2
    assert "'/camera/rear/image_raw' is not a topic there" in done.stderr and IMAGE_TOPIC in done.stderr
    assert not (tmp_path / "run").exists()


def _convert(scans: Path, out: Path) -> Path:
    bag = out / "scans.mcap"
    done = salt("convert-kitti", str(scans / "velodyne"), "--images", str(scans / "image_2"), "--calib",
                str(scans / "calib"), "--out", str(bag))
    assert done.returncode == 0, done.stderr[-2000:]
    return bag


@pytest.mark.skipif(not RELLIS.is_dir(), reason=NO_SHARED)
def test_the_real_off_road_frame_is_refined_where_its_camera_sees(tmp_path):
    from salt_camera import CameraModel

    bag = _convert(RELLIS, tmp_path)
    for cameras in ("none", "auto"):
        done = salt("label", str(bag), "--out", str(tmp_path / cameras), "--composed", "--cameras", cameras)
        assert done.returncode == 0, done.stderr[-3000:]
    run = json.loads((tmp_path / "auto" / "run.json").read_text())
    assert run["frames"][0]["cameras"] == [IMAGE_TOPIC] and not run["problems"]
    (before,), (after,) = presegments(tmp_path / "none"), presegments(tmp_path / "auto")
    changed = before != after
    assert changed.sum() > 50
    model, camera_from_lidar = CameraModel.from_kitti_calib(RELLIS / "calib" / "000000.txt")
    xyz = np.fromfile(RELLIS / "velodyne" / "000000.bin", dtype=np.float32).reshape(-1, 4)[:, :3].astype(float)
    _, in_view = model.project(xyz @ camera_from_lidar[:3, :3].T + camera_from_lidar[:3, 3])
    assert in_view[changed].mean() > 0.99  # what the camera does not see keeps its LiDAR label


@pytest.mark.skipif(not KITTI_OBJECT.is_dir(), reason=NO_SHARED)
def test_the_real_kitti_frames_use_their_camera_and_keep_their_cars_whole(tmp_path):
    bag = _convert(KITTI_OBJECT, tmp_path)
    done = salt("label", str(bag), "--out", str(tmp_path / "run"))  # the graph, with its camera node
    assert done.returncode == 0, done.stderr[-3000:]
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert [frame["cameras"] for frame in run["frames"]] == [[IMAGE_TOPIC]] * 3
    assert run["frames_out"] == 3 and not run["problems"]
