"""Evaluation classes: SemanticKITTI raw ids -> dense class indices, and the thing/stuff split.

The idea follows the ``learning_map`` of the semantic-kitti-api (Behley et al., ICCV 2019,
config/semantic-kitti.yaml): several raw ids collapse onto one evaluated class, moving
variants (252-259) onto their static class, and a few ids are not evaluated (class 0).
The table below is our own; two maps are offered:

- ``semantic-kitti``: the 19 benchmark classes; other-structure (52), other-object (99) and
  outlier (1) are ignored, as in the benchmark.
- ``salt`` (default): the same 19 plus other-structure (52) and other-object (99) as stuff,
  because the simulated scenes label columns, shelves and bins with them, plus the ids
  ``salt_sim`` uses for the paper's indoor classes: ceiling (53, stuff) and table, sofa,
  chair (90-92, things: the simulator gives each piece of furniture an instance id, and
  merging them like stuff would hide whether single pieces are segmented).

Raw ids not in the table are ignored (class 0) and reported by :func:`unmapped_raw_ids`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_ClassRow = tuple[str, bool, tuple[int, ...], tuple[int, int, int]]

#: One row per dense class, in dense order: (name, is_thing, raw SemanticKITTI ids, BGR colour for
#: pictures: our own palette, close to the usual KITTI look). Index 0 ("unlabeled") is ignored. The
#: strict ``semantic-kitti`` map has the first ``_KITTI_CLASS_COUNT`` rows, ``salt`` all of them.
_CLASSES: tuple[_ClassRow, ...] = (
    ("unlabeled", False, (0, 1), (60, 60, 60)),
    ("car", True, (10, 252), (245, 150, 100)),
    ("bicycle", True, (11,), (230, 230, 100)),
    ("motorcycle", True, (15,), (150, 60, 30)),
    ("truck", True, (18, 258), (180, 30, 80)),
    ("other-vehicle", True, (13, 16, 20, 256, 257, 259), (250, 80, 100)),
    ("person", True, (30, 254), (40, 40, 255)),
    ("bicyclist", True, (31, 253), (255, 40, 200)),
    ("motorcyclist", True, (32, 255), (90, 30, 150)),
    ("road", False, (40, 60), (255, 0, 255)),
    ("parking", False, (44,), (255, 150, 255)),
    ("sidewalk", False, (48,), (75, 0, 75)),
    ("other-ground", False, (49,), (175, 0, 75)),
    ("building", False, (50,), (0, 200, 255)),
    ("fence", False, (51,), (50, 120, 255)),
    ("vegetation", False, (70,), (0, 175, 0)),
    ("trunk", False, (71,), (0, 60, 135)),
    ("terrain", False, (72,), (80, 240, 150)),
    ("pole", False, (80,), (150, 240, 255)),
    ("traffic-sign", False, (81,), (255, 255, 255)),
    # salt only: stuff the simulated scenes label columns, shelves and bins with, and the ids salt_sim
    # gives the paper's indoor classes that SemanticKITTI lacks (salt_sim/classes.py)
    ("other-structure", False, (52,), (0, 150, 255)),
    ("other-object", False, (99,), (50, 255, 255)),
    ("ceiling", False, (53,), (200, 200, 120)),
    ("table", True, (90,), (40, 110, 200)),
    ("sofa", True, (91,), (160, 80, 220)),
    ("chair", True, (92,), (80, 200, 240)),
)
_KITTI_CLASS_COUNT = 20  # "unlabeled" + the benchmark's 19 classes
#: Raw ids known to SemanticKITTI but deliberately ignored by the strict map.
_KITTI_IGNORED_RAW = (52, 99)

RAW_ID_RANGE = 1 << 16  # the semantic part of a SemanticKITTI label is 16 bits


@dataclass(frozen=True)
class ClassMap:
    """Dense evaluation classes and the lookup from raw SemanticKITTI ids.

    ``lookup[raw]`` is the dense class (0 = ignored); ``known[raw]`` tells whether ``raw``
    is in the table at all (unknown ids are ignored too, but reported).
    """

    name: str
    names: tuple[str, ...]
    is_thing: np.ndarray  # bool, one per dense class
    lookup: np.ndarray  # uint8, RAW_ID_RANGE entries
    known: np.ndarray  # bool, RAW_ID_RANGE entries
    raw_ids: tuple[tuple[int, ...], ...]

    @property
    def n_classes(self) -> int:
        return len(self.names)

    def map_raw(self, raw_semantic: np.ndarray) -> np.ndarray:
        """Dense class per point (uint8) for raw semantic ids (any int dtype, < 2**16)."""
        return self.lookup[np.asarray(raw_semantic, dtype=np.int64) & (RAW_ID_RANGE - 1)]

    def unmapped_raw_ids(self, raw_semantic: np.ndarray) -> list[int]:
        """Raw ids present in ``raw_semantic`` that the table does not know."""
        counts = np.bincount(np.asarray(raw_semantic, dtype=np.int64) & (RAW_ID_RANGE - 1),
                             minlength=RAW_ID_RANGE)
        return [int(v) for v in np.flatnonzero((counts > 0) & ~self.known)]

    def index(self, name: str) -> int:
        return self.names.index(name)


def _build(name: str, table: tuple[_ClassRow, ...], ignored_known: tuple[int, ...]) -> ClassMap:
    lookup = np.zeros(RAW_ID_RANGE, dtype=np.uint8)
    known = np.zeros(RAW_ID_RANGE, dtype=bool)
    for dense, (_, _, raws, _) in enumerate(table):
        lookup[list(raws)] = dense
        known[list(raws)] = True
    known[list(ignored_known)] = True
    return ClassMap(
        name=name,
        names=tuple(entry[0] for entry in table),
        is_thing=np.array([entry[1] for entry in table], dtype=bool),
        lookup=lookup,
        known=known,
        raw_ids=tuple(entry[2] for entry in table),
    )


CLASS_MAPS: dict[str, ClassMap] = {
    "salt": _build("salt", _CLASSES, ()),
    "semantic-kitti": _build("semantic-kitti", _CLASSES[:_KITTI_CLASS_COUNT], _KITTI_IGNORED_RAW),
}
DEFAULT_CLASS_MAP = "salt"

#: BGR colour per class name, for pictures.
CLASS_COLOURS_BGR: dict[str, tuple[int, int, int]] = {name: colour for name, _, _, colour in _CLASSES}


def get_class_map(name: str = DEFAULT_CLASS_MAP) -> ClassMap:
    """One of :data:`CLASS_MAPS` by name; raises ValueError listing the choices."""
    try:
        return CLASS_MAPS[name]
    except KeyError:
        raise ValueError(f"unknown class map {name!r}; choose one of {sorted(CLASS_MAPS)}") from None
