#!/usr/bin/env bash
# Regenerates the committed demo bags. Deterministic: the same code gives byte-identical files.
#   bags/urban64.mcap   urban, HDL-64E-like, 20 frames (ego brakes to a stop)
#   bags/indoor16.mcap  indoor wheelchair (~1 m/s), VLP-16-like, 30 frames (a left turn)
#   bags/campus3.mcap   campus, VLP-32C + HAP + Mid-360 rig with extrinsics, 20 frames (stop and pull away)
#   bags/urban64_camera.mcap  urban, HDL-64E-like + the simulated front camera (320x180 rgb8, plumb_bob,
#                       /camera/front/image_raw + camera_info, extrinsic on /tf_static), 10 frames
# --density keeps each file under 5 MB (fewer azimuth columns / pattern points per frame).
# Usage: bags/make_demo_bags.sh   (from anywhere; uses .venv/bin/python unless PYTHON is set)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
export PYTHONPATH="src/salt_common:src/salt_sim${PYTHONPATH:+:$PYTHONPATH}"
sim() { "$PYTHON" -m salt_sim.cli --seed 0 --force "$@"; }

sim --scenario urban  --lidar hdl64      --frames 20 --start-frame 15 --density 0.17 --out bags/urban64.mcap
sim --scenario indoor --lidar vlp16      --frames 30 --start-frame 0  --density 0.4  --out bags/indoor16.mcap
sim --scenario campus --lidar campus_rig --frames 20 --start-frame 15 --density 0.18 --out bags/campus3.mcap
sim --scenario urban  --lidar hdl64      --frames 10 --start-frame 15 --density 0.17 --camera front --camera-size 320x180 --out bags/urban64_camera.mcap
ls -l bags/*.mcap
