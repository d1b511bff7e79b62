"""salt ui in a real browser: Debian's chromium driven by playwright-core (node), no network.

Skips only when node or chromium is missing. Screenshots go to RUN/pictures/ (and to
$SALT_UI_PICTURES when set, so CI or the README can keep them). Timing figures are printed
(run with -s to see them) and written to RUN/ui_timings.json; they are asserted only when
SALT_UI_ASSERT_TIMING=1 (the team's rule: no timed asserts on the 2-core CI machine).
"""

from __future__ import annotations

import json
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
import pytest
from synthetic_run import DEFAULT_CARS, TINY_SEGMENT, make_run, read_frames

ROOT = Path(__file__).resolve().parents[2]
DRIVER = Path(__file__).resolve().parent / "drive_ui.mjs"
CHROMIUM = os.environ.get("SALT_UI_CHROMIUM", "/usr/bin/chromium")
WEB = ROOT / "src/salt_ui/web"
CAR, BUILDING, ROAD = 10, 50, 40

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed (apt-get install -y nodejs npm)"),
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"chromium is not installed at {CHROMIUM} "
                       "(apt-get install -y chromium)"),
]


@pytest.fixture(scope="module", autouse=True)
def built_front_end() -> None:
    """npm ci + bundle (idempotent); a failure here is a real failure, not a skip."""
    result = subprocess.run(["bash", str(ROOT / "src/salt_ui/build.sh")], check=False, capture_output=True,
                            text=True, timeout=900)
    assert result.returncode == 0, f"src/salt_ui/build.sh failed:\n{result.stdout}\n{result.stderr}"
    assert (WEB / "node_modules/playwright-core").is_dir()


@contextmanager
def salt_ui(run_dir: Path, *extra: str) -> Iterator[tuple[str, float]]:
    """Starts `python -m salt_ui.cli RUN` on a free port; yields (url, start time as epoch s)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT / "src/salt_common"), str(ROOT / "src/salt_ui"), os.environ.get("PYTHONPATH", "")]))
    started = time.time()
    process = subprocess.Popen([sys.executable, "-m", "salt_ui.cli", str(run_dir), "--port", "0", *extra],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    assert process.stdout is not None

    def pump() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            lines.put(line)

    threading.Thread(target=pump, daemon=True).start()
    try:
        url = ""
        deadline = time.monotonic() + 60
        while not url and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=1)
            except queue.Empty:
                assert process.poll() is None, process.stderr.read() if process.stderr else ""
                continue
            if "open http" in line:
                url = line.split("open ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:"), "salt ui printed no URL"
        yield url, started
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()


def drive(config: dict, timeout: float = 300) -> dict:
    completed = subprocess.run(["node", str(DRIVER), json.dumps(config)], check=False, capture_output=True,
                               text=True, timeout=timeout)
    sys.stderr.write(completed.stderr)
    lines = [line for line in completed.stdout.splitlines() if line.startswith("{")]
    assert lines, f"driver printed no result (rc {completed.returncode}):\n{completed.stderr}"
    result = json.loads(lines[-1])
    assert result["ok"], f"browser scenario failed: {result.get('error')}\nsteps: {result['steps']}"
    assert not result["offsite"], f"the page tried to reach the network: {result['offsite']}"
    assert not result["consoleErrors"], f"console errors: {result['consoleErrors']}"
    return result


def keep_pictures(pictures: Path) -> None:
    target = os.environ.get("SALT_UI_PICTURES")
    if target:
        Path(target).mkdir(parents=True, exist_ok=True)
        for picture in pictures.glob("*.png"):
            shutil.copy2(picture, Path(target) / picture.name)


def test_refine_a_run_in_chromium(tmp_path: Path) -> None:
    run = tmp_path / "run"
    sequence = make_run(run)
    pictures = run / "pictures"
    pictures.mkdir()
    velodyne_before = [p.read_bytes() for p in sorted((sequence / "velodyne").iterdir())]
    presegments_before = read_frames(sequence, "presegments")
    cars = [car.segment for car in DEFAULT_CARS]
    with salt_ui(run) as (url, _):
        result = drive({"url": url, "pictures": str(pictures), "scenario": "refine", "carSegments": cars,
                        "tinySegment": TINY_SEGMENT, "wallSegment": 240, "groundSegment": 150})
    keep_pictures(pictures)

    # Frame window slider, hide/show, a user class.
    assert result["windowAfterSlider"] == [1, 3] and 0 < result["windowCount"] < result["displayPoints"]
    assert result["hiddenRoad"] == result["roadDisplayPoints"] > 0 and result["hiddenAfterShowAll"] == 0
    assert result["userClass"]["instanceable"] and result["userClass"]["color"] == [255, 127, 0]
    assert result["userClass"]["id"] >= 300
    # Lasso re-labelled car 3's points, and undo restored them.
    assert set(result["lassoCarC"]) == {70}
    assert set(result["afterUndoCarC"]) == {CAR}
    # Auto Instance: one id per car segment, none for the tiny segment.
    auto = {int(k): v for k, v in result["instancesAfterAuto"].items()}
    assert all(len(auto[c]) == 1 and auto[c][0] > 0 for c in cars)
    assert len({auto[c][0] for c in cars}) == 3
    assert auto[TINY_SEGMENT] == [0]

    # The saved files, read back with numpy.
    saved = read_frames(sequence, "labels")
    segments = read_frames(sequence, "presegments")
    assert [len(s) for s in saved] == [len(s) for s in segments]
    labels, presegment = np.concatenate(saved), np.concatenate(segments)
    semantic, instance = labels & 0xFFFF, labels >> 16
    for car in cars:
        assert np.all(semantic[presegment == car] == CAR), f"car segment {car} not all car"
    assert np.all(semantic[presegment == TINY_SEGMENT] == 0)  # never clicked
    assert np.all(semantic[presegment == 240] == BUILDING) and np.all(instance[presegment == 240] == 0)
    assert np.all(semantic[presegment == 150] == ROAD)
    # Merge put car 2 into car 1's instance; the split gave part of car 3 a new id.
    car_a, car_b, car_c = (set(instance[presegment == c].tolist()) for c in cars)
    assert car_a == car_b == {auto[cars[0]][0]}
    assert len(result["splitCarC"]) == 2 and auto[cars[2]][0] in result["splitCarC"]
    assert car_c == set(result["splitCarC"]) and not car_c & car_a
    # Everything else stays unlabelled; Auto Instance cleared the instance ids `salt label` put there.
    untouched = ~np.isin(presegment, [*cars, 240, 150])
    assert np.all(labels[untouched] == 0)
    # Input never written.
    assert [p.read_bytes() for p in sorted((sequence / "velodyne").iterdir())] == velodyne_before
    for before, after in zip(presegments_before, read_frames(sequence, "presegments"), strict=True):
        np.testing.assert_array_equal(before, after)

    # Reopening (a new server, a new page) shows the same state.
    with salt_ui(run) as (url, _):
        reopened = drive({"url": url, "pictures": str(pictures), "scenario": "reopen"})
    keep_pictures(pictures)
    assert reopened["digest"] == result["digest"]
    for name in ("ui-01-presegments.png", "ui-02-classes.png", "ui-03-instances.png",
                 "ui-04-saved-classes.png", "ui-05-reopened-instances.png"):
        assert (pictures / name).stat().st_size > 10_000
    clicks = [round(c["ms"], 1) for c in result["clicks"]]
    print(f"\nsalt ui small run: page ready {result['pageOpenMs']} ms, class clicks {clicks} ms")


def test_scale_100_frames_64_beams(tmp_path: Path) -> None:
    """~11M points: open time (command start -> cloud drawn) and class-click re-colour time."""
    run = tmp_path / "run"
    began = time.perf_counter()
    sequence = make_run(run, frames=100, beams=64, azimuths=1800, step=1.0, max_range=80.0,
                        cars=tuple(DEFAULT_CARS))
    generate_s = time.perf_counter() - began
    points = sum(p.stat().st_size // 16 for p in (sequence / "velodyne").iterdir())
    pictures = run / "pictures"
    pictures.mkdir()
    with salt_ui(run) as (url, started):
        result = drive({"url": url, "pictures": str(pictures), "scenario": "scale",
                        "clickSegments": [1, 2, 3, 240, 150, 151]}, timeout=600)
        open_s = time.time() - started  # includes the click scenario; the figure is below
        with urllib.request.urlopen(f"{url}api/info", timeout=30) as response:
            info = json.loads(response.read())
    keep_pictures(pictures)
    opened_s = result["readyEpochMs"] / 1000 - started
    clicks = [c["ms"] for c in result["clicks"]]
    figures = {
        "frames": 100, "points": points, "display_points": result["displayPoints"],
        "generate_s": round(generate_s, 2), "server_load_s": info.get("load_seconds"),
        "server_load_cpu_s": info.get("load_cpu_seconds"), "load_average_1min": round(os.getloadavg()[0], 2),
        "open_s_command_to_cloud_drawn": round(opened_s, 2), "page_open_s": round(result["pageOpenMs"] / 1000, 2),
        "class_click_ms": [round(c, 1) for c in clicks], "class_click_ms_max": round(max(clicks), 1),
        "class_click_confirmed_ms": [round(c["confirmedMs"], 1) for c in result["clicks"]],
        "class_click_server_ms": [c["serverMs"] for c in result["clicks"]], "total_s": round(open_s, 2),
    }
    (run / "ui_timings.json").write_text(json.dumps(figures, indent=1))
    print(f"\nsalt ui scale: {json.dumps(figures)}")
    for folder in ("velodyne", "presegments", "labels"):  # ~0.3 GB; keep only pictures and figures
        shutil.rmtree(sequence / folder)
    assert points > 10_000_000
    partial = cv2.imread(str(pictures / "ui-scale-clicked.png"))
    full = cv2.imread(str(pictures / "ui-scale-clicked-full-redraw.png"))
    differing = float(np.any(partial != full, axis=2).mean())
    print(f"salt ui scale: partial vs full redraw, {differing:.4%} of pixels differ")
    assert differing < 0.01
    if os.environ.get("SALT_UI_ASSERT_TIMING") == "1":
        assert opened_s <= 10.0 and max(clicks) <= 200.0
