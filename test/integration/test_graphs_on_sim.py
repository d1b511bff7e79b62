"""The graphs on the simulated demo bags: the ground stages improve on the baseline,
and a multi-LiDAR rig whose sensor stops mid-bag still labels every frame."""

import json
import subprocess
import sys
from pathlib import Path

from salt_common.bag import BagWriter, read_messages
from salt_eval.io import load
from salt_eval.metrics import evaluate_sequence

BAGS = Path(__file__).resolve().parents[2] / "bags"


def salt_label(bag: Path, out: Path, *options: str) -> dict:
    result = subprocess.run([sys.executable, "-m", "salt_bringup.cli", "label", str(bag), "--out", str(out),
                             *options], capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads((out / "run.json").read_text())


def test_ground_stages_and_salt_beat_the_baseline(tmp_path):
    bag = BAGS / "urban64.mcap"
    salt_label(bag, tmp_path / "baseline", "--graph", "baseline")
    summary = salt_label(bag, tmp_path / "ground", "--graph", "baseline_ground")
    assert summary["frames_out"] == summary["frames_in"] == 20
    assert {"ground_split", "ground_cluster", "baseline_labeler"} <= set(summary["stage_ms_median"])
    salt_label(bag, tmp_path / "salt")  # the default graph: SALT with the weights-free segmenter
    pq = {}
    for name in ("baseline", "ground", "salt"):
        data = load(tmp_path / name, bag)
        pq[name] = evaluate_sequence(data.frame, data.gt_label, data.pred_segment).summary["PQ"]
    assert pq["ground"] > pq["baseline"] + 5, pq
    assert pq["salt"] > pq["ground"] + 10, pq


def test_writer_compresses_the_output_bag_on_request(tmp_path):
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    params = tmp_path / "zstd.yaml"
    params.write_text("writer:\n  ros__parameters:\n    mcap_compression: zstd\n")
    bag = BAGS / "urban64.mcap"
    summary = salt_label(bag, tmp_path / "zstd", "--graph", "baseline", "--params", str(params))
    assert summary["frames_out"] == summary["frames_in"] == 20
    with open(tmp_path / "zstd" / "labels.mcap", "rb") as handle:
        compressions = {r.compression for r in StreamReader(handle, emit_chunks=True).records if isinstance(r, Chunk)}
    assert compressions == {"zstd"}
    data = load(tmp_path / "zstd", bag)  # readable as ever: the evaluator loads the labels from it
    assert len(set(data.frame.tolist())) == 20 and (data.pred_segment != 0).any()


def test_sensor_that_stops_mid_bag(tmp_path):
    bag = tmp_path / "campus_hap_stops.mcap"
    kept = {}
    with BagWriter(bag) as writer:
        for topic, msgtype, stamp, raw in read_messages(BAGS / "campus3.mcap", raw=True):
            if topic == "/lidar/hap/points" and kept.get(topic, 0) >= 10:
                continue
            kept[topic] = kept.get(topic, 0) + 1
            writer.write_raw(topic, msgtype, stamp, raw)
    summary = salt_label(bag, tmp_path / "run", "--graph", "baseline")
    assert summary["frames_out"] == summary["frames_in"] == 20
    late = [f for f in summary["frames"] if f["frame"] >= 10]
    assert all(any("/lidar/hap/points" in w for w in f["warnings"]) for f in late)
    counts = {}
    for topic, _, _, _ in read_messages(tmp_path / "run" / "labels.mcap", raw=True):
        counts[topic] = counts.get(topic, 0) + 1
    assert counts["/salt/labels/hap"] == 10, counts
    assert counts["/salt/labels/vlp32"] == counts["/salt/labels/mid360"] == 20


def _odometry_log(run: Path) -> str:
    return "\n".join(p.read_text() for p in (run / "logs").glob("odometry*"))


def test_imu_gives_the_rotation_prior_and_an_imu_that_stops_is_survived(tmp_path):
    """The demo bag's /imu is found and used for every frame after the first; an IMU that stops
    after 1 s (frame 10's stamp) leaves the later frames on the constant-velocity prediction after
    one bounded wait, named in the log, and every frame is labelled."""
    salt_label(BAGS / "urban64.mcap", tmp_path / "imu", "--graph", "baseline")
    assert "rotation prior in 19 frames, 0 frames without IMU coverage" in _odometry_log(tmp_path / "imu")
    bag = tmp_path / "imu_stops.mcap"
    with BagWriter(bag) as writer:
        for topic, msgtype, stamp, raw in read_messages(BAGS / "urban64.mcap", raw=True):
            if topic == "/imu" and stamp > 1_700_000_002_500_000_000:
                continue
            writer.write_raw(topic, msgtype, stamp, raw)
    summary = salt_label(bag, tmp_path / "stops", "--graph", "baseline")
    assert summary["frames_out"] == summary["frames_in"] == 20
    log = _odometry_log(tmp_path / "stops")
    assert "rotation prior in 10 frames, 9 frames without IMU coverage" in log, log[-2000:]
    assert "frame 11: topic '/imu': no sample up to the frame's stamp after 10.0 s" in log


def test_process_groups_change_nothing_but_the_processes(tmp_path):
    """The salt graph's default container (ground_split + ground_cluster + superframe in one process) and
    one process per node give the same labels, bit for bit; each node's log name still exists. Without
    the IMU: the gyro prior makes the odometry depend on when IMU samples arrive, run to run."""
    bag = tmp_path / "urban_no_imu.mcap"
    with BagWriter(bag) as writer:
        for topic, msgtype, stamp, raw in read_messages(BAGS / "urban64.mcap", raw=True):
            if topic != "/imu":
                writer.write_raw(topic, msgtype, stamp, raw)
    grouped = salt_label(bag, tmp_path / "grouped")
    alone = salt_label(bag, tmp_path / "alone", "--group", "none")
    assert grouped["frames_out"] == alone["frames_out"] == 20
    assert set(grouped["stage_ms_median"]) == set(alone["stage_ms_median"])

    def labels(run: Path) -> dict:  # the ids (the serialised bytes' CDR padding is not defined)
        return {(topic, stamp): bytes(msg.labels) for topic, _, stamp, msg in read_messages(run / "labels.mcap")
                if topic.startswith("/salt/labels/")}

    assert labels(tmp_path / "grouped") == labels(tmp_path / "alone") and labels(tmp_path / "alone")
    logs = tmp_path / "grouped" / "logs"
    assert (logs / "ground_split.log").is_symlink() and "end of stream" in (logs / "superframe.log").read_text()
    assert not (tmp_path / "alone" / "logs" / "ground_split.log").is_symlink()
