"""How much do LiDAR cues say at the ground's class borders of real scans? (issue 16, the ground half)

For each pair of touching ground classes (road / sidewalk / terrain / parking) of a real labelled scan,
every point of the first class is paired with its nearest point of the second within ``--pair-radius-m``
(in the xy plane), and the script prints the medians and quartiles of the height step and of the
intensity difference across the border, per range band, beside the spread of the same two figures
*within* the first class (pairs of it at the cross-border pairs' median distance). A border the ground regions can
find shows a step or an intensity change well beyond the within-class spread; where the two overlap,
no LiDAR-only cue separates the classes and the rest is for the camera mode (issue 20).

    .venv/bin/python benchmarks/bench_border_cues.py
    .venv/bin/python benchmarks/bench_border_cues.py --scans ../shared/data/real-labelled/kitti-scan
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real-labelled"
GROUND_CLASSES = {40: "road", 44: "parking", 48: "sidewalk", 49: "other-ground", 72: "terrain"}
BANDS_M = ((0.0, 10.0), (10.0, 20.0), (20.0, 50.0))


def _pairs(source: np.ndarray, target: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each source point's nearest target point within ``radius`` (xy): source rows, target rows, distances."""
    distance, index = cKDTree(target[:, :2]).query(source[:, :2], k=1, distance_upper_bound=radius)
    found = np.isfinite(distance)
    return np.flatnonzero(found), index[found], distance[found]


def _pairs_at(points: np.ndarray, distance_m: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs within one class at about ``distance_m`` (the cross-border pairs' median distance): the
    nearest neighbour of a class is far closer (the next return on the ring) and would hide its noise."""
    distance, index = cKDTree(points[:, :2]).query(points[:, :2], k=16, distance_upper_bound=radius)
    distance[:, 0] = np.inf  # the point itself
    pick = np.argmin(np.abs(np.where(np.isfinite(distance), distance, 1e9) - distance_m), axis=1)
    rows = np.arange(len(points))
    found = np.isfinite(distance[rows, pick])
    return rows[found], index[rows[found], pick[found]]


def _quartiles(values: np.ndarray) -> str:
    if values.size < 20:
        return "      -"
    q1, q2, q3 = np.percentile(values, [25, 50, 75])
    return f"{q2:+.3f} [{q1:+.3f}, {q3:+.3f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scans", nargs="+", type=Path, default=[REAL / "kitti-scan", REAL / "rellis3d-offroad"])
    parser.add_argument("--pair-radius-m", type=float, default=0.6)
    args = parser.parse_args()
    for scan in args.scans:
        points = np.fromfile(scan / "velodyne" / "000000.bin", np.float32).reshape(-1, 4).astype(np.float64)
        semantic = (np.fromfile(scan / "labels" / "000000.label", np.uint32) & 0xFFFF).astype(np.int64)
        keep = np.abs(points[:, :3]).sum(axis=1) > 0  # RELLIS: no-return points at the origin
        points, semantic = points[keep], semantic[keep]
        intensity_scale = max(float(np.percentile(points[:, 3], 99.5)), 1e-9)
        points[:, 3] = np.clip(points[:, 3] / intensity_scale, 0.0, 1.0)  # as the graph normalises per LiDAR
        reach = np.hypot(points[:, 0], points[:, 1])
        present = [c for c in GROUND_CLASSES if (semantic == c).sum() >= 200]
        print(f"\n{scan.name}: height step (m) and intensity difference (normalised) across class borders, "
              f"median [quartiles], pairs within {args.pair_radius_m} m")
        print(f"{'border':<22}{'range m':>9}{'pairs':>7}  {'height step':<26}{'intensity':<26}"
              f"{'within: height':<26}{'within: intensity':<26}")
        for i, first in enumerate(present):
            for second in present[i + 1:]:
                for lo, hi in BANDS_M:
                    in_band = (reach >= lo) & (reach < hi)
                    a = points[(semantic == first) & in_band]
                    b = points[(semantic == second) & in_band]
                    if len(a) < 50 or len(b) < 50:
                        continue
                    source, target, gap = _pairs(a, b, args.pair_radius_m)
                    if source.size < 20:
                        continue
                    step = b[target, 2] - a[source, 2]
                    contrast = b[target, 3] - a[source, 3]
                    own, own_target = _pairs_at(a, float(np.median(gap)), args.pair_radius_m)
                    within_step = a[own_target, 2] - a[own, 2]
                    within_contrast = a[own_target, 3] - a[own, 3]
                    name = f"{GROUND_CLASSES[first]}/{GROUND_CLASSES[second]}"
                    print(f"{name:<22}{f'{lo:.0f}-{hi:.0f}':>9}{source.size:>7}  {_quartiles(step):<26}"
                          f"{_quartiles(contrast):<26}{_quartiles(within_step):<26}{_quartiles(within_contrast):<26}")


if __name__ == "__main__":
    main()
