"""Several nodes of a graph in one process (a container), each as it would run alone.

    python -m salt_bringup.container salt_ground.ground_split_node:GroundSplitNode \
        salt_ground.ground_cluster_node:GroundClusterNode --ros-args --params-file RUN/params.yaml

`salt label --group ground_split,ground_cluster,superframe` starts one; the nodes keep their names,
parameters, topics and end-of-stream handling. Messages between them still go through the RMW (rclpy
has no intra-process hand-over); what a container saves is the per-process cost: one interpreter's
imports and start-up instead of several, and fewer processes sharing the cores.
"""

from __future__ import annotations

import importlib
import sys

from salt_common.ros_stage import run_nodes


def load(target: str) -> type:
    """'package.module:ClassName' -> the class."""
    module, _, name = target.partition(":")
    if not module or not name:
        raise ValueError(f"{target!r}: expected 'module:NodeClass'")
    return getattr(importlib.import_module(module), name)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    targets, ros_args = argv[1:split], argv[split:]
    if not targets:
        print("usage: python -m salt_bringup.container module:NodeClass [...] --ros-args ...", file=sys.stderr)
        return 2
    try:
        factories = [load(target) for target in targets]
    except (ImportError, AttributeError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr, flush=True)
        return 2
    return run_nodes(factories, [argv[0], *ros_args])


if __name__ == "__main__":
    sys.exit(main())
