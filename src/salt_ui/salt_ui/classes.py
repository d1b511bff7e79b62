"""Label classes (name, colour, instanceable) and the presegment palette that avoids their colours."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

MAX_CLASS_ID = 0xFFFF
# Colour the page uses for class 0 ("unlabeled", black in SemanticKITTI) so it stays visible on the
# dark background; the segment palette keeps away from it as well.
UNLABELED_DISPLAY_RGB = (96, 96, 96)
# Colour of points that belong to no presegment (id 0).
NO_SEGMENT_RGB = (150, 150, 150)


@dataclass(frozen=True)
class LabelClass:
    id: int
    name: str
    color: tuple[int, int, int]  # RGB 0..255
    instanceable: bool = False
    user: bool = False

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["color"] = list(self.color)
        return data


class ClassFileError(ValueError):
    pass


# semantic-kitti-api config/semantic-kitti.yaml: labels and color_map (the file stores BGR; RGB here).
_SEMANTIC_KITTI: list[tuple[int, str, tuple[int, int, int], bool]] = [
    (0, "unlabeled", (0, 0, 0), False),
    (1, "outlier", (255, 0, 0), False),
    (10, "car", (100, 150, 245), True),
    (11, "bicycle", (100, 230, 245), True),
    (13, "bus", (100, 80, 250), True),
    (15, "motorcycle", (30, 60, 150), True),
    (16, "on-rails", (0, 0, 255), True),
    (18, "truck", (80, 30, 180), True),
    (20, "other-vehicle", (0, 0, 255), True),
    (30, "person", (255, 30, 30), True),
    (31, "bicyclist", (255, 40, 200), True),
    (32, "motorcyclist", (150, 30, 90), True),
    (40, "road", (255, 0, 255), False),
    (44, "parking", (255, 150, 255), False),
    (48, "sidewalk", (75, 0, 75), False),
    (49, "other-ground", (175, 0, 75), False),
    (50, "building", (255, 200, 0), False),
    (51, "fence", (255, 120, 50), False),
    (52, "other-structure", (255, 150, 0), False),
    (60, "lane-marking", (150, 255, 170), False),
    (70, "vegetation", (0, 175, 0), False),
    (71, "trunk", (135, 60, 0), False),
    (72, "terrain", (150, 240, 80), False),
    (80, "pole", (255, 240, 150), False),
    (81, "traffic-sign", (255, 0, 0), False),
    (99, "other-object", (50, 255, 255), False),
    (252, "moving-car", (100, 150, 245), True),
    (253, "moving-bicyclist", (255, 40, 200), True),
    (254, "moving-person", (255, 30, 30), True),
    (255, "moving-motorcyclist", (150, 30, 90), True),
    (256, "moving-on-rails", (0, 0, 255), True),
    (257, "moving-bus", (100, 80, 250), True),
    (258, "moving-truck", (80, 30, 180), True),
    (259, "moving-other-vehicle", (0, 0, 255), True),
]


def semantic_kitti_classes() -> list[LabelClass]:
    return [LabelClass(i, n, c, inst) for i, n, c, inst in _SEMANTIC_KITTI]


def _color(value: Any, where: str) -> tuple[int, int, int]:
    if isinstance(value, str):
        text = value.lstrip("#")
        if len(text) != 6:
            raise ClassFileError(f"{where}: colour {value!r} is not #rrggbb")
        try:
            return (int(text[0:2], 16), int(text[2:4], 16), int(text[4:6], 16))
        except ValueError as err:
            raise ClassFileError(f"{where}: colour {value!r} is not #rrggbb") from err
    if (isinstance(value, (list, tuple)) and len(value) == 3
            and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in value)):
        return (int(value[0]), int(value[1]), int(value[2]))
    raise ClassFileError(f"{where}: colour must be [r, g, b] with 0..255 or '#rrggbb', got {value!r}")


def _class_id(value: Any, where: str) -> int:
    try:
        class_id = int(value)
    except (TypeError, ValueError) as err:
        raise ClassFileError(f"{where}: class id {value!r} is not an integer") from err
    if not 0 <= class_id <= MAX_CLASS_ID:
        raise ClassFileError(f"{where}: class id {class_id} is outside 0..{MAX_CLASS_ID}")
    return class_id


def class_from_json(entry: Any, where: str, *, user: bool = False) -> LabelClass:
    if not isinstance(entry, dict):
        raise ClassFileError(f"{where}: a class must be an object with id, name, color")
    missing = {"id", "name", "color"} - entry.keys()
    if missing:
        raise ClassFileError(f"{where}: missing {', '.join(sorted(missing))}")
    name = entry["name"]
    if not isinstance(name, str) or not name.strip() or len(name) > 64:
        raise ClassFileError(f"{where}: name must be a non-empty string of at most 64 characters")
    instanceable = entry.get("instanceable", False)
    if not isinstance(instanceable, bool):
        raise ClassFileError(f"{where}: instanceable must be true or false")
    return LabelClass(_class_id(entry["id"], where), name.strip(), _color(entry["color"], where),
                      instanceable, bool(entry.get("user", user)))


def load_classes(path: str | Path) -> list[LabelClass]:
    """Classes from a JSON list/``{"classes": [...]}`` or a semantic-kitti-style YAML.

    The YAML form reads ``labels`` (id -> name) and ``color_map`` (id -> BGR, as the
    semantic-kitti-api file stores it); an optional ``instanceable`` list of ids marks things.
    Without it the SemanticKITTI thing classes (ids 10..32 and 252..259) are instanceable.
    """
    path = Path(path)
    text = path.read_text()
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ClassFileError(f"{path}: not valid JSON ({err})") from err
        entries = data.get("classes") if isinstance(data, dict) else data
        if not isinstance(entries, list):
            raise ClassFileError(f"{path}: expected a list of classes or {{'classes': [...]}}")
        classes = [class_from_json(e, f"{path} class #{k}") for k, e in enumerate(entries)]
    else:
        import yaml  # only needed for YAML class files

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ClassFileError(f"{path}: not valid YAML ({err})") from err
        if not isinstance(data, dict) or not isinstance(data.get("labels"), dict):
            raise ClassFileError(f"{path}: expected 'labels' (id: name) and 'color_map' (id: [b, g, r])")
        colors = data.get("color_map") or {}
        things = data.get("instanceable")
        classes = []
        for raw_id, name in data["labels"].items():
            class_id = _class_id(raw_id, f"{path} labels")
            bgr = colors.get(raw_id, colors.get(class_id))
            if bgr is None:
                raise ClassFileError(f"{path}: class {class_id} has no color_map entry")
            b, g, r = _color(list(bgr), f"{path} color_map {class_id}")
            inst = class_id in things if isinstance(things, list) else (10 <= class_id < 40 or 252 <= class_id <= 259)
            classes.append(LabelClass(class_id, str(name), (r, g, b), inst))
    ids = [c.id for c in classes]
    if len(set(ids)) != len(ids):
        raise ClassFileError(f"{path}: class ids repeat")
    if 0 not in ids:
        classes.insert(0, LabelClass(0, "unlabeled", (0, 0, 0), False))
    return classes


def display_color(label_class: LabelClass) -> tuple[int, int, int]:
    return UNLABELED_DISPLAY_RGB if label_class.id == 0 else label_class.color


def segment_palette(classes: list[LabelClass], size: int = 256, min_distance: float = 70.0,
                    seed: int = 7) -> np.ndarray:
    """``size`` RGB colours, each at least ``min_distance`` (Euclidean, RGB 0..255) from every class
    colour, from the unlabelled/no-segment greys and from the background, so a presegment colour is
    never mistaken for a class. Among the allowed bright colours, farthest-point sampling spreads
    the palette so neighbouring segments rarely look alike.
    """
    avoid = np.array([display_color(c) for c in classes] + [UNLABELED_DISPLAY_RGB, NO_SEGMENT_RGB,
                                                           (0, 0, 0), (16, 20, 26)], dtype=np.float64)
    rng = np.random.default_rng(seed)
    distance = float(min_distance)
    while True:
        candidates = np.rint(rng.uniform(0, 255, size=(15000, 3)))
        # Keep bright, saturated candidates: greys read as "nothing" on the page.
        spread = candidates.max(axis=1) - candidates.min(axis=1)
        candidates = candidates[(spread > 70) & (candidates.max(axis=1) > 120)]
        gaps = np.linalg.norm(candidates[:, None, :] - avoid[None, :, :], axis=2).min(axis=1)
        allowed = candidates[gaps >= distance]
        if len(allowed) >= size:
            break
        distance *= 0.9  # a class file that covers the whole colour cube: relax, never loop forever
    chosen = np.empty(size, dtype=np.int64)
    chosen[0] = int(np.argmax(gaps[gaps >= distance]))  # the colour farthest from every class
    nearest = np.linalg.norm(allowed - allowed[chosen[0]], axis=1)
    for k in range(1, size):
        chosen[k] = int(np.argmax(nearest))
        np.minimum(nearest, np.linalg.norm(allowed - allowed[chosen[k]], axis=1), out=nearest)
    return allowed[chosen].astype(np.uint8)


def min_palette_distance(palette: np.ndarray, classes: list[LabelClass]) -> float:
    colors = np.array([display_color(c) for c in classes], dtype=np.float64)
    return float(np.linalg.norm(palette.astype(np.float64)[:, None] - colors[None], axis=2).min())
