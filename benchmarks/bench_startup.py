"""What starting the graph costs: `salt label BAG` with the node processes forked from the fork server
(the default) and with `--no-fork` (an interpreter per process), alternated, side by side. Prints per
run the whole command's time, the writer's lifetime (`run.json` wall_s), the CPU of every process
of the run (psutil, user + system, sampled every 0.2 s by bench_quality's sampler) and the summed
PSS. BENCHMARKS.md, session 6.

    .venv/bin/python benchmarks/bench_startup.py bags/urban64.mcap --rounds 2
    .venv/bin/python benchmarks/bench_startup.py /tmp/bq/urban_4_s11.mcap --rounds 3   # start-up almost alone
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from bench_quality import SALT, peak_rss_of_tree  # the same sampler: CPU per process, summed RSS and PSS


def run_once(bag: Path, out: Path, extra: list[str]) -> dict:
    shutil.rmtree(out, ignore_errors=True)
    started = time.monotonic()
    process = subprocess.Popen([*SALT, "label", str(bag), "--out", str(out), *extra],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    stop, memory = threading.Event(), {}
    sampler = threading.Thread(target=peak_rss_of_tree, args=(process, stop, memory),
                               kwargs={"interval_s": 0.2, "count_root": True}, daemon=True)
    sampler.start()
    process.wait()
    command_s = time.monotonic() - started
    stop.set()
    sampler.join()
    if process.returncode != 0:
        raise RuntimeError(f"salt label {bag} {extra} exited {process.returncode}; logs in {out}/logs")
    run = json.loads((out / "run.json").read_text())
    return {"command_s": command_s, "writer_s": run["wall_s"], "frames": run["frames_out"],
            "cpu_s": sum(memory["cpu_s"].values()), "per_process": memory["cpu_s"], "pss_mb": memory["peak_pss_mb"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bag", type=Path)
    parser.add_argument("--rounds", type=int, default=2, help="fork / no-fork pairs (default 2)")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="salt-startup-"))
    print(f"{args.bag}: fork server (default) against --no-fork, alternated")
    try:
        for round_index in range(args.rounds):
            for label, extra in (("fork", []), ("no-fork", ["--no-fork"])):
                r = run_once(args.bag, work / "run", extra)
                processes = " ".join(f"{k}={v:.1f}" for k, v in sorted(r["per_process"].items()))
                print(f"  round {round_index + 1} {label:8s} command {r['command_s']:5.1f} s, "
                      f"writer {r['writer_s']:5.1f} s ({r['frames'] / r['writer_s']:.2f} frames/s), "
                      f"CPU {r['cpu_s']:5.1f} s, PSS {r['pss_mb']:5.0f} MB | {processes}", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
