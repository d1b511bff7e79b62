"""salt ui server without a browser: sequence I/O, edits, save atomicity, HTTP API hardening."""

from __future__ import annotations

import hashlib
import http.client
import json
import shutil
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from synthetic_run import DEFAULT_CARS, TINY_SEGMENT, make_run, read_frames

from salt_ui import sequence as sequence_module
from salt_ui.classes import (
    ClassFileError,
    LabelClass,
    load_classes,
    min_palette_distance,
    segment_palette,
    semantic_kitti_classes,
)
from salt_ui.model import EditError, LabelModel
from salt_ui.sequence import SequenceError, inspect_sequence, load_sequence
from salt_ui.server import AppState, SaltUiServer

ROOT = Path(__file__).resolve().parents[2]
CAR, BUILDING, ROAD, VEGETATION = 10, 50, 40, 70


def folder_digest(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(folder.iterdir()):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


@pytest.fixture
def run(tmp_path: Path) -> Path:
    make_run(tmp_path / "run")
    return tmp_path / "run"


def open_model(run_dir: Path, **kwargs: object) -> LabelModel:
    return LabelModel(load_sequence(inspect_sequence(run_dir)), semantic_kitti_classes(), **kwargs)  # type: ignore[arg-type]


def full_view_index_of_segment(model: LabelModel, segment: int) -> int:
    view = model.view(0, len(model.names) - 1)
    hits = np.flatnonzero(model.presegment[view.representative] == segment)
    assert hits.size, f"segment {segment} is not in the view"
    return int(hits[0])


# ------------------------------------------------------------------ sequence and classes
def test_finds_sequence_of_a_run_and_moves_points_into_the_first_frame(run: Path) -> None:
    layout = inspect_sequence(run)
    assert layout.directory == (run / "semantic_kitti/sequences/00").resolve()
    assert layout.presegment_source == "presegments" and len(layout.names) == 4
    data = load_sequence(layout)
    sequence = layout.directory
    for index in range(4):
        raw = np.fromfile(sequence / "velodyne" / f"{index:06d}.bin", dtype=np.float32).reshape(-1, 4)
        moved = data.xyz[data.offsets[index]: data.offsets[index + 1]]
        # The synthetic sensor moves 1 m along x per frame with no rotation.
        np.testing.assert_allclose(moved, raw[:, :3] + [index, 0, 0], atol=1e-4)
    assert inspect_sequence(sequence).directory == layout.directory  # a sequence folder directly


def test_camera_frame_poses_and_calib_tr_are_undone(tmp_path: Path) -> None:
    """KITTI poses.txt are camera poses: P_i = Tr L_i Tr^-1; the UI must work in the LiDAR frame."""
    sequence = tmp_path / "seq"
    (sequence / "velodyne").mkdir(parents=True)
    (sequence / "labels").mkdir()
    rng = np.random.default_rng(1)
    tr = np.eye(4)
    tr[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]  # LiDAR x forward -> camera z forward
    tr[:3, 3] = [0.1, -0.2, 0.3]
    lidar_poses, rows = [], []
    for index in range(3):
        yaw = 0.2 * index
        pose = np.eye(4)
        pose[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
        pose[:3, 3] = [2.0 * index + 5, index, 0.5]
        lidar_poses.append(pose)
        rows.append(" ".join(f"{v:.12e}" for v in (tr @ pose @ np.linalg.inv(tr))[:3].reshape(-1)))
        points = np.hstack([rng.uniform(-20, 20, (50, 3)), np.zeros((50, 1))]).astype(np.float32)
        points.tofile(sequence / "velodyne" / f"{index:06d}.bin")
        np.zeros(50, np.uint32).tofile(sequence / "labels" / f"{index:06d}.label")
    (sequence / "poses.txt").write_text("\n".join(rows) + "\n")
    (sequence / "calib.txt").write_text("P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr: "
                                        + " ".join(f"{v:.12e}" for v in tr[:3].reshape(-1)) + "\n")
    data = load_sequence(inspect_sequence(sequence))
    for index in range(3):
        raw = np.fromfile(sequence / "velodyne" / f"{index:06d}.bin", dtype=np.float32).reshape(-1, 4)
        relative = np.linalg.inv(lidar_poses[0]) @ lidar_poses[index]
        expected = raw[:, :3] @ relative[:3, :3].T + relative[:3, 3]
        np.testing.assert_allclose(data.xyz[data.offsets[index]: data.offsets[index + 1]], expected, atol=1e-3)


def test_rejects_folders_that_are_not_sequences(tmp_path: Path, run: Path) -> None:
    with pytest.raises(SequenceError, match="no SemanticKITTI sequence"):
        inspect_sequence(tmp_path)
    labels = run / "semantic_kitti/sequences/00/presegments/000002.label"
    labels.write_bytes(labels.read_bytes()[:-4])
    with pytest.raises(SequenceError, match="000002.label has"):
        inspect_sequence(run)


def test_presegments_fall_back_to_the_upper_bits_of_labels(tmp_path: Path) -> None:
    make_run(tmp_path / "run", presegments_folder=False)
    layout = inspect_sequence(tmp_path / "run")
    assert layout.presegment_source == "labels"
    data = load_sequence(layout)
    assert set(np.unique(data.presegment).tolist()) >= {1, 2, 3, TINY_SEGMENT}


def test_palette_never_comes_near_a_class_colour() -> None:
    classes = semantic_kitti_classes() + [LabelClass(300, "mine", (120, 200, 40), True, True)]
    palette = segment_palette(classes)
    assert palette.shape == (256, 3) and len({tuple(c) for c in palette.tolist()}) == 256
    assert min_palette_distance(palette, classes) >= 70.0


def test_class_files_yaml_and_json(tmp_path: Path) -> None:
    yaml_file = tmp_path / "kitti.yaml"
    yaml_file.write_text("labels:\n  0: unlabeled\n  10: car\n  40: road\n"
                         "color_map:\n  0: [0, 0, 0]\n  10: [245, 150, 100]\n  40: [255, 0, 255]\n")
    classes = {c.id: c for c in load_classes(yaml_file)}
    assert classes[10].color == (100, 150, 245) and classes[10].instanceable  # BGR -> RGB
    assert not classes[40].instanceable
    json_file = tmp_path / "classes.json"
    json_file.write_text(json.dumps([{"id": 5, "name": "cone", "color": "#ff8800", "instanceable": True}]))
    loaded = load_classes(json_file)
    assert [c.id for c in loaded] == [0, 5] and loaded[1].color == (255, 136, 0)
    json_file.write_text(json.dumps([{"id": 5, "name": "cone", "color": [300, 0, 0]}]))
    with pytest.raises(ClassFileError, match="colour"):
        load_classes(json_file)


def test_view_maps_display_points_to_original_points(run: Path) -> None:
    model = open_model(run, voxel_size=0.3)
    view = model.view(1, 2)
    window = np.arange(view.first, view.stop)
    assert view.first == model.offsets[1] and view.stop == model.offsets[3]
    # Each representative is the earliest point of its voxel and maps back to its display point.
    np.testing.assert_array_equal(view.display_of[view.representative - view.first], np.arange(view.size))
    earliest = np.full(view.size, np.iinfo(np.int64).max)
    np.minimum.at(earliest, view.display_of, window)
    np.testing.assert_array_equal(earliest, view.representative)
    # All points of one display point share a voxel.
    keys = model.voxel_keys[window]
    np.testing.assert_array_equal(keys, model.voxel_keys[view.representative][view.display_of])
    assert view.size < window.size


# ------------------------------------------------------------------ edits
def test_a_click_on_an_unsegmented_point_labels_only_that_display_point(run: Path) -> None:
    model = open_model(run)
    model.presegment[: int(model.offsets[1])] = 0  # frame 0 has no segments
    view = model.view(0, 0)
    result = model.assign(view, 5, ROAD)
    voxel = np.flatnonzero(view.display_of == 5)
    assert result["segment"] == 0 and result["points"] == voxel.size
    assert np.all(model.labels[voxel] == ROAD)
    assert np.count_nonzero((model.labels & 0xFFFF) == ROAD) == voxel.size


def test_class_click_labels_the_segment_in_every_frame_and_undo_redo(run: Path) -> None:
    model = open_model(run)
    view = model.view(0, 3)
    car = DEFAULT_CARS[0].segment
    result = model.assign(view, full_view_index_of_segment(model, car), CAR)
    in_segment = model.presegment == car
    assert result["points"] == int(in_segment.sum())
    assert np.all(model.labels[in_segment] == CAR)  # semantic car, instance cleared
    assert np.all((model.labels[~in_segment] & 0xFFFF) == 0)
    frames_hit = {int(np.searchsorted(model.offsets, i, side="right")) - 1 for i in np.flatnonzero(in_segment)}
    assert frames_hit == {0, 1, 2, 3}
    original = model.presegment << 16  # what the run's labels/ started with
    model.undo()
    np.testing.assert_array_equal(model.labels, original)
    model.redo()
    assert np.all(model.labels[in_segment] == CAR)
    with pytest.raises(EditError, match="unknown class"):
        model.assign(view, 0, 12345)
    with pytest.raises(EditError, match="index outside"):
        model.assign(view, view.size, CAR)


def test_lasso_skips_hidden_classes_and_a_small_window_only_touches_its_frames(run: Path) -> None:
    model = open_model(run)
    full = model.view(0, 3)
    model.assign(full, full_view_index_of_segment(model, 150), ROAD)
    window = model.view(1, 1)
    everything = list(range(window.size))
    result = model.lasso(window, everything, VEGETATION, hidden_classes=[ROAD])
    semantic = model.labels & 0xFFFF
    frame1 = slice(int(model.offsets[1]), int(model.offsets[2]))
    road = model.presegment == 150
    assert np.all(semantic[road] == ROAD)  # hidden: untouched
    assert np.all(semantic[frame1][~road[frame1]] == VEGETATION)
    outside = np.ones(model.labels.size, bool)
    outside[frame1] = False
    assert not np.any(semantic[outside & ~road] == VEGETATION)
    assert result["changed"] == int((~road[frame1]).sum())


def test_auto_instance_split_and_merge(run: Path) -> None:
    model = open_model(run)
    view = model.view(0, 3)
    for segment in (1, 2, 3, TINY_SEGMENT):
        model.assign(view, full_view_index_of_segment(model, segment), CAR)
    model.assign(view, full_view_index_of_segment(model, 240), BUILDING)
    result = model.auto_instance()
    instance = model.labels >> 16
    ids = {s: set(instance[model.presegment == s].tolist()) for s in (1, 2, 3, TINY_SEGMENT, 240)}
    assert result["instances"] == 3
    assert all(len(ids[s]) == 1 and 0 not in ids[s] for s in (1, 2, 3))
    assert len(ids[1] | ids[2] | ids[3]) == 3
    assert ids[TINY_SEGMENT] == {0} and (model.presegment == TINY_SEGMENT).sum() < 30
    assert ids[240] == {0}  # building is not instanceable
    assert np.all(instance[(model.labels & 0xFFFF) == 0] == 0)

    # Split: the frame-0 half of car 1 gets a new id.
    window = model.view(0, 0)
    car1 = np.flatnonzero(model.presegment[window.representative] == 1)
    split = model.split(window, car1.tolist())
    new_id = split["instances"][0]
    assert new_id not in ids[1] | ids[2] | ids[3]
    frame0 = slice(0, int(model.offsets[1]))
    assert set((model.labels[frame0] >> 16)[model.presegment[frame0] == 1].tolist()) == {new_id}
    later = model.presegment[int(model.offsets[1]):] == 1
    assert set((model.labels[int(model.offsets[1]):] >> 16)[later].tolist()) == ids[1]

    # Merge car 2 into car 3 (id and class of the first pick).
    merged = model.merge(view, [full_view_index_of_segment(model, 3), full_view_index_of_segment(model, 2)])
    assert merged["instance"] == next(iter(ids[3]))
    assert set((model.labels[model.presegment == 2] >> 16).tolist()) == ids[3]
    with pytest.raises(EditError, match="instance ids"):
        model.merge(view, [full_view_index_of_segment(model, 240), full_view_index_of_segment(model, 3)])
    with pytest.raises(EditError, match="auto instance|min_points"):
        model.auto_instance(0)


# ------------------------------------------------------------------ save
def test_save_writes_semantic_kitti_labels_and_reopens_the_same(run: Path) -> None:
    sequence = run / "semantic_kitti/sequences/00"
    protected = {name: folder_digest(sequence / name) for name in ("velodyne", "presegments")}
    model = open_model(run)
    view = model.view(0, 3)
    model.assign(view, full_view_index_of_segment(model, 1), CAR)
    model.assign(view, full_view_index_of_segment(model, 150), ROAD)
    model.auto_instance()
    assert model.status()["dirty"]
    result = model.save()
    assert result["files"] == 4 and not model.status()["dirty"]
    saved = np.concatenate(read_frames(sequence, "labels"))
    presegment = np.concatenate(read_frames(sequence, "presegments"))
    np.testing.assert_array_equal(saved, model.labels)
    assert np.all((saved[presegment == 1] & 0xFFFF) == CAR) and np.all((saved[presegment == 1] >> 16) > 0)
    assert np.all(saved[presegment == 150] == ROAD)
    assert {name: folder_digest(sequence / name) for name in protected} == protected
    assert not list((sequence / "labels").glob(".*"))
    reopened = open_model(run)
    np.testing.assert_array_equal(reopened.labels, model.labels)


def test_interrupted_save_leaves_previous_labels_intact(run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sequence = run / "semantic_kitti/sequences/00"
    before = folder_digest(sequence / "labels")
    model = open_model(run)
    model.assign(model.view(0, 3), full_view_index_of_segment(model, 150), ROAD)
    real_write = sequence_module._write_temp
    calls = {"n": 0}

    def failing_write(folder: Path, name: str, data: np.ndarray) -> Path:
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError("disk full (simulated)")
        return real_write(folder, name, data)

    monkeypatch.setattr(sequence_module.save_label_files, "__defaults__", (failing_write,))
    with pytest.raises(OSError, match="simulated"):
        model.save()
    assert folder_digest(sequence / "labels") == before
    assert model.status()["dirty"]
    monkeypatch.undo()
    model.save()
    assert folder_digest(sequence / "labels") != before


def test_killed_save_leaves_previous_labels_intact(run: Path) -> None:
    """A process killed mid-save (os._exit while writing temp files) changes no label file."""
    sequence = run / "semantic_kitti/sequences/00"
    before = folder_digest(sequence / "labels")
    script = f"""
import os, sys
sys.path[:0] = [{str(ROOT / 'src/salt_common')!r}, {str(ROOT / 'src/salt_ui')!r}]
import numpy as np
from salt_ui import sequence
from salt_ui.classes import semantic_kitti_classes
from salt_ui.model import LabelModel
model = LabelModel(sequence.load_sequence(sequence.inspect_sequence({str(run)!r})), semantic_kitti_classes())
model.labels[:] = 40
real, count = sequence._write_temp, [0]
def dying(folder, name, data):
    count[0] += 1
    if count[0] == 3:
        os._exit(9)
    return real(folder, name, data)
sequence.save_label_files.__defaults__ = (dying,)
model.save()
"""
    killed = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True, text=True, timeout=60)
    assert killed.returncode == 9, killed.stderr
    leftovers = list((sequence / "labels").glob(".*.tmp"))
    assert leftovers, "the killed save should have left its temp files behind"
    # Only temp files differ; the real label files are the previous ones, and the next save cleans up.
    for leftover in leftovers:
        leftover.unlink()
    assert folder_digest(sequence / "labels") == before


def test_save_creates_presegments_when_they_came_from_labels(tmp_path: Path) -> None:
    make_run(tmp_path / "run", presegments_folder=False)
    model = open_model(tmp_path / "run")
    original_segments = model.presegment.copy()
    model.assign(model.view(0, 3), full_view_index_of_segment(model, 240), BUILDING)
    model.auto_instance()
    assert model.save()["presegments_written"]
    reopened = open_model(tmp_path / "run")
    np.testing.assert_array_equal(reopened.presegment, original_segments)
    np.testing.assert_array_equal(reopened.labels, model.labels)


def test_save_refuses_folders_outside_or_over_the_input(run: Path) -> None:
    model = open_model(run)
    for folder in ("../elsewhere", "/tmp/x", "velodyne", "presegments/sub", ".", ""):
        with pytest.raises(EditError):
            model.save(folder)
    assert model.save("labels_review")["files"] == 4


# ------------------------------------------------------------------ HTTP
@pytest.fixture
def server(run: Path) -> Iterator[SaltUiServer]:
    state = AppState(inspect_sequence(run), semantic_kitti_classes(), 0.15, 30)
    state.load()
    instance = SaltUiServer(("127.0.0.1", 0), state)
    thread = threading.Thread(target=instance.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    yield instance
    instance.shutdown()
    instance.server_close()


def request(server: SaltUiServer, method: str, path: str, body: bytes | None = None,
            headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
    connection = http.client.HTTPConnection("127.0.0.1", server.server_address[1], timeout=10)
    all_headers = {"Content-Type": "application/json"} if body is not None else {}
    all_headers.update(headers or {})
    connection.request(method, path, body=body, headers=all_headers)
    response = connection.getresponse()
    data = response.read()
    connection.close()
    return response.status, dict(response.getheaders()), data


def post(server: SaltUiServer, path: str, payload: object) -> tuple[int, dict]:
    status, _, data = request(server, "POST", path, json.dumps(payload).encode())
    return status, json.loads(data)


def raw_get(server: SaltUiServer, raw_path: str) -> tuple[int, bytes]:
    with socket.create_connection(("127.0.0.1", server.server_address[1]), timeout=10) as sock:
        sock.sendall(f"GET {raw_path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n".encode())
        chunks = []
        while chunk := sock.recv(65536):
            chunks.append(chunk)
    head, _, body = b"".join(chunks).partition(b"\r\n\r\n")
    return int(head.split()[1]), body


def test_api_info_view_and_a_class_click(server: SaltUiServer) -> None:
    status, _, data = request(server, "GET", "/api/info")
    info = json.loads(data)
    assert status == 200 and info["status"] == "ready" and info["frames"] == 4
    status, headers, data = request(server, "GET", "/api/view?start=0&end=3")
    count = int(headers["X-Salt-Points"])
    assert status == 200 and len(data) == count * 20
    segments = np.frombuffer(data, dtype="<u4", count=count, offset=count * 12)
    index = int(np.flatnonzero(segments == 1)[0])
    status, result = post(server, "/api/assign", {"view": [0, 3], "point": index, "class": CAR})
    assert status == 200 and result["segment"] == 1 and result["dirty"] and result["undo"] == 1
    _, _, labels = request(server, "GET", "/api/labels?start=0&end=3")
    labels_array = np.frombuffer(labels, dtype="<u4")
    assert np.all(labels_array[segments == 1] == CAR)
    status, result = post(server, "/api/save", {})
    assert status == 200 and result["files"] == 4 and not result["dirty"]
    status, result = post(server, "/api/classes", {"name": "cone", "color": "#ff8800", "instanceable": True})
    assert status == 200 and result["class"]["id"] >= 300 and result["class"]["user"]


@pytest.mark.parametrize("raw_path", ["/static/../../../../etc/passwd", "/static/%2e%2e/%2e%2e/cli.py",
                                      "/static/..%2f..%2fserver.py", "/../../etc/passwd"])
def test_paths_outside_the_served_folder_are_refused(server: SaltUiServer, raw_path: str) -> None:
    status, body = raw_get(server, raw_path)
    assert status in (403, 404)
    assert "error" in json.loads(body)
    assert b"root:" not in body and b"def " not in body


@pytest.mark.parametrize(("path", "body", "expected", "message"), [
    ("/api/assign", b"{not json", 400, "malformed JSON"),
    ("/api/assign", b"[1, 2]", 400, "must be an object"),
    ("/api/assign", b'{"view": [0, 3], "point": "x", "class": 10}', 400, "display point"),
    ("/api/assign", b'{"view": [0, 99], "point": 0, "class": 10}', 400, "outside frames"),
    ("/api/assign", b'{"view": "all", "point": 0, "class": 10}', 400, "view must be"),
    ("/api/assign", b'{"view": [0, 3], "point": 0, "class": 99999}', 400, "unknown class"),
    ("/api/lasso", b'{"view": [0, 3], "points": [0, -1], "class": 10}', 400, "index outside"),
    ("/api/lasso", b'{"view": [0, 3], "points": [0], "class": 10, "hidden": "x"}', 400, "hidden"),
    ("/api/merge", b'{"view": [0, 3], "points": [0]}', 400, "exactly two"),
    ("/api/auto_instance", b'{"min_points": -3}', 400, "min_points"),
    ("/api/undo", b"{}", 400, "nothing to undo"),
    ("/api/save", b'{"folder": "../../outside"}', 400, "outside the sequence"),
    ("/api/save", b'{"folder": "velodyne"}', 400, "refusing"),
    ("/api/classes", b'{"name": "", "color": "#000000"}', 400, "name"),
    ("/api/nothing", b"{}", 404, "no such endpoint"),
])
def test_malformed_requests_get_a_clear_json_error(server: SaltUiServer, path: str, body: bytes,
                                                   expected: int, message: str) -> None:
    status, _, data = request(server, "POST", path, body)
    assert status == expected
    error = json.loads(data)
    assert message in error["error"] and error["status"] == expected


def test_requests_from_other_origins_are_refused(server: SaltUiServer) -> None:
    status, _, data = request(server, "POST", "/api/undo", b"{}", {"Content-Type": "text/plain"})
    assert status == 415 and "application/json" in json.loads(data)["error"]
    status, _, data = request(server, "GET", "/api/info", headers={"Host": "attacker.example:80"})
    assert status == 403
    status, _, _ = request(server, "PUT", "/api/save", b"{}")
    assert status == 405
    status, _, data = request(server, "GET", "/api/view?start=a")
    assert status == 400 and "integers" in json.loads(data)["error"]
    status, _, data = request(server, "POST", "/api/undo", b"{}", {"Content-Length": str(1 << 40)})
    assert status == 413


def test_page_says_how_to_build_when_the_bundle_is_missing(server: SaltUiServer, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    from salt_ui import server as server_module

    monkeypatch.setattr(server_module, "STATIC_DIR", tmp_path / "no-bundle")
    status, headers, body = request(server, "GET", "/")
    assert status == 200 and b"build.sh" in body and headers["Content-Type"].startswith("text/html")
    status, _, body = request(server, "GET", "/static/app.js")
    assert status == 404 and "error" in json.loads(body)


def test_cli_binds_loopback_prints_the_url_and_rejects_a_bad_folder(run: Path, tmp_path: Path) -> None:
    env = {"PYTHONPATH": f"{ROOT / 'src/salt_common'}:{ROOT / 'src/salt_ui'}", "PATH": "/usr/bin:/bin"}
    bad = subprocess.run([sys.executable, "-m", "salt_ui.cli", str(tmp_path / "missing")], env=env,
                         check=False, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "is not a folder" in bad.stderr
    process = subprocess.Popen([sys.executable, "-m", "salt_ui.cli", str(run)], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None
        url = ""
        for _ in range(5):
            line = process.stdout.readline()
            if "open http" in line:
                url = line.split("open ", 1)[1].strip()
                break
        assert url.startswith("http://127.0.0.1:") and int(url.rsplit(":", 1)[1].strip("/")) > 0
    finally:
        process.terminate()
        process.wait(timeout=10)


def test_bundle_build_script_is_idempotent() -> None:
    if shutil.which("node") is None:
        pytest.skip("node is not installed")
    build = ROOT / "src/salt_ui/build.sh"
    first = subprocess.run(["bash", str(build)], check=False, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    second = subprocess.run(["bash", str(build)], check=False, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0 and "up to date" in second.stdout
    assert (ROOT / "src/salt_ui/salt_ui/static/app.js").stat().st_size > 100_000
