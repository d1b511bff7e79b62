"""The committed demo bags match what the simulator makes today (bags/make_demo_bags.sh)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from salt_common.bag import read_messages
from salt_common.pointcloud import pointcloud2_to_array
from salt_sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "bags" / "make_demo_bags.sh"


def _demo_commands() -> list[dict[str, str]]:
    commands = []
    for line in SCRIPT.read_text().splitlines():
        if line.startswith("sim "):
            tokens = line.split()[1:]
            commands.append({tokens[i].lstrip("-"): tokens[i + 1] for i in range(0, len(tokens) - 1, 2)})
    return commands


@pytest.mark.parametrize("args", _demo_commands(), ids=lambda a: Path(a["out"]).name)
def test_demo_bag_first_frame_is_current(args):
    bag = ROOT / args["out"]
    assert bag.is_file(), f"{bag} missing: run bags/make_demo_bags.sh"
    assert bag.stat().st_size < 8_000_000
    frame = next(simulate(args["scenario"], args["lidar"], 1, seed=0, density=float(args["density"]),
                          start_frame=int(args["start-frame"])))
    expected = {s.name: s for s in frame.sensors}
    found = set()
    for topic, _, stamp, msg in read_messages(bag, [f"/lidar/{n}/points" for n in expected]):
        name = topic.split("/")[2]
        if name in found or stamp != frame.stamp_ns:
            continue
        found.add(name)
        points = pointcloud2_to_array(msg)
        assert points.tobytes() == expected[name].points.tobytes(), (
            f"{bag.name}: {name} differs from the simulator; regenerate with bags/make_demo_bags.sh")
    assert found == set(expected)
    frames = sum(1 for _ in read_messages(bag, ["/gt/pose"]))
    assert frames == int(args["frames"])
    assert re.fullmatch(r"bags/\w+\.mcap", args["out"])
    assert np.isfinite(frame.pose).all()
