"""What starting the graph costs: `salt label BAG` with the node processes forked from the fork server
(the default) and with `--no-fork` (an interpreter per process), alternated, side by side. Prints per
run the whole command's time, the writer's lifetime (`run.json` wall_s), the CPU of every process
of the run (psutil, user + system, sampled every 0.2 s) and the summed PSS. BENCHMARKS.md, session 6.

    .venv/bin/python benchmarks/bench_startup.py bags/urban64.mcap --rounds 2
    .venv/bin/python benchmarks/bench_startup.py /tmp/bq/urban_4_s11.mcap --rounds 3   # start-up almost alone
"""

from __future__ import annotations

import argparse
import collections
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

SALT = [sys.executable, "-m", "salt_bringup.cli"]


def process_name(process: psutil.Process) -> str:
    command = process.cmdline()
    module = next((a for a in command[1:] if a.startswith("salt_") and "." in a and ":" not in a), "salt")
    return module.rsplit(".", 1)[-1]


def run_once(bag: Path, out: Path, extra: list[str]) -> dict:
    shutil.rmtree(out, ignore_errors=True)
    started = time.monotonic()
    process = subprocess.Popen([*SALT, "label", str(bag), "--out", str(out), *extra],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    root = psutil.Process(process.pid)
    cpu: dict[int, tuple[str, float]] = {}
    peak_pss = 0
    while process.poll() is None:
        try:
            members = [root, *root.children(recursive=True)]
        except psutil.Error:
            break
        pss = 0
        for member in members:
            try:
                times = member.cpu_times()
                name = cpu[member.pid][0] if member.pid in cpu else process_name(member)
                cpu[member.pid] = (name, times.user + times.system)
                pss += member.memory_full_info().pss
            except psutil.Error:
                continue
        peak_pss = max(peak_pss, pss)
        time.sleep(0.2)
    command_s = time.monotonic() - started
    if process.returncode != 0:
        raise RuntimeError(f"salt label {bag} {extra} exited {process.returncode}; logs in {out}/logs")
    run = json.loads((out / "run.json").read_text())
    per_process = collections.Counter()
    for name, seconds in cpu.values():
        per_process[name] += seconds
    return {"command_s": command_s, "writer_s": run["wall_s"], "frames": run["frames_out"],
            "cpu_s": sum(per_process.values()), "per_process": per_process, "pss_mb": peak_pss / 2**20}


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
