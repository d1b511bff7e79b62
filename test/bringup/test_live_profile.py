"""`salt label --profile live`: every frame labelled at once from the world voxel map, the heavy pass in a
process of its own refining it; its figures in run.json; its own knobs refused by name."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

BAGS = Path(__file__).resolve().parents[2] / "bags"
OBJECT_ID_BASE = 1000


def salt(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "salt_bringup.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_live_profile_labels_every_frame_and_reports_latency(tmp_path):
    out = tmp_path / "run"
    params = tmp_path / "live.yaml"  # the 20 frames might all be labelled before the heavy pass's process is up
    params.write_text("live:\n  ros__parameters:\n    heavy: true\n    heavy_wait_start: true\n")
    result = salt("label", str(BAGS / "urban64.mcap"), "--out", str(out), "--profile", "live", "--params", str(params))
    assert result.returncode == 0, result.stderr[-3000:]
    run = json.loads((out / "run.json").read_text())
    assert run["profile"] == "live" and run["complete"]
    assert run["frames_out"] == run["frames_in"] > 0
    assert set(run["latency_ms"]) == {"p50", "p95", "max"} and 0 < run["latency_ms"]["p50"] <= run["latency_ms"]["max"]
    assert run["heavy_windows"] >= 1, "the heavy pass never ran"
    sequence = out / "semantic_kitti" / "sequences" / "00"
    labels = sorted((sequence / "presegments").glob("*.label"))
    scans = sorted((sequence / "velodyne").glob("*.bin"))
    assert len(labels) == len(scans) == run["frames_out"]
    objects_seen = set()
    for label, scan in zip(labels, scans, strict=True):
        ids = np.fromfile(label, np.uint32)
        assert len(ids) == len(np.fromfile(scan, np.float32)) // 4
        assert (ids != 0).all(), f"{label.name}: unlabelled points"
        objects_seen |= set(np.unique(ids[ids > OBJECT_ID_BASE]).tolist())
    assert len(objects_seen) > 5
    assert "latency p50" in result.stderr


def test_live_profile_ids_persist_across_frames(tmp_path):
    """Most object ids of a frame were already there the frame before (the map, not per-frame clusters)."""
    out = tmp_path / "run"
    assert salt("label", str(BAGS / "urban64.mcap"), "--out", str(out), "--profile", "live").returncode == 0
    frames = sorted((out / "semantic_kitti" / "sequences" / "00" / "presegments").glob("*.label"))
    kept = []
    previous: set[int] | None = None
    for path in frames:
        ids = np.fromfile(path, np.uint32)
        values, counts = np.unique(ids[ids > OBJECT_ID_BASE], return_counts=True)
        big = set(values[counts >= 200].tolist())
        if previous is not None and big:
            kept.append(len(big & previous) / len(big))
        previous = set(values.tolist())
    assert np.median(kept) > 0.8, kept


def test_live_profile_refuses_an_unknown_knob_by_name(tmp_path):
    params = tmp_path / "live.yaml"
    params.write_text("live:\n  ros__parameters:\n    ground_every: 3\n")
    result = salt("label", str(BAGS / "urban64.mcap"), "--out", str(tmp_path / "run"), "--profile", "live",
                  "--params", str(params), timeout=120)
    assert result.returncode == 2
    assert "live.ground_every" in result.stderr and "ground_every_frames" in result.stderr
    assert not (tmp_path / "run" / "run.json").exists()


def test_live_profile_writer_thread_writes_what_the_inline_writer_does(tmp_path):
    """The writer thread (the default) changes when the files are written, not what: every frame, in order."""
    runs = {}
    for name, threads in (("thread", "true"), ("inline", "false")):
        params = tmp_path / f"{name}.yaml"
        params.write_text(f"live:\n  ros__parameters:\n    heavy: false\n    writer_thread: {threads}\n")
        out = tmp_path / name
        result = salt("label", str(BAGS / "urban64.mcap"), "--out", str(out), "--profile", "live", "--params",
                      str(params))
        assert result.returncode == 0, result.stderr[-3000:]
        runs[name] = out
    thread, inline = (json.loads((runs[n] / "run.json").read_text()) for n in ("thread", "inline"))
    assert thread["complete"] and thread["frames_out"] == inline["frames_out"] == thread["frames_in"] > 0
    assert [f["frame"] for f in thread["frames"]] == list(range(thread["frames_out"]))
    assert thread["frames"] == inline["frames"]
    for kind in ("presegments", "velodyne"):
        files = sorted((runs["thread"] / "semantic_kitti" / "sequences" / "00" / kind).iterdir())
        assert len(files) == thread["frames_out"]
        for path in files:
            assert path.read_bytes() == (runs["inline"] / path.relative_to(runs["thread"])).read_bytes(), path.name
