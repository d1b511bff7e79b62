"""The live soak (issue 17 item 4): `salt live --profile live` fed by a separate 10 Hz publisher process.

A bag is played as a robot would publish it (`python -m salt_bringup.robot_replay`, the recorded CDR
bytes at the recorded rate, looped with shifted stamps for longer soaks); `salt live --profile live`
labels what arrives until the publisher has heard the labels of every cloud back (or gave up), then
Ctrl-C. Printed: frames sent (a cloud of each LiDAR), frames labelled, labels heard back on /salt/labels, frames dropped
(sent - labelled), latency p50 / p95 / max (run.json), and the RSS of the `salt` process tree at each
tenth of the run (flat, or growing with a backlog when the machine cannot keep up). A 1,000-frame soak of
the dense drive writes ~8 GB of run folder: mind the disk.

    .venv/bin/python benchmarks/bench_live_soak.py --scenario urban --lidar hdl64 --frames 100 --loops 10
    .venv/bin/python benchmarks/bench_live_soak.py --scenario indoor --lidar vlp16 --frames 100 --loops 10
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

SALT = [sys.executable, "-m", "salt_bringup.cli"]


def tree_rss_mb(process: psutil.Process) -> float:
    total = 0
    for p in [process, *process.children(recursive=True)]:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            continue
    return total / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bag", type=Path, help="bag to publish (default: simulated from --scenario / --lidar)")
    parser.add_argument("--scenario", default="urban")
    parser.add_argument("--lidar", default="hdl64")
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--loops", type=int, default=10, help="times the bag is played (frames x loops in all)")
    parser.add_argument("--ground-process", action="store_true", help="live.ground_process: true (the ground "
                        "split and ids in a process of their own)")
    parser.add_argument("--indoor", action="store_true", help="the indoor ground split (floor and ceiling; implied by "
                        "--scenario indoor)")
    parser.add_argument("--work", type=Path)
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="salt-soak-"))
    work.mkdir(parents=True, exist_ok=True)
    bag = args.bag or work / f"{args.scenario}_{args.lidar}_{args.frames}_s{args.seed}.mcap"
    if not bag.exists():
        subprocess.run([*SALT, "sim", "--scenario", args.scenario, "--lidar", args.lidar, "--frames", str(args.frames),
                        "--seed", str(args.seed), "--out", str(bag)], check=True, capture_output=True)
    from salt_bringup.bag_index import summarise_bag
    from salt_bringup.domain import DomainLease

    summary = summarise_bag(bag)
    imu = [t for t, kind in summary.topics.items() if kind == "sensor_msgs/msg/Imu"]
    lease = DomainLease()
    lease.release()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(lease.domain_id))
    params = work / "live.yaml"
    indoor = "    indoor: true\n" if args.indoor or args.scenario == "indoor" else ""
    # the robot's mounts too, as a robot publishes them (without them salt live merges the clouds unmoved)
    static = [t for t, kind in summary.topics.items() if kind == "tf2_msgs/msg/TFMessage" and t == "/tf_static"]
    params.write_text("odometry:\n  ros__parameters:\n    lidar_topics: [" + ", ".join(summary.lidar_topics) + "]\n"
                      + (f"    imu_topic: {imu[0]}\n" if imu else "") + "    sensor_reliability: reliable\n"
                      + (f"ground_split:\n  ros__parameters:\n{indoor}" if indoor else "")
                      + ("live:\n  ros__parameters:\n    ground_process: true\n" if args.ground_process else ""))
    out = work / "run"
    salt_log, robot_log = work / "salt.stderr", work / "robot.stdout"
    with open(salt_log, "w") as handle:
        salt = subprocess.Popen([*SALT, "live", "--profile", "live", "--out", str(out), "--force", "--params",
                                 str(params)], stderr=handle, stdout=subprocess.DEVNULL, env=env)
    rss: list[tuple[float, float]] = []
    stop = threading.Event()

    def sample() -> None:
        process = psutil.Process(salt.pid)
        while not stop.is_set():
            rss.append((time.monotonic(), tree_rss_mb(process)))
            stop.wait(1.0)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    started = time.monotonic()
    with open(robot_log, "w") as handle:
        robot = subprocess.run([sys.executable, "-m", "salt_bringup.robot_replay", str(bag), "--topics",
                                *summary.lidar_topics, *imu, *static, "--loops", str(args.loops), "--wait-s",
                                "1800"],
                               env=env, stdout=handle, stderr=subprocess.STDOUT)
    salt.send_signal(signal.SIGINT)
    code = salt.wait(timeout=1800)
    stop.set()
    sampler.join()
    said = robot_log.read_text()
    sent = int(said.split("sent ")[1].split()[0]) if "sent " in said else 0
    heard = said.split("heard ")[1].split()[:2] if "heard " in said else ["?", "?"]
    run = json.loads((out / "run.json").read_text())
    latency = run.get("latency_ms") or {}
    tenths = [rss[min(len(rss) - 1, round(i * (len(rss) - 1) / 10))][1] for i in range(11)] if rss else []
    print(f"{bag.name}: salt exit {code}, publisher exit {robot.returncode}, {time.monotonic() - started:.0f} s")
    print(f"frames sent {sent}, frames labelled {run['frames_out']}, labels heard back {heard[0]} (labelled clouds "
          f"{heard[1]}), frames dropped {sent - run['frames_out']}")
    print(f"latency p50 {latency.get('p50')} ms, p95 {latency.get('p95')} ms, max {latency.get('max')} ms; "
          f"heavy windows {run.get('heavy_windows')}, landed {run.get('heavy_applied')}")
    print("RSS of salt's process tree at each tenth of the run, MB: " + " ".join(f"{v:.0f}" for v in tenths))
    print(f"run folder {out}")


if __name__ == "__main__":
    main()
