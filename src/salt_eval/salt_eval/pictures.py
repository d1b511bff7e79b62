"""Pictures for the report, drawn with OpenCV (BGR uint8 images, no ROS, no matplotlib).

Bird's-eye views colour points by predicted segment (a stable colour per id) or by
ground-truth class (:data:`salt_eval.classes.CLASS_COLOURS_BGR`); per-class bars show PQ
and IoU. Drawing is vectorised: pixel indices are computed for all points at once and
points are written in height order, so the top surface is what one sees from above.
"""

from __future__ import annotations

import base64

import cv2
import numpy as np

from salt_eval.classes import CLASS_COLOURS_BGR, ClassMap

BACKGROUND = (24, 24, 28)
UNLABELLED = (90, 90, 90)
IGNORED = (70, 70, 70)
TEXT = (235, 235, 235)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def segment_colours(segment_ids: np.ndarray) -> np.ndarray:
    """(N, 3) BGR colours: a well-spread, stable colour per id (golden-ratio hues), 0 grey."""
    ids = np.asarray(segment_ids, dtype=np.uint64)
    uniques, inverse = np.unique(ids, return_inverse=True)
    mixed = (uniques * np.uint64(2654435761)) & np.uint64(0xFFFFFFFF)  # Knuth hash spreads neighbours
    hue = ((mixed % np.uint64(1000)).astype(np.float64) / 1000.0 * 180.0).astype(np.uint8)
    sat = (150 + (mixed >> np.uint64(10)) % np.uint64(106)).astype(np.uint8)
    val = (170 + (mixed >> np.uint64(20)) % np.uint64(86)).astype(np.uint8)
    hsv = np.stack([hue, sat, val], axis=-1).reshape(-1, 1, 3)
    lut = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR).reshape(-1, 3)
    lut[uniques == 0] = UNLABELLED
    return lut[inverse.reshape(-1)]


def class_colour_table(class_map: ClassMap) -> np.ndarray:
    """(n_classes, 3) BGR colour per dense class; class 0 is the 'ignored' grey."""
    table = np.array([CLASS_COLOURS_BGR.get(name, (200, 200, 200)) for name in class_map.names],
                     dtype=np.uint8)
    table[0] = IGNORED
    return table


def bev_bounds(xyz: np.ndarray, keep_in_view: np.ndarray | None = None, max_half_extent: float = 60.0,
               percentile: float = 99.0) -> tuple[float, float, float]:
    """(centre x, centre y, half extent) of a square view around the central ``percentile`` of
    the points (and ``keep_in_view``, e.g. the sensor), at most ``2 * max_half_extent`` wide."""
    finite = xyz[np.isfinite(xyz).all(axis=1)]
    if finite.shape[0] == 0:
        return 0.0, 0.0, 10.0
    tail = (100.0 - percentile) / 2.0
    low = np.percentile(finite[:, :2], tail, axis=0)
    high = np.percentile(finite[:, :2], 100.0 - tail, axis=0)
    if keep_in_view is not None:
        low, high = np.minimum(low, keep_in_view[:2] - 2.0), np.maximum(high, keep_in_view[:2] + 2.0)
    centre = (low + high) / 2.0
    half = float(np.clip((high - low).max() / 2.0 * 1.04, 5.0, max_half_extent))
    if keep_in_view is not None:  # a clipped view still shows the sensor
        centre = np.clip(centre, keep_in_view[:2] - 0.9 * half, keep_in_view[:2] + 0.9 * half)
    return float(centre[0]), float(centre[1]), half


def ceiling_height(z: np.ndarray, base_z: float, min_clearance: float = 2.0, bin_m: float = 0.25,
                   share: float = 0.05) -> float | None:
    """Height below a ceiling, if there is one: the lowest 0.25 m layer at least ``min_clearance``
    above ``base_z`` that holds ``share`` of all points (a roof seen from below; outdoors no
    layer is that dense). Seen from above, a ceiling would hide the whole room."""
    z = z[np.isfinite(z)]
    high = z[z > base_z + min_clearance]
    if z.size == 0 or high.size < share * z.size:
        return None
    counts = np.bincount(((high - base_z - min_clearance) / bin_m).astype(np.int64))
    dense = np.flatnonzero(counts >= share * z.size)
    return None if dense.size == 0 else float(base_z + min_clearance + dense[0] * bin_m - 0.1)


def render_bev(xyz: np.ndarray, colours: np.ndarray, bounds: tuple[float, float, float],
               size: int = 560, title: str = "", point_radius: int = 1, z_max: float | None = None) -> np.ndarray:
    """Top view (x right, y up) of ``xyz`` coloured by ``colours`` inside ``bounds``; points
    above ``z_max`` (a ceiling, see :func:`ceiling_height`) are left out."""
    image = np.full((size, size, 3), BACKGROUND, dtype=np.uint8)
    cx, cy, half = bounds
    finite = np.isfinite(xyz).all(axis=1)
    if z_max is not None:
        finite &= xyz[:, 2] <= z_max
    xyz, colours = xyz[finite], colours[finite]
    scale = size / (2.0 * half)
    u = ((xyz[:, 0] - cx + half) * scale).astype(np.int64)
    v = ((cy + half - xyz[:, 1]) * scale).astype(np.int64)
    inside = (u >= 0) & (u < size) & (v >= 0) & (v < size)
    u, v, z, colours = u[inside], v[inside], xyz[inside, 2], colours[inside]
    order = np.argsort(z, kind="stable")  # higher points drawn last
    u, v, colours = u[order], v[order], colours[order]
    for du in range(-point_radius + 1, point_radius):
        for dv in range(-point_radius + 1, point_radius):
            uu, vv = np.clip(u + du, 0, size - 1), np.clip(v + dv, 0, size - 1)
            image[vv, uu] = colours
    _scale_bar(image, scale)
    if title:
        _label(image, title, (10, 24))
    return image


def _label(image: np.ndarray, text: str, origin: tuple[int, int], scale: float = 0.55) -> None:
    (w, h), _ = cv2.getTextSize(text, FONT, scale, 1)
    x, y = origin
    cv2.rectangle(image, (x - 4, y - h - 6), (x + w + 4, y + 6), BACKGROUND, -1)
    cv2.putText(image, text, (x, y), FONT, scale, TEXT, 1, cv2.LINE_AA)


def _scale_bar(image: np.ndarray, pixels_per_metre: float) -> None:
    size = image.shape[0]
    metres = next((m for m in (1, 2, 5, 10, 20, 50, 100) if m * pixels_per_metre >= size * 0.12), 100)
    length = int(metres * pixels_per_metre)
    x0, y0 = size - length - 16, size - 18
    cv2.line(image, (x0, y0), (x0 + length, y0), TEXT, 2, cv2.LINE_AA)
    cv2.putText(image, f"{metres} m", (x0, y0 - 8), FONT, 0.45, TEXT, 1, cv2.LINE_AA)


def grid(images: list[np.ndarray], columns: int = 2, gap: int = 8) -> np.ndarray:
    """Equal-size images in rows of ``columns`` with light gaps (missing cells stay white)."""
    h, w = images[0].shape[:2]
    rows = -(-len(images) // columns)
    out = np.full((rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap, 3), 255, dtype=np.uint8)
    for i, img in enumerate(images):
        r, c = divmod(i, columns)
        out[r * (h + gap):r * (h + gap) + h, c * (w + gap):c * (w + gap) + w] = img
    return out


def frame_chart(pq: np.ndarray, unlabelled: np.ndarray, width: int = 1048, height: int = 260) -> np.ndarray:
    """Two lines over the frames, 0-100: PQ per frame (blue) and unlabelled share (orange)."""
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    left, right, top, bottom = 46, 16, 30, 30
    plot_w, plot_h = width - left - right, height - top - bottom
    n = max(len(pq), 1)
    for tick in range(0, 101, 25):
        y = top + int(plot_h * (1 - tick / 100))
        cv2.line(image, (left, y), (width - right, y), (228, 228, 228), 1)
        cv2.putText(image, str(tick), (8, y + 4), FONT, 0.4, (120, 120, 120), 1, cv2.LINE_AA)
    for k in range(0, n, max(1, n // 10)):
        x = left + int(plot_w * k / max(n - 1, 1))
        if x > width - right - 60:  # keep clear of the axis name
            break
        cv2.putText(image, str(k), (x - 6, height - 10), FONT, 0.4, (120, 120, 120), 1, cv2.LINE_AA)
    for values, colour, name, x_label in ((pq, (200, 110, 40), "PQ per frame", left),
                                          (unlabelled, (40, 140, 240), "unlabelled points %", left + 170)):
        finite = np.isfinite(values)
        xs = left + (np.arange(len(values)) * plot_w / max(n - 1, 1))
        ys = top + plot_h * (1 - np.clip(np.nan_to_num(values), 0, 100) / 100)
        points = np.stack([xs, ys], axis=1)[finite].astype(np.int32).reshape(-1, 1, 2)
        if len(points) > 1:
            cv2.polylines(image, [points], False, colour, 2, cv2.LINE_AA)
        for u, v in points.reshape(-1, 2)[:: max(1, len(points) // 60)]:
            cv2.circle(image, (int(u), int(v)), 3, colour, -1, cv2.LINE_AA)
        cv2.rectangle(image, (x_label, 10), (x_label + 14, 20), colour, -1)
        cv2.putText(image, name, (x_label + 20, 20), FONT, 0.45, (40, 40, 40), 1, cv2.LINE_AA)
    cv2.putText(image, "frame", (width - right - 44, height - 10), FONT, 0.4, (120, 120, 120), 1, cv2.LINE_AA)
    return image


def class_legend(class_map: ClassMap, class_indices: list[int], width: int) -> np.ndarray:
    """A strip of colour swatches with class names (wrapped to ``width``)."""
    table = class_colour_table(class_map)
    row_h, pad, x, y = 24, 10, 10, 0
    entries = []
    for c in class_indices:
        name = class_map.names[c]
        (w, _), _ = cv2.getTextSize(name, FONT, 0.45, 1)
        item_w = 18 + 6 + w + 18
        if x + item_w > width - pad:
            x, y = 10, y + row_h
        entries.append((x, y, c, name))
        x += item_w
    image = np.full((y + row_h + 8, width, 3), 255, dtype=np.uint8)
    for x, y, c, name in entries:
        colour = tuple(int(v) for v in table[c])
        cv2.rectangle(image, (x, y + 8), (x + 16, y + 22), colour, -1)
        cv2.putText(image, name, (x + 22, y + 20), FONT, 0.45, (40, 40, 40), 1, cv2.LINE_AA)
    return image


def class_bars(rows: list[dict], class_map: ClassMap, width: int = 760) -> np.ndarray:
    """Horizontal bars per class: PQ (filled, class colour) and IoU (thin, grey), 0-100."""
    table = class_colour_table(class_map)
    row_h, left, right, top = 30, 150, 70, 34
    height = top + row_h * max(len(rows), 1) + 30
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    plot_w = width - left - right
    for tick in range(0, 101, 20):
        x = left + int(plot_w * tick / 100)
        cv2.line(image, (x, top - 6), (x, height - 26), (225, 225, 225), 1)
        cv2.putText(image, str(tick), (x - 8, height - 8), FONT, 0.4, (120, 120, 120), 1, cv2.LINE_AA)
    cv2.putText(image, "PQ per class (bar)  /  IoU (thin line)", (left, 20), FONT, 0.5, (40, 40, 40), 1,
                cv2.LINE_AA)
    for i, row in enumerate(rows):
        y = top + i * row_h
        colour = tuple(int(v) for v in table[row["index"]])
        kind = "th" if row["thing"] else "st"
        cv2.putText(image, f"{row['class']} ({kind})", (8, y + 19), FONT, 0.45, (40, 40, 40), 1, cv2.LINE_AA)
        pq = row.get("PQ")
        pq_w = int(plot_w * (pq or 0.0) / 100)
        cv2.rectangle(image, (left, y + 4), (left + max(pq_w, 1), y + 20), colour, -1)
        cv2.rectangle(image, (left, y + 4), (left + max(pq_w, 1), y + 20), (90, 90, 90), 1)
        iou = row.get("IoU")
        if iou is not None:
            cv2.line(image, (left, y + 25), (left + int(plot_w * iou / 100), y + 25), (110, 110, 110), 2)
        text = "-" if pq is None else f"{pq:.1f}"
        cv2.putText(image, text, (left + pq_w + 6, y + 18), FONT, 0.45, (40, 40, 40), 1, cv2.LINE_AA)
    return image


def png_base64(image: np.ndarray) -> str:
    """PNG bytes of a BGR image as base64 text for a data: URI."""
    ok, buffer = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return base64.b64encode(buffer.tobytes()).decode("ascii")
