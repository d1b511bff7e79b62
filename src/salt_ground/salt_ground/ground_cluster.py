"""Streaming ground clustering on a world-frame BEV grid (SALT Sec. 3.4, ground part).

Ground points are accumulated in a bird's-eye grid (cell = voxel xy size) in the world
(odometry) frame. Each cell holds the mean normalised intensity of its points. The feature
of a cell is the histogram of the cell intensities in its k x k window, over 10
equal-frequency bins, L2-normalised (as in the SALT code); cells are clustered with fuzzy
c-means (scikit-fuzzy).

Streaming: the grid is a sparse set of square tiles that grows as the robot moves. The
c-means centres are fitted on the first batch of cells; later, each cell gets its cluster
once, when first seen (``cmeans_predict`` on the fixed centres), and keeps it: the same
patch gets the same id in every frame. Every ``refit_every_frames`` frames the centres
are refitted on a bounded reservoir of cell features, and the new centres are matched
to the old ones (Hungarian assignment on centre distance) so that a cluster keeps its id.
Memory grows with the area mapped, not with the number of frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist
from skfuzzy.cluster import cmeans, cmeans_predict

from salt_common.config import check_knobs, knob

# re-exported for callers that move ground points into the world frame with it
from salt_common.transforms import transform_points

__all__ = ["GroundClusterConfig", "GroundClusterer", "transform_points"]

TILE_BITS = 6
TILE = 1 << TILE_BITS  # cells per tile side
TILE_CELLS = TILE * TILE


@dataclass
class GroundClusterConfig:
    """The fuzzy c-means clustering's parameters: ``ground_cluster`` declares every knob under its own
    (flat) name; ``cell_size_m`` is also the region segmentation's cell."""

    cell_size_m: float = knob(0.2, "BEV grid cell edge, m (the superframe voxel size)",
                              min_value=0.01, max_value=10.0)
    clusters: int = knob(20, "fuzzy c-means clusters; ground ids are 1..clusters (from 998 reserved)",
                         min_value=2, max_value=997)
    window_cells: int = knob(5, "side of the intensity-histogram window, cells (odd)", min_value=1,
                             max_value=2 * TILE + 1)
    bins: int = knob(10, "equal-frequency intensity bins of the histogram", min_value=2, max_value=256)
    # 1.5 rather than the usual 2: with m = 2 many of the 20 centres collapse onto the mean of the 10-D
    # histograms (the known FCM high-dimension problem); on simulated streets 1.5 uses every cluster and
    # raises purity (bench_ground.py)
    fuzziness: float = knob(1.5, "c-means exponent m (2 lets many centres collapse onto one)",
                            min_value=1.01, max_value=10.0)
    refit_every_frames: int = knob(50, "refit the centres every this many frames (0 = never)",
                                   min_value=0, max_value=1_000_000)
    # internal, not parameters
    fit_error: float = 1e-4  # c-means stopping criterion
    fit_max_iter: int = 100
    predict_max_iter: int = 2  # centres are fixed when predicting: memberships converge at once
    min_fit_cells: int = 200  # cells needed before the first fit
    fit_sample_cells: int = 5000  # at most this many cells in one fit (a fit is O(cells x iterations))
    reservoir_cells: int = 5000  # features kept for refits
    seed: int = 0

    def validate(self) -> None:
        """Raise ValueError naming the first bad setting: the knobs' bounds, then what bounds cannot say."""
        check_knobs(self)
        checks = [
            ("window_cells", self.window_cells % 2 == 1, "must be odd"),
            ("fit_error", self.fit_error > 0.0, "must be > 0"),
            ("fit_max_iter", self.fit_max_iter >= 1, "must be >= 1"),
            ("predict_max_iter", self.predict_max_iter >= 1, "must be >= 1"),
            ("min_fit_cells", self.min_fit_cells >= self.clusters, "must be >= clusters"),
            ("fit_sample_cells", self.fit_sample_cells >= self.min_fit_cells, "must be >= min_fit_cells"),
            ("reservoir_cells", self.reservoir_cells >= self.clusters, "must be >= clusters"),
        ]
        for name, ok, reason in checks:
            if not ok:
                raise ValueError(f"{name}={getattr(self, name)!r}: {reason}")


class GroundClusterer:
    """Stable ground segment ids for streamed ground points (see module docstring)."""

    def __init__(self, config: GroundClusterConfig | None = None):
        self.config = config or GroundClusterConfig()
        self.config.validate()
        self._rng = np.random.default_rng(self.config.seed)
        self._tile_slot: dict[int, int] = {}
        self._tile_ij = np.zeros((0, 2), dtype=np.int64)  # tile coordinates per slot
        self._sum = np.zeros((0, TILE_CELLS), dtype=np.float32)
        self._count = np.zeros((0, TILE_CELLS), dtype=np.int32)
        self._id = np.zeros((0, TILE_CELLS), dtype=np.uint16)  # 0 = no cluster yet
        self.bin_edges: np.ndarray | None = None  # inner edges, len bins - 1
        self.centres: np.ndarray | None = None  # (clusters, bins); row k = ground id k + 1
        self._reservoir = np.zeros((self.config.reservoir_cells, self.config.bins), np.float32)
        self._reservoir_seen = 0
        self.frames = 0
        self.refits = 0

    # ---- grid ---------------------------------------------------------------------------
    @property
    def n_tiles(self) -> int:
        return len(self._tile_slot)

    @property
    def n_cells(self) -> int:
        return int(np.count_nonzero(self._count))

    def _cells_of(self, world_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xy = np.asarray(world_xyz)[:, :2]
        cells = np.floor(xy / self.config.cell_size_m).astype(np.int64)
        return cells[:, 0], cells[:, 1]

    def _slots(self, tile_i: np.ndarray, tile_j: np.ndarray, create: bool) -> np.ndarray:
        """Slot of each (unique) tile; -1 for missing tiles when not creating."""
        keys = ((tile_i << 32) + (tile_j & 0xFFFFFFFF)).tolist()
        get = self._tile_slot.get
        slots = np.fromiter((get(k, -1) for k in keys), dtype=np.int64, count=len(keys))
        missing = np.flatnonzero(slots < 0)
        if create and len(missing):
            start = len(self._tile_slot)
            for offset, index in enumerate(missing.tolist()):
                self._tile_slot[keys[index]] = start + offset
            slots[missing] = np.arange(start, start + len(missing))
            self._grow(start + len(missing))
            self._tile_ij[start: start + len(missing)] = np.stack([tile_i[missing], tile_j[missing]], 1)
        return slots

    def _grow(self, n_slots: int) -> None:
        capacity = len(self._sum)
        if n_slots <= capacity:
            return
        new_capacity = max(n_slots, 2 * capacity, 16)

        def grown(array: np.ndarray) -> np.ndarray:
            out = np.zeros((new_capacity,) + array.shape[1:], dtype=array.dtype)
            out[:capacity] = array
            return out

        self._sum, self._count, self._id = grown(self._sum), grown(self._count), grown(self._id)
        self._tile_ij = grown(self._tile_ij)

    def _flat_index(self, cell_i: np.ndarray, cell_j: np.ndarray, create: bool) -> np.ndarray:
        """Index into the flattened stores for each cell (-1 where the tile does not exist)."""
        tile_i, tile_j = cell_i >> TILE_BITS, cell_j >> TILE_BITS
        tile_key = (tile_i << 32) + (tile_j & 0xFFFFFFFF)
        _, first, inverse = np.unique(tile_key, return_index=True, return_inverse=True)
        slots = self._slots(tile_i[first], tile_j[first], create)[inverse]
        local = ((cell_i & (TILE - 1)) << TILE_BITS) + (cell_j & (TILE - 1))
        return np.where(slots >= 0, slots * TILE_CELLS + local, -1)

    def _mean_patch(self, cell_i: np.ndarray, cell_j: np.ndarray, margin: int):
        """Dense mean-intensity patch (NaN = empty) over the cells' bounding box + margin."""
        lo_i, lo_j = int(cell_i.min()) - margin, int(cell_j.min()) - margin
        hi_i, hi_j = int(cell_i.max()) + margin, int(cell_j.max()) + margin
        patch = np.full((hi_i - lo_i + 1, hi_j - lo_j + 1), np.nan, dtype=np.float32)
        get = self._tile_slot.get
        for t_i in range(lo_i >> TILE_BITS, (hi_i >> TILE_BITS) + 1):
            for t_j in range(lo_j >> TILE_BITS, (hi_j >> TILE_BITS) + 1):
                slot = get((t_i << 32) + (t_j & 0xFFFFFFFF))
                if slot is None:
                    continue
                # overlap of this tile with the patch, in global cell coordinates
                a_i, b_i = max(t_i << TILE_BITS, lo_i), min(((t_i + 1) << TILE_BITS) - 1, hi_i)
                a_j, b_j = max(t_j << TILE_BITS, lo_j), min(((t_j + 1) << TILE_BITS) - 1, hi_j)
                tile_sum = self._sum[slot].reshape(TILE, TILE)
                tile_count = self._count[slot].reshape(TILE, TILE)
                rows = slice(a_i - (t_i << TILE_BITS), b_i - (t_i << TILE_BITS) + 1)
                cols = slice(a_j - (t_j << TILE_BITS), b_j - (t_j << TILE_BITS) + 1)
                count = tile_count[rows, cols]
                np.divide(tile_sum[rows, cols], count, where=count > 0,
                          out=patch[a_i - lo_i: b_i - lo_i + 1, a_j - lo_j: b_j - lo_j + 1])
        return patch, lo_i, lo_j

    # ---- features -----------------------------------------------------------------------
    def _window_values(self, cell_i: np.ndarray, cell_j: np.ndarray) -> np.ndarray:
        """(n, window**2) mean intensities around each cell, NaN where empty."""
        half = self.config.window_cells // 2
        patch, lo_i, lo_j = self._mean_patch(cell_i, cell_j, half)
        offsets = np.arange(-half, half + 1)
        d_i, d_j = np.meshgrid(offsets, offsets, indexing="ij")
        flat = ((cell_i - lo_i)[:, None] + d_i.ravel()) * patch.shape[1] + (cell_j - lo_j)[:, None] + d_j.ravel()
        return patch.ravel()[flat]

    def _equal_frequency_edges(self, cell_means: np.ndarray) -> np.ndarray:
        quantiles = np.linspace(0.0, 1.0, self.config.bins + 1)[1:-1]
        return np.quantile(cell_means, quantiles).astype(np.float32)

    def features(self, cell_i: np.ndarray, cell_j: np.ndarray) -> np.ndarray:
        """(n, bins) L2-normalised window histograms of the given cells (bins must be set)."""
        assert self.bin_edges is not None
        values = self._window_values(cell_i, cell_j)
        valid = ~np.isnan(values)
        bins = np.searchsorted(self.bin_edges, np.where(valid, values, 0.0), side="right")
        n, n_bins = len(cell_i), self.config.bins
        rows = np.broadcast_to(np.arange(n)[:, None], bins.shape)
        hist = np.bincount((rows * n_bins + bins)[valid], minlength=n * n_bins)
        hist = hist.reshape(n, n_bins).astype(np.float32)
        norm = np.linalg.norm(hist, axis=1, keepdims=True)
        return hist / np.maximum(norm, 1e-12)

    # ---- clustering ---------------------------------------------------------------------
    def _fit(self, feats: np.ndarray, init_centres: np.ndarray | None = None) -> np.ndarray:
        cfg = self.config
        if len(feats) > cfg.fit_sample_cells:
            feats = feats[self._rng.choice(len(feats), cfg.fit_sample_cells, replace=False)]
        init = None
        if init_centres is not None:
            init = cmeans_predict(feats.T.astype(np.float64), init_centres, cfg.fuzziness,
                                  cfg.fit_error, cfg.predict_max_iter)[0]
        centres = cmeans(feats.T.astype(np.float64), cfg.clusters, cfg.fuzziness, cfg.fit_error,
                         cfg.fit_max_iter, init=init, seed=cfg.seed)[0]
        return centres

    def _predict(self, feats: np.ndarray) -> np.ndarray:
        """Ground ids (1..clusters) of feature rows: the cluster of highest membership.

        With the centres fixed, the fuzzy membership u_k = 1 / sum_j (d_k / d_j)^(2/(m-1))
        is largest for the nearest centre, so the hard FCM assignment is the nearest
        centre: one distance matrix instead of ``cmeans_predict``'s iterations (the same
        answer, ~10x faster; test_ground_cluster checks they agree).
        """
        assert self.centres is not None
        distances = cdist(feats, self.centres.astype(feats.dtype))
        return (np.argmin(distances, axis=1) + 1).astype(np.uint16)

    def memberships(self, feats: np.ndarray) -> np.ndarray:
        """(clusters, n) fuzzy memberships of feature rows (scikit-fuzzy ``cmeans_predict``)."""
        assert self.centres is not None
        cfg = self.config
        return cmeans_predict(feats.T.astype(np.float64), self.centres, cfg.fuzziness, cfg.fit_error,
                              cfg.predict_max_iter, seed=cfg.seed)[0]

    def _remember(self, feats: np.ndarray) -> None:
        """Reservoir sampling of assigned cells' features (bounded memory for refits)."""
        size, seen = len(self._reservoir), self._reservoir_seen
        n = len(feats)
        if n == 0:
            return
        fill = max(0, min(size - seen, n))
        self._reservoir[seen: seen + fill] = feats[:fill]
        rest = feats[fill:]
        if len(rest):
            slots = self._rng.integers(0, seen + fill + np.arange(1, len(rest) + 1))
            keep = slots < size
            self._reservoir[slots[keep]] = rest[keep]
        self._reservoir_seen = seen + n

    def refit(self) -> None:
        """Refit the centres on the reservoir; each new centre keeps the id of the old centre
        it is matched to, so ids keep their meaning."""
        if self.centres is None:
            return
        feats = self._reservoir[: min(self._reservoir_seen, len(self._reservoir))]
        if len(feats) < self.config.min_fit_cells:
            return
        new = self._fit(feats, init_centres=self.centres)
        old_index, new_index = linear_sum_assignment(cdist(self.centres, new))
        matched = np.empty_like(new)
        matched[old_index] = new[new_index]
        self.centres = matched
        self.refits += 1

    # ---- streaming API ------------------------------------------------------------------
    def add_frame(self, world_xyz: np.ndarray, intensity: np.ndarray) -> np.ndarray:
        """Accumulate one frame's ground points (world frame) and return their ground ids
        (uint32, 1..clusters; 0 only before the first fit had enough cells)."""
        self.frames += 1
        n = len(world_xyz)
        if n == 0:
            return np.zeros(0, dtype=np.uint32)
        cell_i, cell_j = self._cells_of(world_xyz)
        cell_key = (cell_i << 32) + (cell_j & 0xFFFFFFFF)
        unique_keys, first, inverse = np.unique(cell_key, return_index=True, return_inverse=True)
        u_i, u_j = cell_i[first], cell_j[first]
        flat = self._flat_index(u_i, u_j, create=True)
        values = np.clip(np.nan_to_num(np.asarray(intensity, dtype=np.float64)), 0.0, 1.0)
        sums = np.bincount(inverse, weights=values, minlength=len(unique_keys))
        counts = np.bincount(inverse, minlength=len(unique_keys))
        sum_store, count_store, id_store = self._sum.reshape(-1), self._count.reshape(-1), self._id.reshape(-1)
        sum_store[flat] += sums.astype(np.float32)
        count_store[flat] += counts.astype(np.int32)

        if self.centres is None:
            self._first_fit()
        new = np.flatnonzero(id_store[flat] == 0)
        if self.centres is not None and len(new):
            feats = self.features(u_i[new], u_j[new])
            id_store[flat[new]] = self._predict(feats)
            self._remember(feats)
        if self.config.refit_every_frames and self.frames % self.config.refit_every_frames == 0:
            self.refit()
        return id_store[flat][inverse].astype(np.uint32)

    def _first_fit(self) -> None:
        """Fit bins and centres once enough cells exist; every cell seen so far gets an id."""
        occupied = np.flatnonzero(self._count[: self.n_tiles].reshape(-1))
        if len(occupied) < self.config.min_fit_cells:
            return
        slot, local = np.divmod(occupied, TILE_CELLS)
        cell_i = (self._tile_ij[slot, 0] << TILE_BITS) + (local >> TILE_BITS)
        cell_j = (self._tile_ij[slot, 1] << TILE_BITS) + (local & (TILE - 1))
        means = self._sum.reshape(-1)[occupied] / self._count.reshape(-1)[occupied]
        self.bin_edges = self._equal_frequency_edges(means)
        feats = self.features(cell_i, cell_j)
        self.centres = self._fit(feats)
        self._id.reshape(-1)[occupied] = self._predict(feats)
        self._remember(feats)

    def ids_of(self, world_xyz: np.ndarray) -> np.ndarray:
        """Ground ids of points (uint32, 0 where the cell is unknown), without adding them."""
        if len(world_xyz) == 0 or self.n_tiles == 0:
            return np.zeros(len(world_xyz), dtype=np.uint32)
        cell_i, cell_j = self._cells_of(world_xyz)
        flat = self._flat_index(cell_i, cell_j, create=False)
        out = np.zeros(len(world_xyz), dtype=np.uint32)
        known = flat >= 0
        out[known] = self._id.reshape(-1)[flat[known]]
        return out

