"""``salt report RUN_DIR [--gt GT] [--out RUN_DIR/report.html]``: a self-contained HTML page.

Tables of the zero-shot evaluation (:mod:`salt_eval.metrics`), bird's-eye views of the
prediction (segment colours, and the same segments coloured by their semantic-oracle class)
against the ground truth (class colours) for a few frames and for the accumulated sequence,
per-class PQ/IoU bars, and every PNG found under ``RUN_DIR/pictures/`` (other stages drop
pseudo-images and screenshots there). Images are embedded as base64 PNG; the page loads
nothing from the network.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from salt_common.bag import list_topics
from salt_eval.classes import ClassMap, get_class_map
from salt_eval.cli import add_protocol_arguments, evaluate_run
from salt_eval.io import EvalInputError, SequenceData, is_bag, load_run
from salt_eval.panoptic import panoptic_counts
from salt_eval.pictures import (
    bev_bounds,
    ceiling_height,
    class_bars,
    class_colour_table,
    class_legend,
    frame_chart,
    grid,
    png_base64,
    render_bev,
    segment_colours,
)
from salt_eval.result import CLASS_COLUMNS, CLASS_HEADERS, SUMMARY_COLUMNS, effort_cells
from salt_eval.semantic import oracle_point_classes

MAX_ACCUMULATED_POINTS = 1_500_000
MAX_RUN_PICTURES = 80
PANEL = 520

STYLE = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0; background: #f4f5f7;
       color: #222; }
main { max-width: 1640px; margin: 0 auto; padding: 24px 32px 48px; }
h1 { font-size: 26px; margin: 0 0 4px; } h2 { font-size: 20px; margin: 32px 0 10px; border-bottom: 1px solid #ddd;
  padding-bottom: 4px; } h3 { font-size: 15px; margin: 18px 0 6px; color: #444; }
.meta { color: #666; font-size: 13px; margin-bottom: 12px; }
table { border-collapse: collapse; background: #fff; font-size: 13px; box-shadow: 0 1px 2px rgba(0,0,0,.08); }
th, td { padding: 5px 10px; border-bottom: 1px solid #eee; text-align: right; }
th { background: #2d3340; color: #fff; font-weight: 600; }
td.name, th.name { text-align: left; }
table.summary td { font-size: 18px; font-weight: 600; padding: 8px 14px; }
tr:hover td { background: #f0f4ff; }
.swatch { display: inline-block; width: 11px; height: 11px; border-radius: 2px; margin-right: 6px;
          vertical-align: middle; border: 1px solid #999; }
.notes { font-size: 13px; color: #444; background: #fff; padding: 10px 16px; border-left: 3px solid #6b8cff; }
.warn { font-size: 13px; color: #7a4b00; background: #fff6e0; padding: 8px 16px; border-left: 3px solid #f0a500; }
figure { margin: 12px 0 22px; background: #fff; padding: 10px; display: inline-block;
         box-shadow: 0 1px 2px rgba(0,0,0,.08); max-width: 100%; box-sizing: border-box; }
figure img { max-width: 100%; height: auto; display: block; }
figcaption { font-size: 13px; color: #555; margin-top: 6px; }
.gallery { display: flex; flex-wrap: wrap; gap: 12px; } .gallery figure { margin: 0; max-width: 520px; }
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="salt report", description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="output folder of `salt label` (RUN_DIR)")
    parser.add_argument("--gt", type=Path, default=None,
                        help="ground truth (bag or SemanticKITTI sequence); default: the one recorded in "
                             "RUN_DIR/eval.json, else a report of the prediction only")
    parser.add_argument("--out", type=Path, default=None, help="HTML file (default RUN_DIR/report.html)")
    parser.add_argument("--frames", type=int, default=3, help="single frames to show (default %(default)s)")
    add_protocol_arguments(parser)
    return parser


def _recorded_ground_truth(run_dir: Path) -> tuple[dict[str, Any] | None, Path | None]:
    """(eval.json of the run or None, ground truth to use or None).

    The ground truth is the one eval.json names, else the input bag named in run.json
    (keys ``bag``, ``input_bag`` or ``input``) when that bag has ``/gt/*/labels`` topics.
    """
    result = None
    path = run_dir / "eval.json"
    if path.is_file():
        result = json.loads(path.read_text())
        gt = result.get("info", {}).get("ground_truth")
        if gt and Path(gt).exists():
            return result, Path(gt)
    run_json = run_dir / "run.json"
    if run_json.is_file():
        info = json.loads(run_json.read_text())
        for key in ("bag", "input_bag", "input"):
            candidate = info.get(key) if isinstance(info, dict) else None
            if isinstance(candidate, str) and Path(candidate).exists() and is_bag(candidate):
                topics = list_topics(candidate)
                if any(t.startswith("/gt/") and t.endswith("/labels") for t in topics):
                    return result, Path(candidate)
    return result, None


def _fmt(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.1f}"
    if isinstance(value, int):
        return f"{value:,}"
    return html.escape(str(value))


def _swatch(class_map: ClassMap, index: int) -> str:
    b, g, r = (int(v) for v in class_colour_table(class_map)[index])
    return f'<span class="swatch" style="background:rgb({r},{g},{b})"></span>'


def tables_html(result: dict[str, Any], class_map: ClassMap) -> str:
    """Summary table, per-class table, notes and warnings."""
    summary = result["summary"]
    cells = [(name, summary.get(name)) for name in SUMMARY_COLUMNS] + effort_cells(result)
    parts = ['<table class="summary"><tr>' + "".join(f"<th>{html.escape(name)}</th>" for name, _ in cells)
             + "</tr><tr>" + "".join(f"<td>{_fmt(value)}</td>" for _, value in cells) + "</tr></table>"]
    if len(cells) > len(SUMMARY_COLUMNS):
        parts.append("<p class='meta'>Annotator effort: clicks = segment ids to name (&ge; "
                     f"{_fmt(result['info'].get('click_min_points'))} points); to fix % = evaluated points whose "
                     "segment's oracle class is not theirs (in ground / in objects / unlabelled: where they are, "
                     "% of all evaluated points); split = ground-truth thing instances spread over several "
                     "predicted ids (split % of the ground-truth thing instances).</p>")
    parts.append("<h3>Per class</h3><table><tr><th class='name'>class</th><th class='name'>type</th>"
                 + "".join(f"<th>{html.escape(CLASS_HEADERS.get(name, name))}</th>" for name in CLASS_COLUMNS)
                 + "</tr>")
    for row in result["per_class"]:
        kind = ("thing" if row["thing"] else "stuff") + ("" if row["present_in_gt"] else " (not in GT)")
        index = row["index"] if row["index"] < class_map.n_classes else 0
        parts.append(f"<tr><td class='name'>{_swatch(class_map, index)}{html.escape(row['class'])}</td>"
                     f"<td class='name'>{kind}</td>"
                     + "".join(f"<td>{_fmt(row.get(name))}</td>" for name in CLASS_COLUMNS) + "</tr>")
    parts.append("</table>")
    info = result["info"]
    parts.append("<h3>Protocol</h3><div class='notes'>" + "<br>".join(html.escape(n) for n in result.get("notes", []))
                 + f"<br>Frames {info['frames']:,}; points {info['points']:,} (evaluated {info['evaluated_points']:,},"
                 f" class 0 ignored {info['ignored_points']:,}); predicted segments {info['pred_segments']:,};"
                 f" ground-truth thing tracks {info['gt_thing_tracks']:,};"
                 f" class map '{html.escape(info['class_map'])}'."
                 "</div>")
    if result.get("warnings"):
        parts.append("<div class='warn'>" + "<br>".join(html.escape(w) for w in result["warnings"]) + "</div>")
    return "\n".join(parts)


def _figure(image: np.ndarray, caption: str) -> str:
    return (f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{png_base64(image)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


STATUS_COLOURS = np.array([(60, 60, 230), (90, 200, 90), (70, 70, 70)], dtype=np.uint8)  # wrong, matched, ignored


@dataclass
class Details:
    """Per-point oracle class and match status, and PQ / unlabelled share per frame."""

    oracle: np.ndarray
    status: np.ndarray
    frame_pq: np.ndarray
    frame_unlabelled: np.ndarray


def compute_details(data: SequenceData, class_map: ClassMap, min_points: int) -> Details:
    """What the pictures need beyond eval.json (same protocol as :func:`evaluate_sequence`)."""
    gt_class = class_map.map_raw(data.gt_label & 0xFFFF).astype(np.int64)
    oracle = oracle_point_classes(data.pred_segment, gt_class, class_map.n_classes)
    counts = panoptic_counts(data.frame, gt_class, (data.gt_label >> 16).astype(np.int64), oracle,
                             data.pred_segment, class_map.is_thing, min_points=min_points, details=True)
    assert counts.per_frame is not None and counts.point_status is not None
    per = counts.per_frame
    denominator = per["tp"] + 0.5 * per["fp"] + 0.5 * per["fn"]
    with np.errstate(invalid="ignore", divide="ignore"):
        pq = np.where(denominator > 0, per["iou_sum"] / np.where(denominator > 0, denominator, 1), np.nan)
        pq[:, 0] = np.nan
        frame_pq = 100.0 * np.nanmean(np.where(np.isfinite(pq), pq, np.nan), axis=1)
    evaluated = gt_class > 0
    n_frames = data.n_frames
    totals = np.bincount(data.frame[evaluated], minlength=n_frames)
    unlabelled = np.bincount(data.frame[evaluated & (data.pred_segment == 0)], minlength=n_frames)
    frame_unlabelled = 100.0 * unlabelled / np.maximum(totals, 1)
    return Details(oracle, counts.point_status, frame_pq, frame_unlabelled)


def bev_figures(data: SequenceData, class_map: ClassMap, n_frames: int, details: Details | None) -> list[str]:
    """Bird's-eye figures: chosen single frames, then the accumulated sequence."""
    if data.xyz is None or not np.isfinite(data.xyz).any():
        return ["<p>No point coordinates available for bird's-eye views.</p>"]
    gt_class = class_map.map_raw(data.gt_label & 0xFFFF)
    table = class_colour_table(class_map)
    pred_colours = segment_colours(data.pred_segment)
    present = [int(c) for c in np.flatnonzero(np.bincount(gt_class, minlength=class_map.n_classes)) if c > 0]

    def panels(sel: slice | np.ndarray, bounds: tuple[float, float, float], radius: int, what: str,
               marks: Callable[[np.ndarray], None], base_z: float) -> np.ndarray:
        xyz = data.xyz[sel]
        cap = ceiling_height(xyz[:, 2], base_z)
        if cap is not None:
            what += f", cut at {cap - base_z:.1f} m"

        def view(colours: np.ndarray, title: str) -> np.ndarray:
            return render_bev(xyz, colours, bounds, PANEL, title, radius, z_max=cap)

        images = [view(pred_colours[sel], f"prediction: segments ({what})")]
        if details is not None:
            images.append(view(table[details.oracle[sel]], "prediction: oracle classes"))
            images.append(view(table[gt_class[sel]], "ground truth: classes"))
            images.append(view(STATUS_COLOURS[np.where(details.status[sel] < 0, 2, details.status[sel])],
                               "matched (green) / not (red)"))
        for image in images:
            marks(image)
        if len(images) == 1:
            return images[0]
        return grid(images, columns=2)

    figures = []
    chosen = sorted({int(i + 0.5) for i in np.linspace(0, data.n_frames - 1, max(min(n_frames, data.n_frames), 1))})
    for index in chosen:
        sel = data.frame_slice(index)
        origin = data.origins[index] if data.origins is not None else None
        bounds = bev_bounds(data.xyz[sel], origin, max_half_extent=45.0, percentile=97.0)
        base_z = float(origin[2]) if origin is not None else float(np.nanmedian(data.xyz[sel, 2]))

        def sensor(image: np.ndarray, origin: np.ndarray | None = origin,
                   bounds: tuple[float, float, float] = bounds) -> None:
            if origin is not None:
                u, v = _pixel(origin[None, :2], bounds)[0]
                cv2.drawMarker(image, (int(u), int(v)), (255, 255, 255), cv2.MARKER_CROSS, 14, 2, cv2.LINE_AA)

        image = panels(sel, bounds, 2, f"frame {data.frame_names[index]}", sensor, base_z)
        figures.append(_figure(image, f"Frame {data.frame_names[index]}: {int(sel.stop - sel.start):,} points, "
                                      f"{2 * bounds[2]:.0f} m wide view; the cross marks the sensor."))
    step = max(1, int(np.ceil(data.frame.size / MAX_ACCUMULATED_POINTS)))
    sel = np.arange(0, data.frame.size, step)
    bounds = bev_bounds(data.xyz[sel], None, max_half_extent=250.0, percentile=99.5)

    def trajectory(image: np.ndarray) -> None:
        if data.origins is not None and data.n_frames > 1:
            track = _pixel(data.origins[:, :2], bounds).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(image, [track], False, (0, 0, 0), 5, cv2.LINE_AA)
            cv2.polylines(image, [track], False, (255, 255, 255), 2, cv2.LINE_AA)

    base_z = float(np.median(data.origins[:, 2])) if data.origins is not None else float(np.nanmedian(data.xyz[sel, 2]))
    image = panels(sel, bounds, 1, "all frames", trajectory, base_z)
    sampling = "all points" if step == 1 else f"1 of every {step} points"
    figures.append(_figure(image, f"Accumulated over {data.n_frames} frames ({sampling}), trajectory in white."))
    if details is not None and present:
        figures.append(_figure(class_legend(class_map, present, image.shape[1]), "Class colours"))
    return figures


def _pixel(xy: np.ndarray, bounds: tuple[float, float, float]) -> np.ndarray:
    """Pixel (u, v) of world (x, y) in a PANEL-sized view (same mapping as render_bev)."""
    cx, cy, half = bounds
    scale = PANEL / (2 * half)
    return np.stack([(xy[:, 0] - cx + half) * scale, (cy + half - xy[:, 1]) * scale], axis=1)


def run_pictures(run_dir: Path) -> list[str]:
    """Figures for every PNG under RUN_DIR/pictures (file name as caption)."""
    folder = run_dir / "pictures"
    files = sorted(folder.rglob("*.png")) if folder.is_dir() else []
    figures = []
    for path in files[:MAX_RUN_PICTURES]:
        data = path.read_bytes()
        if cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) is None:
            continue
        caption = html.escape(str(path.relative_to(folder)))
        figures.append(f'<figure><img alt="{caption}" src="data:image/png;base64,{base64.b64encode(data).decode()}">'
                       f"<figcaption>{caption}</figcaption></figure>")
    if len(files) > MAX_RUN_PICTURES:
        figures.append(f"<p>{len(files) - MAX_RUN_PICTURES} more PNGs in {html.escape(str(folder))} not shown.</p>")
    return figures


def build_report(run_dir: Path, result: dict[str, Any] | None, data: SequenceData | None,
                 class_map: ClassMap, n_frames: int = 3, min_points: int = 50) -> str:
    """The whole HTML page as text."""
    has_gt = result is not None and data is not None and bool((data.gt_label != 0).any())
    details = compute_details(data, class_map, min_points) if has_gt and data is not None else None
    body = [f"<h1>SALT-ROS report: {html.escape(run_dir.name or str(run_dir))}</h1>",
            f"<div class='meta'>{html.escape(str(run_dir.resolve()))} · generated "
            f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}"
            + (f" · {html.escape(data.source)}" if data is not None else "") + "</div>"]
    body.append("<h2>Scores (zero-shot protocol)</h2>")
    if result is not None:
        body.append(tables_html(result, class_map))
    else:
        body.append("<p>No ground truth given and no eval.json in the run: run <code>salt eval --run RUN --gt GT"
                    "</code> or pass <code>--gt</code> for scores.</p>")
    if result is not None and result["per_class"]:
        body.append("<h2>Per-class quality</h2>")
        body.append(_figure(class_bars(result["per_class"], class_map), "PQ per class (bars, class colours) and "
                            "IoU (grey lines), percent."))
    if details is not None and data is not None and data.n_frames > 1:
        body.append("<h2>Per frame</h2>")
        body.append(_figure(frame_chart(details.frame_pq, details.frame_unlabelled),
                            "PQ of each frame (mean over the classes in that frame) and the share of its "
                            "evaluated points left unlabelled, percent."))
    body.append("<h2>Bird's-eye views</h2>")
    if data is not None:
        if has_gt:
            body.append("<p>Top left: predicted segments (one colour per segment id, grey = unlabelled). Top "
                        "right: the same segments coloured by their semantic-oracle class. Bottom left: "
                        "ground-truth classes. Bottom right: green where the point's segment is matched "
                        "(IoU &gt; 0.5) to its ground-truth segment, red where not (split, merged, wrong class "
                        "or unlabelled), grey = ignored. The cross marks the sensor. Indoors, points above the ceiling "
                        "height are left out so the room is visible.</p>")
        else:
            body.append("<p>Predicted segments (one colour per segment id, grey = unlabelled); no ground truth "
                        "to compare with. The cross marks the sensor.</p>")
        body.extend(bev_figures(data, class_map, n_frames, details))
    else:
        body.append("<p>No point data available.</p>")
    pictures = run_pictures(run_dir)
    body.append("<h2>Pictures from the run</h2>")
    body.append("<div class='gallery'>" + "\n".join(pictures) + "</div>" if pictures
                else f"<p>No PNGs under {html.escape(str(run_dir / 'pictures'))}.</p>")
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>SALT-ROS report {html.escape(run_dir.name)}</title><style>{STYLE}</style></head>"
            "<body><main>" + "\n".join(body) + "</main></body></html>\n")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    run_dir: Path = args.run
    if not run_dir.is_dir():
        print(f"salt report: {run_dir} is not a folder", file=sys.stderr)
        return 1
    class_map = get_class_map(args.classes)
    recorded, recorded_gt = _recorded_ground_truth(run_dir)
    gt = args.gt or recorded_gt
    result: dict[str, Any] | None = None
    data: SequenceData | None = None
    try:
        if gt is not None:
            result, data = evaluate_run(run_dir, gt, args.classes, args.min_points, args.pred_folder,
                                        with_points=True, missing=args.missing)
        else:
            result = recorded
            try:
                data = load_run(run_dir, with_points=True, pred_folder=args.pred_folder)
            except EvalInputError as error:
                print(f"salt report: no point data ({error})", file=sys.stderr)
    except (EvalInputError, FileNotFoundError) as error:
        print(f"salt report: {error}", file=sys.stderr)
        return 1
    page = build_report(run_dir, result, data, class_map, args.frames, args.min_points)
    out = args.out or run_dir / "report.html"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(page)
    tmp.replace(out)
    print(f"wrote {out} ({len(page) / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
