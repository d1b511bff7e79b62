"""Typed options of `salt label` / `salt live` (what the command line says), and the run's summary line."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, fields
from pathlib import Path

__all__ = ["RunOptions", "print_summary"]


@dataclass(frozen=True)
class RunOptions:
    """One run's options; `salt live` leaves the replay fields at their defaults."""

    out: Path
    bag: Path | None = None
    params: Path | None = None
    graph: str = "salt"
    single_process: bool = False
    group: list[str] | None = None
    no_fork: bool = False
    domain_id: int | None = None
    remote: list[str] | None = None
    static_peers: str | None = None
    stall_timeout: float = 600.0
    force: bool = False
    rate: float | None = None
    no_lockstep: bool = False
    lidar_topics: list[str] | None = None
    indoor: bool = False
    composed: bool = False
    profile: str = "batch"  # "live": salt_bringup.live_profile
    cameras: str = "auto"  # none | auto | image topics, comma-separated (salt_bringup.camera_topics)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> RunOptions:
        given = vars(args)
        return cls(**{f.name: given[f.name] for f in fields(cls) if f.name in given})


def print_summary(run_dir: Path) -> None:
    summary_path = run_dir / "run.json"
    if not summary_path.exists():
        return
    summary = json.loads(summary_path.read_text())
    names = [s["sequence"] for s in summary.get("semantic_kitti_sequences") or []] or ["00"]  # > 1: > 65,535 ids
    sequences = names[0] if len(names) == 1 else f"{names[0]}..{names[-1]}, {len(names)} LABELER sequences"
    print(f"frames in {summary['frames_in']}, labels out {summary['frames_out']}; outputs in {run_dir}"
          f" (labels.mcap, semantic_kitti/sequences/{sequences}, run.json)", file=sys.stderr)
    if summary["problems"]:
        print(f"{len(summary['problems'])} problems reported in run.json, first: {summary['problems'][0]}",
              file=sys.stderr)
