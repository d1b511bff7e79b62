"""Long sequence: the writer core fed a 5,000-frame id stream as real KITTI scans make it (~170 new
segment ids a frame), printing segment ids used, SemanticKITTI sequences written, RSS over time and
the write time per frame; then checks every sequence as LABELER reads it (file i <-> poses line i,
instance ids < 65,536 and one segment per instance id).

    .venv/bin/python benchmarks/bench_long_sequence.py                      # 5,000 frames, ~1.2 GB on disk
    .venv/bin/python benchmarks/bench_long_sequence.py --frames 600 --points 120000   # dense, full-size scans

The whole graph on a simulated drive of 5,000 frames takes hours on 2 cores; the writer is the only stage
whose state grows with the number of segment ids, so it is fed directly (no ROS). Output goes to a
temporary folder, removed at the end unless --keep.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

from salt_bringup.writer_core import MAX_INSTANCE_IDS, SemanticKittiWriter
from salt_common import semantic_kitti as kitti


def frame_ids(rng: np.random.Generator, frame: int, points: int, new_per_frame: int, visible_frames: int,
              ground_share: float) -> np.ndarray:
    """Segment ids of one frame: the segments born in the last ``visible_frames`` frames (ids are
    handed out in birth order, as the tracker does), a ground share with id 0."""
    first = max(0, frame - visible_frames + 1) * new_per_frame + 1
    last = (frame + 1) * new_per_frame + 1
    ids = rng.integers(first, last, size=points, dtype=np.uint32)
    ids[rng.random(points) < ground_share] = 0
    # every new segment of this frame has at least one point, so ~new_per_frame ids are new each frame
    born = np.arange(frame * new_per_frame + 1, last, dtype=np.uint32)
    ids[: len(born)] = born
    return ids


def check(root: Path) -> list[dict]:
    """Each sequence as LABELER reads it."""
    table = []
    for seq in sorted(p for p in root.iterdir() if p.is_dir()):
        names = kitti.frame_indices(seq)
        poses = len((seq / "poses.txt").read_text().splitlines())
        times = len((seq / "times.txt").read_text().splitlines())
        assert names == kitti.frame_indices(seq, "labels") == list(range(len(names))), seq
        assert poses == times == len(names), (seq, poses, times, len(names))
        pairs = set()
        for i in names:
            _, instance = kitti.decode_label(kitti.read_labels(seq, i))
            segment = kitti.read_labels(seq, i, "presegments")
            pairs |= set(zip(segment.tolist(), instance.tolist(), strict=True))
        segments = {s for s, _ in pairs}
        instances = {i for _, i in pairs}
        assert len(pairs) == len(segments) == len(instances), f"{seq}: an instance id names two segments"
        assert max(instances) <= MAX_INSTANCE_IDS
        table.append({"sequence": seq.name, "frames": len(names), "instance_ids": len(instances - {0})})
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--points", type=int, default=12000, help="points per frame (KITTI: ~120,000)")
    parser.add_argument("--new-ids", type=int, default=170, help="new segment ids per frame (real KITTI: ~170)")
    parser.add_argument("--visible-frames", type=int, default=10, help="frames a segment stays in view")
    parser.add_argument("--every", type=int, default=500, help="print a line every this many frames")
    parser.add_argument("--no-check", action="store_true", help="skip reading every sequence back")
    parser.add_argument("--keep", action="store_true", help="keep the output folder")
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    run = Path(tempfile.mkdtemp(prefix="salt_long_"))
    process = psutil.Process()
    writer = SemanticKittiWriter(run)
    xyzi = rng.standard_normal((args.points, 4)).astype(np.float32)
    started = time.perf_counter()
    write_s = 0.0
    print(f"{'frame':>6} {'ids used':>9} {'sequences':>9} {'RSS MB':>7} {'ms/frame':>8}")
    for frame in range(args.frames):
        ids = frame_ids(rng, frame, args.points, args.new_ids, args.visible_frames, 0.4)
        pose = np.eye(4)
        pose[0, 3] = 0.8 * frame  # ~8 m/s at 10 Hz
        t0 = time.perf_counter()
        writer.write_frame(frame, xyzi, ids, pose, 0.1 * frame)
        write_s += time.perf_counter() - t0
        if (frame + 1) % args.every == 0 or frame + 1 == args.frames:
            print(f"{frame + 1:>6} {(frame + 1) * args.new_ids:>9} {len(writer.parts):>9} "
                  f"{process.memory_info().rss / 1e6:>7.0f} {1e3 * write_s / (frame + 1):>8.2f}", flush=True)
    writer.finish()
    wall = time.perf_counter() - started
    table = writer.sequences()
    print(f"\n{args.frames} frames, {args.frames * args.new_ids:,} segment ids, {len(table)} sequences "
          f"({', '.join(str(e['frames']) for e in table)} frames), problems {len(writer.problems)}; "
          f"write {1e3 * write_s / args.frames:.2f} ms/frame, wall {wall:.1f} s, "
          f"disk {sum(p.stat().st_size for p in run.rglob('*') if p.is_file()) / 1e9:.2f} GB")
    if not args.no_check:
        t0 = time.perf_counter()
        checked = check(run / "semantic_kitti" / "sequences")
        assert sum(e["frames"] for e in checked) == args.frames
        print(f"checked {len(checked)} sequences as LABELER reads them ({time.perf_counter() - t0:.1f} s): "
              f"max instance id {max(e['instance_ids'] for e in checked)}, one segment per instance id")
    if args.keep:
        print(f"output in {run}")
    else:
        shutil.rmtree(run)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
