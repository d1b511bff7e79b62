"""Label state of a whole sequence and the edits of the UI (no I/O besides save, no HTTP).

Every original point of every frame lives in flat arrays (frames concatenated in order). The page
shows a voxel-downsampled *view* of a frame window; a view keeps, for each display point, one
representative original point and, for each original point of the window, its display point, so an
edit picked on the page is applied to the original points on the server.
"""

from __future__ import annotations

import json
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .classes import LabelClass, class_from_json, segment_palette
from .sequence import (
    SequenceData,
    SequenceError,
    remove_stale_temps,
    resolve_output_folder,
    save_label_files,
)

MAX_INSTANCE_ID = 0xFFFF
USER_CLASS_FIRST_ID = 300
USER_CLASSES_FILE = "salt_ui_classes.json"
UNDO_BUDGET_BYTES = 1 << 30
UNDO_MAX_STEPS = 200


class EditError(ValueError):
    """A request that cannot be applied (bad index, unknown class, ...): the HTTP layer answers 4xx."""


@dataclass
class View:
    start_frame: int
    end_frame: int  # inclusive
    first: int  # first original point of the window
    stop: int
    representative: np.ndarray  # (M,) int64 original point index per display point
    display_of: np.ndarray  # (stop - first,) int32 display point per original point of the window
    build_s: float
    geometry: bytes | None = None

    @property
    def size(self) -> int:
        return int(self.representative.size)


@dataclass
class Edit:
    description: str
    indices: np.ndarray  # int64 original points, unique
    before: np.ndarray  # uint32 labels
    after: np.ndarray

    @property
    def nbytes(self) -> int:
        return int(self.indices.nbytes + self.before.nbytes + self.after.nbytes)


class LabelModel:
    def __init__(self, data: SequenceData, classes: list[LabelClass], voxel_size: float = 0.15,
                 min_instance_points: int = 30) -> None:
        if voxel_size <= 0:
            raise ValueError("voxel size must be > 0")
        self.lock = threading.RLock()
        self.data = data
        self.directory = data.layout.directory
        self.names = data.layout.names
        self.offsets = data.offsets
        self.labels = data.labels
        self.presegment = data.presegment
        self.voxel_size = float(voxel_size)
        self.min_instance_points = int(min_instance_points)
        self.classes: dict[int, LabelClass] = {c.id: c for c in classes}
        self._load_user_classes()
        self._add_classes_found_in_labels()
        self.palette = segment_palette(list(self.classes.values()))
        self.version = 0
        self.saved_version = 0
        self.undo_stack: list[Edit] = []
        self.redo_stack: list[Edit] = []
        self._views: OrderedDict[tuple[int, int], View] = OrderedDict()
        started = time.perf_counter()
        # Points of one presegment id are a contiguous run of this order, so a class click is a
        # slice. Sorting releases the GIL: it runs beside the first view's voxel sort (2 cores).
        self._segment_index_ready = threading.Event()
        self.segment_order = np.zeros(0, dtype=np.int64)
        self.segment_sorted = np.zeros(0, dtype=np.uint32)
        threading.Thread(target=self._build_segment_index, name="salt-ui-segments", daemon=True).start()
        self.voxel_keys = self._voxel_keys(data.xyz, self.voxel_size)
        self.index_build_s = time.perf_counter() - started

    def _build_segment_index(self) -> None:
        try:
            order = np.argsort(self.presegment)
            self.segment_sorted = self.presegment[order]
            self.segment_order = order
        finally:
            self._segment_index_ready.set()

    # ---------------------------------------------------------------- classes
    def _load_user_classes(self) -> None:
        path = self.directory / USER_CLASSES_FILE
        if not path.is_file():
            return
        try:
            entries = json.loads(path.read_text())
            for k, entry in enumerate(entries):
                user_class = class_from_json(entry, f"{path} #{k}", user=True)
                self.classes.setdefault(user_class.id, user_class)
        except (ValueError, TypeError) as err:
            raise SequenceError(f"{path}: {err}") from err

    def _add_classes_found_in_labels(self) -> None:
        present = np.flatnonzero(np.bincount(self.labels & 0xFFFF, minlength=1))
        for class_id in present.tolist():
            if class_id not in self.classes:
                rng = np.random.default_rng(class_id)
                color = tuple(int(v) for v in rng.integers(40, 256, 3))
                self.classes[class_id] = LabelClass(class_id, f"class-{class_id}", color, False)  # type: ignore[arg-type]

    def instanceable_table(self) -> np.ndarray:
        table = np.zeros(0x10000, dtype=bool)
        for label_class in self.classes.values():
            table[label_class.id] = label_class.instanceable
        return table

    def class_table(self, class_ids: list[int]) -> np.ndarray:
        table = np.zeros(0x10000, dtype=bool)
        table[np.asarray(class_ids, dtype=np.int64)] = True
        return table

    def check_class(self, class_id: object) -> int:
        if not isinstance(class_id, int) or isinstance(class_id, bool) or class_id not in self.classes:
            raise EditError(f"unknown class {class_id!r}")
        return class_id

    def add_user_class(self, entry: dict) -> LabelClass:
        with self.lock:
            entry = dict(entry)
            if "id" not in entry:
                used = set(self.classes)
                entry["id"] = next(i for i in range(USER_CLASS_FIRST_ID, 0x10000) if i not in used)
            try:
                new_class = class_from_json(entry, "class", user=True)
            except ValueError as err:
                raise EditError(str(err)) from err
            if new_class.id in self.classes:
                raise EditError(f"class id {new_class.id} is taken by {self.classes[new_class.id].name!r}")
            if any(c.name == new_class.name for c in self.classes.values()):
                raise EditError(f"a class named {new_class.name!r} exists")
            self.classes[new_class.id] = new_class
            users = [c.to_json() for c in self.classes.values() if c.user]
            from salt_common.semantic_kitti import atomic_write_text

            atomic_write_text(self.directory / USER_CLASSES_FILE, json.dumps(users, indent=1) + "\n")
            self.palette = segment_palette(list(self.classes.values()))
            return new_class

    # ---------------------------------------------------------------- views
    @staticmethod
    def _voxel_keys(xyz: np.ndarray, voxel_size: float) -> np.ndarray:
        if not len(xyz):
            return np.zeros(0, dtype=np.int64)
        low = np.array([xyz[:, axis].min() for axis in range(3)], dtype=np.float32)  # per column: faster
        high = np.array([xyz[:, axis].max() for axis in range(3)], dtype=np.float32)
        extent = np.floor((high - low) / voxel_size).astype(np.int64) + 1
        if float(extent[0]) * float(extent[1]) * float(extent[2]) >= 2.0**62:
            raise SequenceError("the cloud is too large for this voxel size")
        # uint32 keys whenever the grid allows (sorting them costs about half of int64).
        cells = float(extent[0]) * float(extent[1]) * float(extent[2])
        dtype = np.uint32 if cells < 2.0**32 else np.int64
        keys = np.zeros(len(xyz), dtype=dtype)
        scale = np.float32(1.0 / voxel_size)
        for axis in range(3):  # one axis at a time keeps the temporaries at N values
            cell = ((xyz[:, axis] - low[axis]) * scale).astype(dtype)  # >= 0, so truncation = floor
            np.minimum(cell, dtype(extent[axis] - 1), out=cell)
            keys *= dtype(extent[axis])
            keys += cell
        return keys

    def check_window(self, start: object, end: object) -> tuple[int, int]:
        frames = len(self.names)
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (start, end)):
            raise EditError("view start and end must be integer frame indices")
        assert isinstance(start, int) and isinstance(end, int)
        if not 0 <= start <= end < frames:
            raise EditError(f"view [{start}, {end}] is outside frames 0..{frames - 1}")
        return start, end

    def view(self, start: int, end: int) -> View:
        start, end = self.check_window(start, end)
        with self.lock:
            cached = self._views.get((start, end))
            if cached is not None:
                self._views.move_to_end((start, end))
                return cached
            began = time.perf_counter()
            first, stop = int(self.offsets[start]), int(self.offsets[end + 1])
            keys = self.voxel_keys[first:stop]
            # Group equal voxel keys with one unstable sort (np.unique would sort stably, slower).
            order = np.argsort(keys)
            sorted_keys = keys[order]
            starts = np.ones(order.size, dtype=bool)
            np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=starts[1:])
            group = np.cumsum(starts, dtype=np.int32) - 1
            display_of = np.empty(order.size, dtype=np.int32)
            display_of[order] = group
            # The earliest point of each voxel (first frame that saw it): patches of one frame
            # stay together even where presegment ids are not consistent across frames.
            representative = np.minimum.reduceat(order, np.flatnonzero(starts)) + first
            view = View(start, end, first, stop, representative.astype(np.int64), display_of, 0.0)
            view.build_s = time.perf_counter() - began
            self._views[(start, end)] = view
            while len(self._views) > 3:
                self._views.popitem(last=False)
            return view

    def view_payload(self, view: View) -> bytes:
        """positions float32 (M, 3) | presegment uint32 (M) | labels uint32 (M), little-endian."""
        if view.geometry is None:  # positions and presegments never change: build them once
            rep = view.representative
            view.geometry = (np.ascontiguousarray(self.data.xyz[rep], dtype="<f4").tobytes()
                             + self.presegment[rep].astype("<u4").tobytes())
        return view.geometry + self.view_labels(view)

    def view_labels(self, view: View) -> bytes:
        return self.labels[view.representative].astype("<u4").tobytes()

    def _display_indices(self, view: View, indices: object, what: str = "points") -> np.ndarray:
        if not isinstance(indices, list) or not all(isinstance(i, int) and not isinstance(i, bool)
                                                    for i in indices):
            raise EditError(f"{what} must be a list of display point indices")
        array = np.asarray(indices, dtype=np.int64)
        if array.size and (array.min() < 0 or array.max() >= view.size):
            raise EditError(f"{what}: index outside 0..{view.size - 1} of this view")
        return array

    def _window_points(self, view: View, display: np.ndarray, hidden_classes: list[int]) -> np.ndarray:
        selected = np.zeros(view.size, dtype=bool)
        selected[display] = True
        points = np.flatnonzero(selected[view.display_of]) + view.first
        if hidden_classes:
            points = points[~self.class_table(hidden_classes)[self.labels[points] & 0xFFFF]]
        return points

    # ---------------------------------------------------------------- edits
    def _apply(self, description: str, indices: np.ndarray, after: np.ndarray | int) -> int:
        before = self.labels[indices]
        after_array = np.broadcast_to(np.asarray(after, dtype=np.uint32), before.shape)
        changed = before != after_array
        if not changed.any():
            return 0
        edit = Edit(description, indices[changed].astype(np.int64), before[changed], after_array[changed].copy())
        self.labels[edit.indices] = edit.after
        self.undo_stack.append(edit)
        self.redo_stack.clear()
        total = sum(e.nbytes for e in self.undo_stack)
        while len(self.undo_stack) > 1 and (total > UNDO_BUDGET_BYTES or len(self.undo_stack) > UNDO_MAX_STEPS):
            total -= self.undo_stack.pop(0).nbytes
        self.version += 1
        return int(edit.indices.size)

    def segment_points(self, segment: int) -> np.ndarray:
        self._segment_index_ready.wait()
        lo, hi = np.searchsorted(self.segment_sorted, [segment, segment + 1])
        return self.segment_order[lo:hi]

    def assign(self, view: View, display_index: object, class_id: object) -> dict:
        """Colouring game: the picked point's presegment, in every frame, takes the class.

        Points of presegment 0 belong to no segment: only the picked display point's points change.
        """
        with self.lock:
            class_id = self.check_class(class_id)
            index = int(self._display_indices(view, [display_index], "point")[0])
            segment = int(self.presegment[view.representative[index]])
            if segment == 0:
                points = self._window_points(view, np.array([index]), [])
            else:
                points = self.segment_points(segment)
            changed = self._apply(f"class {class_id} to segment {segment}", points, class_id)
            return {"segment": segment, "points": int(points.size), "changed": changed}

    def lasso(self, view: View, display: object, class_id: object, hidden_classes: object = ()) -> dict:
        with self.lock:
            class_id = self.check_class(class_id)
            points = self._window_points(view, self._display_indices(view, display),
                                         self._hidden(hidden_classes))
            return {"points": int(points.size),
                    "changed": self._apply(f"lasso class {class_id}", points, class_id)}

    def _hidden(self, hidden_classes: object) -> list[int]:
        hidden = list(hidden_classes) if isinstance(hidden_classes, (list, tuple)) else None
        if hidden is None or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 0xFFFF
                                     for c in hidden):
            raise EditError("hidden must be a list of class ids")
        return hidden

    def auto_instance(self, min_points: object = None) -> dict:
        """Instance ids from presegment ids for instanceable classes; small segments get none."""
        with self.lock:
            minimum = self.min_instance_points if min_points is None else min_points
            if not isinstance(minimum, int) or isinstance(minimum, bool) or minimum < 1:
                raise EditError("min_points must be an integer >= 1")
            semantic = self.labels & 0xFFFF
            things = np.flatnonzero(self.instanceable_table()[semantic] & (self.presegment != 0))
            new_labels = semantic.astype(np.uint32)  # instance 0 everywhere ...
            if things.size:
                keys = (semantic[things].astype(np.uint64) << np.uint64(32)) | self.presegment[things]
                _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
                big = counts >= minimum
                if int(big.sum()) > MAX_INSTANCE_ID:
                    raise EditError(f"{int(big.sum())} instances do not fit 16 bits; raise min_points")
                ids = np.where(big, np.cumsum(big), 0).astype(np.uint32)
                new_labels[things] |= ids[inverse.reshape(-1)] << 16  # ... but for big thing segments
                instances = int(big.sum())
            else:
                instances = 0
            changed = self._apply("auto instance", np.arange(self.labels.size), new_labels)
            return {"instances": instances, "changed": changed, "min_points": minimum}

    def split(self, view: View, display: object, hidden_classes: object = ()) -> dict:
        """Points inside the lasso leave their instance: each instance cut gets a new id."""
        with self.lock:
            points = self._window_points(view, self._display_indices(view, display), self._hidden(hidden_classes))
            labels = self.labels[points]
            keep = ((labels >> 16) != 0) & self.instanceable_table()[labels & 0xFFFF]
            points, labels = points[keep], labels[keep]
            if not points.size:
                raise EditError("no instance points inside the lasso")
            old_ids, inverse = np.unique(labels >> 16, return_inverse=True)
            new_ids = self._free_instance_ids(old_ids.size)
            after = (labels & 0xFFFF) | (new_ids[inverse.reshape(-1)] << 16)
            changed = self._apply("split", points, after)
            return {"instances": new_ids.tolist(), "changed": changed}

    def _free_instance_ids(self, count: int) -> np.ndarray:
        used = np.zeros(MAX_INSTANCE_ID + 1, dtype=bool)
        used[self.labels >> 16] = True
        used[0] = True
        free = np.flatnonzero(~used)
        if free.size < count:
            raise EditError("no free instance ids left (16 bits)")
        return free[:count].astype(np.uint32)

    def merge(self, view: View, display: object) -> dict:
        """The second picked instance joins the first (its id and class)."""
        with self.lock:
            pair = self._display_indices(view, display)
            if pair.size != 2:
                raise EditError("merge needs exactly two points")
            keep, drop = (int(v) for v in self.labels[view.representative[pair]])
            table = self.instanceable_table()
            for label in (keep, drop):
                if (label >> 16) == 0 or not table[label & 0xFFFF]:
                    raise EditError("pick two points that have instance ids (run Auto Instance first)")
            if keep == drop:
                raise EditError("both points are the same instance")
            points = np.flatnonzero(((self.labels >> 16) == (drop >> 16)) & table[self.labels & 0xFFFF])
            changed = self._apply(f"merge {drop >> 16} into {keep >> 16}", points, keep)
            return {"instance": keep >> 16, "merged": drop >> 16, "changed": changed}

    def undo(self) -> dict:
        return self._replay("undo", "undone", self.undo_stack, self.redo_stack)

    def redo(self) -> dict:
        return self._replay("redo", "redone", self.redo_stack, self.undo_stack)

    def _replay(self, action: str, done_key: str, source: list[Edit], target: list[Edit]) -> dict:
        """Undo or redo the newest edit of ``source`` and move it onto ``target``: undo puts back the
        labels from before the edit, redo the ones after it."""
        with self.lock:
            if not source:
                raise EditError(f"nothing to {action}")
            edit = source.pop()
            self.labels[edit.indices] = edit.before if action == "undo" else edit.after
            target.append(edit)
            self.version += 1
            return {done_key: edit.description, "changed": int(edit.indices.size)}

    # ---------------------------------------------------------------- save
    def save(self, folder: object = "labels") -> dict:
        with self.lock:
            try:
                target = resolve_output_folder(self.directory, folder)  # type: ignore[arg-type]
            except SequenceError as err:
                raise EditError(str(err)) from err
            began = time.perf_counter()
            remove_stale_temps(target)
            written = save_label_files(target, self.names, self.offsets, self.labels)
            preserved = False
            if self.data.layout.presegment_source == "labels" and not (self.directory / "presegments").exists():
                # The presegments came from labels/; keep them so reopening the saved labels
                # still shows the same segments (only ever created, never overwritten).
                save_label_files(self.directory / "presegments", self.names, self.offsets, self.presegment)
                self.data.layout.presegment_source = "presegments"
                preserved = True
            if target.name == "labels" and target.parent == self.directory:
                self.saved_version = self.version
            return {"folder": str(target.relative_to(self.directory)), "files": written,
                    "seconds": round(time.perf_counter() - began, 3), "presegments_written": preserved}

    def status(self) -> dict:
        return {"version": self.version, "dirty": self.version != self.saved_version,
                "undo": len(self.undo_stack), "redo": len(self.redo_stack),
                "undo_next": self.undo_stack[-1].description if self.undo_stack else None,
                "redo_next": self.redo_stack[-1].description if self.redo_stack else None}

    def class_list(self) -> list[dict]:
        return [c.to_json() for c in sorted(self.classes.values(), key=lambda c: c.id)]

    def statistics(self) -> dict:
        semantic = self.labels & 0xFFFF
        return {"labelled_points": int(np.count_nonzero(semantic)), "points": int(self.labels.size)}
