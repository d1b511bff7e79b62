"""``salt ui RUN_DIR``: serve the refinement page of a labelled run on this machine."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .classes import ClassFileError, load_classes, semantic_kitti_classes
from .sequence import SequenceError, inspect_sequence
from .server import STATIC_DIR, AppState, SaltUiServer


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="salt ui",
        description="Refine a SALT presegmentation in the browser: name segments by class (colouring "
                    "game), lasso edits, auto instances, save SemanticKITTI labels for LABELER.")
    parser.add_argument("run_dir", type=Path,
                        help="output folder of `salt label` or a SemanticKITTI sequence folder "
                             "(velodyne/, poses.txt, presegments/ or labels/)")
    parser.add_argument("--port", type=int, default=0, help="TCP port (default: a free one, printed)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1: this machine only)")
    parser.add_argument("--classes", type=Path, default=None,
                        help="label classes: semantic-kitti-style YAML or JSON list of "
                             "{id, name, color, instanceable} (default: SemanticKITTI's)")
    parser.add_argument("--voxel", type=float, default=0.15,
                        help="display voxel size in metres for the accumulated cloud (default 0.15)")
    parser.add_argument("--min-instance-points", type=int, default=30,
                        help="Auto Instance gives no instance to segments with fewer points (default 30)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not 0 <= args.port <= 65535:
        print("salt ui: --port must be 0..65535", file=sys.stderr)
        return 2
    if args.voxel <= 0 or args.min_instance_points < 1:
        print("salt ui: --voxel must be > 0 and --min-instance-points >= 1", file=sys.stderr)
        return 2
    try:
        layout = inspect_sequence(args.run_dir)
        classes = load_classes(args.classes) if args.classes else semantic_kitti_classes()
    except (SequenceError, ClassFileError, OSError) as err:
        print(f"salt ui: {err}", file=sys.stderr)
        return 2
    state = AppState(layout, classes, args.voxel, args.min_instance_points)
    try:
        server = SaltUiServer((args.host, args.port), state)
    except OSError as err:
        print(f"salt ui: cannot listen on {args.host}:{args.port}: {err}", file=sys.stderr)
        return 2
    if not (STATIC_DIR / "index.html").is_file():
        print("salt ui: warning: the front-end is not built; run src/salt_ui/build.sh", file=sys.stderr)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"salt ui: warning: listening on {args.host}, reachable from other machines", file=sys.stderr)
    print(f"salt ui: {layout.directory} ({len(layout.names)} frames, {layout.num_points} points, "
          f"presegments from {layout.presegment_source}/)", flush=True)
    print(f"salt ui: open {server.url}", flush=True)
    state.start_loading()
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    if state.model is not None and state.model.status()["dirty"]:
        print("salt ui: stopped with unsaved edits", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
