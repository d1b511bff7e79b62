"""Ground regions that stop at class borders: graph segmentation of a world-frame BEV grid (pure core).

Why: the paper's ground clustering (fuzzy c-means on 5 x 5 intensity histograms, ``ground_cluster``)
gives ids with no spatial extent: on real streets one cluster covers patches of road, sidewalk and
terrain alike, and 21-28 % of a real scan's points end up in a ground segment of another class
(BENCHMARKS.md). Road, sidewalk, parking, grass and dirt differ in reflectivity *as a surface*
(the mean over a metre, not one return), in roughness (grass and gravel scatter, asphalt is flat)
and they meet at kerbs (height steps): cues that hold at a border, not across the whole map.

Per frame, over the frame's ground points in the world frame:

1. cells of ``cell_size_m``; per cell, from sums over the occupied cells of a window
   (``region_kernels.window_sums``): the mean intensity over an ``intensity_window_cells`` window (each
   return first divided by its beam's median, ``beam_normalised``), the residual of a least-squares
   plane over a ``roughness_window_cells`` window (roughness), the mean height;
2. a graph from each cell to the first cell in each of ``directions`` directions within
   ``link_radius_m`` (so the sparse rings far from the sensor still connect); edge weight =
   |intensity difference| / its spread + |log roughness difference| / its spread + height step beyond
   ``step_slope`` per metre / ``step_scale_m``;
3. Felzenszwalb-style merging (``region_kernels.graph_merge``, scale ``merge_scale``), components
   under ``min_region_points`` merged into a neighbour through an edge no heavier than
   ``small_region_max_weight``, adjacent regions merged while their *mean* features differ by at most
   ``region_merge_threshold`` (``region_kernels.region_merge``), and the strips the windows smear along
   a border dissolved into their neighbours (``_dissolve_strips``);
4. ids that stay: each frame is segmented afresh; each cell remembers an id and how firmly (a vote
   over the frames), a frame's region takes the id its cells hold most, one region per id and frame
   (``_ids_by_vote``): a leak in one frame does not spread, and a cell's first, far look is not final.
   Ids are 1..``max_regions`` (the ground part of the label space); when they run out, the id of the
   region unseen for the longest time is given again (its old cells are forgotten), which the report
   counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from salt_common.config import check_knobs, knob
from salt_ground.region_kernels import first_hits, graph_merge, region_merge, window_sums

__all__ = ["GroundRegionConfig", "GroundRegions", "beam_groups", "beam_normalised",
           "cell_features", "ray_edges"]

TILE_BITS = 6
TILE = 1 << TILE_BITS
TILE_CELLS = TILE * TILE
ROUGHNESS_FLOOR_M = 0.005  # log(roughness + floor): sensor noise-level roughness reads as flat
INTENSITY_SPREAD_FLOOR = 0.05  # normalised intensity: smallest spread taken as a frame's contrast
ROUGHNESS_SPREAD_FLOOR = 0.5  # log roughness: a factor 1.65


@dataclass
class GroundRegionConfig:
    """The region segmentation's parameters: ``ground_cluster`` declares every knob as ``regions.<name>``."""

    # internal: the BEV cell edge, given by the caller (the node: its shared ``cell_size_m``)
    cell_size_m: float = 0.2
    intensity_window_cells: int = knob(5, "odd window of the mean intensity, cells (a surface's reflectivity, "
                                       "not one return's)", min_value=1, max_value=63)
    roughness_window_cells: int = knob(5, "odd window of the plane residual (roughness), cells",
                                       min_value=3, max_value=63)
    directions: int = knob(16, "graph edges per cell: to the first cell in each of these many directions",
                           min_value=4, max_value=64)
    link_radius_m: float = knob(2.0, "longest graph edge, m (bridges the gaps between far rings); > 0")
    step_slope: float = knob(0.05, "height change per metre that is slope, not a kerb", min_value=0.0)
    step_scale_m: float = knob(0.1, "a kerb step of this height weighs as much as one intensity spread, m; > 0")
    intensity_weight: float = knob(1.0, "weight of the intensity difference (0: ignore the cue)", min_value=0.0)
    roughness_weight: float = knob(1.0, "weight of the roughness difference (0: ignore the cue)", min_value=0.0)
    step_weight: float = knob(1.0, "weight of height steps (0: ignore the cue)", min_value=0.0)
    merge_scale: float = knob(1.0, "Felzenszwalb scale k: larger gives larger regions", min_value=0.0)
    min_region_points: int = knob(200, "regions with fewer points join a neighbour ...", min_value=0)
    small_region_max_weight: float = knob(0.5, "... through an edge no heavier than this (a clearly different "
                                          "strip stays)", min_value=0.0)
    region_merge_threshold: float = knob(0.15, "adjacent regions whose mean features differ less merge "
                                         "(0: no merge)", min_value=0.0)
    region_merge_rounds: int = knob(5, "passes of the merge by mean features (0: none)", min_value=0)
    strip_border_share: float = knob(0.8, "a region with at least this share of border cells is a strip along "
                                     "a border ...; in (0, 1]", max_value=1.0)
    strip_passes: int = knob(3, "... dissolved into its neighbours in this many passes (0: strips stay regions)",
                             min_value=0, max_value=20)
    max_regions: int = knob(996, "ground ids are 1..max_regions (<= 996: the ground part of the label space)",
                            min_value=2, max_value=65535)
    vote_cap: int = knob(20, "a cell's firmness in its id saturates here: frames it takes to change its mind",
                         min_value=1, max_value=255)
    shared_id_share: float = knob(0.9, "a second region of one frame may take an id already taken when it "
                                  "holds this share; in (0, 1]", max_value=1.0)
    beam_bin_deg: float = knob(0.25, "elevation bin that stands for a beam when a cloud has no ring field, "
                               "deg; > 0")
    beam_normalise: bool = knob(True, "divide intensity by its beam's median (per-laser gains, range fall-off)")

    def validate(self) -> None:
        """Raise ValueError naming the first bad setting: the knobs' bounds, then what bounds cannot say."""
        check_knobs(self)
        checks = [
            ("cell_size_m", self.cell_size_m > 0.0, "must be > 0 m"),
            ("intensity_window_cells", self.intensity_window_cells % 2 == 1, "must be odd"),
            ("roughness_window_cells", self.roughness_window_cells % 2 == 1, "must be odd"),
            ("link_radius_m", self.link_radius_m > 0.0, "must be > 0 m"),
            ("step_scale_m", self.step_scale_m > 0.0, "must be > 0 m"),
            ("strip_border_share", self.strip_border_share > 0.0, "must be in (0, 1]"),
            ("shared_id_share", self.shared_id_share > 0.0, "must be in (0, 1]"),
            ("beam_bin_deg", self.beam_bin_deg > 0.0, "must be > 0 deg"),
        ]
        for name, ok, reason in checks:
            if not ok:
                raise ValueError(f"{name}={getattr(self, name)!r}: {reason}")


def cell_features(xyz: np.ndarray, intensity: np.ndarray, config: GroundRegionConfig
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cells of the points and their features.

    Returns ``cell_ij`` (C, 2) int64 grid coordinates, ``point_cell`` (N,) index of each point's cell,
    ``counts`` (C,) points per cell and ``features`` (C, 4): window mean intensity, log window
    roughness (m), mean height (m), the cell's own mean intensity."""
    ij = np.floor(xyz[:, :2] / config.cell_size_m).astype(np.int64)
    lo = ij.min(axis=0)
    local = ij - lo
    width = int(local[:, 1].max()) + 1
    cells, point_cell, counts = np.unique(local[:, 0] * width + local[:, 1], return_inverse=True,
                                          return_counts=True)
    n_cells = len(cells)
    cell_local = np.stack([cells // width, cells % width], 1)
    # plane z = a x + b y + c over the window, from point moments (relative to the frame's mean: the
    # sums keep millimetres there)
    centred = xyz - xyz.mean(axis=0)
    x, y, z = centred[:, 0], centred[:, 1], centred[:, 2]
    moments = (intensity, x, y, z, x * x, x * y, y * y, x * z, y * z, z * z)
    per_cell = np.stack([np.bincount(point_cell, m, n_cells) for m in moments] + [counts.astype(np.float64)], 1)

    def windowed(window: int, columns: list[int]) -> np.ndarray:
        half = window // 2
        index = np.full((int(cell_local[:, 0].max()) + 1 + 2 * half, width + 2 * half), -1, np.int64)
        index[cell_local[:, 0] + half, cell_local[:, 1] + half] = np.arange(n_cells)
        return window_sums(cell_local[:, 0].copy(), cell_local[:, 1].copy(), index,
                           np.ascontiguousarray(per_cell[:, columns]), half)

    win_i, win_r = config.intensity_window_cells, config.roughness_window_cells
    if win_i == win_r:
        sums = windowed(win_i, list(range(11)))
        intensity_sums, m = sums[:, [0, 10]], sums[:, 1:]
    else:
        intensity_sums, m = windowed(win_i, [0, 10]), windowed(win_r, list(range(1, 11)))
    mean_intensity = intensity_sums[:, 0] / np.maximum(intensity_sums[:, 1], 1.0)
    sx, sy, sz, sxx, sxy, syy, sxz, syz, szz, sn = m.T
    normal = np.stack([np.stack([sxx, sxy, sx], -1), np.stack([sxy, syy, sy], -1), np.stack([sx, sy, sn], -1)], -2)
    rhs = np.stack([sxz, syz, sz], -1)
    enough = sn >= 4
    normal[~enough] = np.eye(3)
    rhs[~enough] = 0.0
    coef = np.linalg.solve(normal + np.eye(3) * 1e-9, rhs[..., None])[..., 0]
    residual = np.maximum(szz - (coef * rhs).sum(-1), 0.0) / np.maximum(sn, 1.0)
    roughness = np.sqrt(residual)
    roughness[~enough] = np.median(roughness[enough]) if enough.any() else 0.0
    mean_z = per_cell[:, 3] / counts + xyz[:, 2].mean()
    features = np.stack([mean_intensity, np.log(roughness + ROUGHNESS_FLOOR_M), mean_z,
                         per_cell[:, 0] / counts], 1)
    return cell_local + lo, point_cell, counts, features


def ray_edges(cell_ij: np.ndarray, directions: int, max_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Graph edges (a, b, length in cells) from every cell to the first occupied cell along each of
    ``directions`` evenly spaced directions, at most ``max_steps`` cells away; a cheaper graph than a
    k-nearest-neighbour search, and one that does not spend all its edges along a dense ring.
    An edge can appear twice (found from both ends); the graph merge skips the second."""
    n = len(cell_ij)
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    lo = cell_ij.min(axis=0) - max_steps
    local = cell_ij - lo
    height, width = (local.max(axis=0) + max_steps + 1).tolist()
    index = np.full((height, width), -1, np.int64)
    index[local[:, 0], local[:, 1]] = np.arange(n)
    step_i = np.zeros((directions, max_steps), np.int64)
    step_j = np.zeros((directions, max_steps), np.int64)
    step_count = np.zeros(directions, np.int64)
    for d, angle in enumerate(np.arange(directions) * (2 * np.pi / directions)):
        steps = np.round(np.outer(np.arange(1, max_steps + 1), [np.cos(angle), np.sin(angle)])).astype(np.int64)
        steps = steps[np.r_[True, (np.diff(steps, axis=0) != 0).any(axis=1)]]
        step_count[d] = len(steps)
        step_i[d, : len(steps)], step_j[d, : len(steps)] = steps[:, 0], steps[:, 1]
    return first_hits(local[:, 0].copy(), local[:, 1].copy(), index, step_i, step_j, step_count)


def beam_groups(sensor_xyz: np.ndarray, lidar_id: np.ndarray | None = None, ring: np.ndarray | None = None,
                bin_deg: float = 0.25) -> np.ndarray:
    """A beam key per point: (LiDAR, ring) where the cloud has rings, else (LiDAR, elevation bin).

    Why: each laser of a spinning LiDAR has its own intensity gain (KITTI's HDL-64E shows concentric
    rings of brightness on one asphalt); normalising per beam removes them, and with them the range
    fall-off (on flat ground one beam is one range)."""
    n = len(sensor_xyz)
    lidar = np.zeros(n, np.int64) if lidar_id is None else np.asarray(lidar_id, np.int64)
    if ring is not None and np.unique(np.asarray(ring)).size > 1:
        return lidar * 65536 + np.asarray(ring, np.int64)
    xyz = np.asarray(sensor_xyz, dtype=np.float64)
    elevation = np.degrees(np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])))
    return lidar * 65536 + np.clip(np.floor((elevation + 90.0) / bin_deg), 0, 65535).astype(np.int64)


def beam_normalised(intensity: np.ndarray, beam: np.ndarray) -> np.ndarray:
    """Intensity divided by its beam's median and scaled back by the overall median."""
    intensity = np.asarray(intensity, dtype=np.float64)
    if intensity.size == 0:
        return intensity
    keys, group = np.unique(beam, return_inverse=True)
    lo, hi = float(intensity.min()), float(intensity.max())
    fine = ((intensity - lo) / max(hi - lo, 1e-300) * (2**20 - 1)).astype(np.int64)  # order kept to 1e-6
    order = np.argsort(group * 2**20 + fine)  # one sort: by beam, then by intensity
    counts = np.bincount(group, minlength=keys.size)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    median = intensity[order[starts + (counts - 1) // 2]]  # lower median of each beam
    overall = float(np.median(intensity))
    return intensity / np.maximum(median[group], 1e-9) * overall


def _spread(values: np.ndarray, floor: float) -> float:
    """10-90 % spread of a feature over the frame (robust to outliers), at least ``floor``: on a frame of
    one surface the spread is noise, and noise must not weigh as a border."""
    if values.size < 2:
        return floor
    lo, hi = np.percentile(values, [10, 90])
    return float(max(hi - lo, floor))


class GroundRegions:
    """Stable ground region ids for streamed ground points (see module docstring)."""

    def __init__(self, config: GroundRegionConfig | None = None):
        self.config = config or GroundRegionConfig()
        self.config.validate()
        self._tile_slot: dict[int, int] = {}
        self._id = np.zeros((0, TILE_CELLS), dtype=np.uint16)  # 0 = not labelled yet
        self._votes = np.zeros((0, TILE_CELLS), dtype=np.uint8)  # how firmly a cell holds its id
        self._last_seen = np.zeros(self.config.max_regions + 1, dtype=np.int64)  # frame, per id
        self._id_used = np.zeros(self.config.max_regions + 1, dtype=bool)
        self.frames = 0
        self.ids_reused = 0

    @property
    def n_cells(self) -> int:
        return int(np.count_nonzero(self._id))

    @property
    def regions(self) -> int:
        return int(self._id_used.sum())

    # ---- grid ---------------------------------------------------------------------------
    def _flat_index(self, cell_ij: np.ndarray, create: bool) -> np.ndarray:
        """Index into the flattened id store per cell (-1 where the tile does not exist)."""
        tile = cell_ij >> TILE_BITS
        tile_key = (tile[:, 0] << 32) + (tile[:, 1] & 0xFFFFFFFF)
        unique_keys, inverse = np.unique(tile_key, return_inverse=True)
        get = self._tile_slot.get
        slots = np.fromiter((get(k, -1) for k in unique_keys.tolist()), dtype=np.int64, count=len(unique_keys))
        missing = np.flatnonzero(slots < 0)
        if create and missing.size:
            start = len(self._tile_slot)
            for offset, key in enumerate(unique_keys[missing].tolist()):
                self._tile_slot[key] = start + offset
            slots[missing] = np.arange(start, start + missing.size)
            if start + missing.size > len(self._id):
                capacity = max(start + missing.size, 2 * len(self._id), 16)
                grown_id = np.zeros((capacity, TILE_CELLS), np.uint16)
                grown_votes = np.zeros((capacity, TILE_CELLS), np.uint8)
                grown_id[: len(self._id)] = self._id
                grown_votes[: len(self._votes)] = self._votes
                self._id, self._votes = grown_id, grown_votes
        slots = slots[inverse]
        local = ((cell_ij[:, 0] & (TILE - 1)) << TILE_BITS) + (cell_ij[:, 1] & (TILE - 1))
        return np.where(slots >= 0, slots * TILE_CELLS + local, -1)

    # ---- ids ----------------------------------------------------------------------------
    def _new_ids(self, count: int, in_use: np.ndarray) -> np.ndarray:
        """``count`` ids: unused ones first, then those of the regions unseen for longest (never one
        of ``in_use``, the ids of this frame)."""
        free = np.flatnonzero(~self._id_used[1:]) + 1
        ids = free[:count]
        if ids.size < count:
            stale = np.argsort(self._last_seen[1:], kind="stable") + 1
            stale = stale[~np.isin(stale, ids) & ~np.isin(stale, in_use)][: count - ids.size]
            store = self._id.reshape(-1)
            forgotten = np.isin(store, stale)  # the old region's cells
            store[forgotten] = 0
            self._votes.reshape(-1)[forgotten] = 0
            self.ids_reused += int(stale.size)
            ids = np.concatenate([ids, stale])
        if ids.size < count:  # more regions in one frame than ids: they share ids
            if ids.size == 0:
                ids = np.argsort(self._last_seen[1:], kind="stable")[:1] + 1
            ids = np.resize(ids, count)
        self._id_used[ids] = True
        return ids.astype(np.uint16)

    # ---- streaming API ------------------------------------------------------------------
    def add_frame(self, world_xyz: np.ndarray, intensity: np.ndarray, beam: np.ndarray | None = None
                  ) -> np.ndarray:
        """Segment one frame's ground points (world frame) and return their region ids (uint32,
        1..max_regions; every point gets one). ``beam``: a beam key per point (``beam_groups``) for the
        per-beam intensity normalisation."""
        self.frames += 1
        cfg = self.config
        world_xyz = np.asarray(world_xyz, dtype=np.float64)
        if len(world_xyz) == 0:
            return np.zeros(0, dtype=np.uint32)
        values = np.nan_to_num(np.asarray(intensity, dtype=np.float64))
        if beam is not None and cfg.beam_normalise:
            values = beam_normalised(values, beam)
        cell_ij, point_cell, counts, features = cell_features(world_xyz, values, cfg)
        region = self.segment_cells(cell_ij, counts, features)
        flat = self._flat_index(cell_ij, create=True)
        cell_id = self._ids_by_vote(region, counts, flat)
        self._last_seen[np.unique(cell_id)] = self.frames
        return cell_id[point_cell].astype(np.uint32)

    def segment_cells(self, cell_ij: np.ndarray, counts: np.ndarray, features: np.ndarray) -> np.ndarray:
        """Region index (0..R-1) of each cell of one frame: graph merge, merge of regions by their mean
        features, strips along borders dissolved (module docstring, step 3)."""
        cfg = self.config
        a, b, length, weight, scales = self._graph(cell_ij, features)
        order = np.argsort(weight.astype(np.float32))  # deterministic; ties in any fixed order
        roots = graph_merge(len(cell_ij), a[order], b[order], weight[order], counts, cfg.merge_scale,
                            float(cfg.min_region_points), cfg.small_region_max_weight)
        _, region = np.unique(roots, return_inverse=True)
        if cfg.region_merge_rounds and region.max() > 0:
            region = self._merge_regions(region, a, b, features, counts, scales)
        if cfg.strip_passes:
            adjacent = length <= 1.5 * cfg.cell_size_m  # the 8-neighbourhood
            region = self._dissolve_strips(region, a[adjacent], b[adjacent], features, scales)
        return region

    def _ids_by_vote(self, region: np.ndarray, counts: np.ndarray, flat: np.ndarray) -> np.ndarray:
        """Ids of this frame's cells, and the cells' memory updated.

        Each cell remembers an id and how firmly it holds it (a majority vote over the frames, Boyer-Moore
        style: +1 when a frame gives it the same id, -1 otherwise; another id takes over at 0). A region
        of this frame takes the id its cells hold most (weighted by points and firmness); an id goes to
        one region per frame only, unless it holds ``shared_id_share`` of another region's weight too
        (one surface cut in two this frame). So a frame whose regions leak across a border cannot hand
        its error on: the cells keep their ids and the next frame's regions heal it; the first-seen id
        of a cell is not final (a far, sparse first look was often wrong). Regions with no known cell, or
        whose ids are all taken, get fresh ids."""
        cfg = self.config
        store, vote_store = self._id.reshape(-1), self._votes.reshape(-1)
        known = store[flat].astype(np.int64)
        votes = vote_store[flat].astype(np.int64)
        n_regions = int(region.max()) + 1
        region_id = np.zeros(n_regions, np.int64)
        voted = known > 0
        if voted.any():
            ceiling = cfg.max_regions + 1
            pairs, index = np.unique(region[voted] * ceiling + known[voted], return_inverse=True)
            weight = np.bincount(index, counts[voted] * votes[voted])
            owner = pairs // ceiling
            share = weight / np.maximum(np.bincount(owner, weight, n_regions)[owner], 1e-12)
            taken = np.zeros(ceiling, bool)
            for e in np.argsort(-weight, kind="stable").tolist():  # one pass over (region, id) pairs
                target, candidate = int(owner[e]), int(pairs[e] % ceiling)
                if region_id[target] == 0 and (not taken[candidate] or share[e] >= cfg.shared_id_share):
                    region_id[target] = candidate
                    taken[candidate] = True
        fresh = np.flatnonzero(region_id == 0)
        region_id[fresh] = self._new_ids(fresh.size, np.unique(known))
        cell_id = region_id[region]
        same = known == cell_id
        votes = np.where(same, np.minimum(votes + 1, cfg.vote_cap), votes - 1)
        takes_over = votes <= 0
        store[flat] = np.where(takes_over, cell_id, known).astype(np.uint16)
        vote_store[flat] = np.where(takes_over, 1, votes).astype(np.uint8)
        return cell_id

    def _graph(self, cell_ij: np.ndarray, features: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Edges from each cell to the first cell in each of ``directions`` directions within
        ``link_radius_m`` (the sparse rings far from the sensor still connect across, and near cells
        link to their 8-neighbourhood), their lengths (m) and weights, and the feature scales used."""
        cfg = self.config
        a, b, d = ray_edges(cell_ij, cfg.directions, max(1, int(np.ceil(cfg.link_radius_m / cfg.cell_size_m))))
        d = d * cfg.cell_size_m  # an edge found from both ends stays twice: the second copy is skipped
        scales = np.array([_spread(features[:, 0], INTENSITY_SPREAD_FLOOR) / max(cfg.intensity_weight, 1e-12),
                           _spread(features[:, 1], ROUGHNESS_SPREAD_FLOOR) / max(cfg.roughness_weight, 1e-12)])
        step = np.maximum(np.abs(features[a, 2] - features[b, 2]) - cfg.step_slope * d, 0.0)
        weight = (np.abs(features[a, 0] - features[b, 0]) / scales[0]
                  + np.abs(features[a, 1] - features[b, 1]) / scales[1]
                  + cfg.step_weight * step / cfg.step_scale_m)
        return a, b, d, weight, scales

    def _dissolve_strips(self, region: np.ndarray, a: np.ndarray, b: np.ndarray, features: np.ndarray,
                         scales: np.ndarray) -> np.ndarray:
        """Regions that are mostly border (at least ``strip_border_share`` of their cells touch another
        region) are the strips the window features smear along a border, not surfaces: each of their
        cells joins the adjacent non-strip region whose neighbouring cell it resembles most in its own
        intensity and height (a kerb's road side joins the road, its top the sidewalk). Outer cells
        first, ``strip_passes`` times."""
        cfg = self.config
        n_regions = int(region.max()) + 1
        border = np.zeros(len(region), bool)
        cross = region[a] != region[b]
        border[a[cross]] = True
        border[b[cross]] = True
        cells_in = np.bincount(region, minlength=n_regions)
        share = np.bincount(region, border, n_regions) / np.maximum(cells_in, 1)
        strip = share >= cfg.strip_border_share
        if not strip.any() or strip.all():
            return region
        out = region.copy()
        dissolving = strip[region]
        for _ in range(cfg.strip_passes):
            # candidate moves: a dissolving cell takes the region of an adjacent settled cell
            src = np.concatenate([a, b])
            dst = np.concatenate([b, a])
            ok = dissolving[src] & ~dissolving[dst]
            src, dst = src[ok], dst[ok]
            if src.size == 0:
                break
            cost = (np.abs(features[src, 3] - features[dst, 3]) / scales[0]
                    + cfg.step_weight * np.abs(features[src, 2] - features[dst, 2]) / cfg.step_scale_m)
            order = np.lexsort((cost, src))
            first = order[np.r_[True, np.diff(src[order]) != 0]]
            out[src[first]] = out[dst[first]]
            dissolving[src[first]] = False
        return out

    def _merge_regions(self, region: np.ndarray, a: np.ndarray, b: np.ndarray, features: np.ndarray,
                       counts: np.ndarray, scales: np.ndarray) -> np.ndarray:
        cfg = self.config
        n_regions = int(region.max()) + 1
        ra, rb = region[a], region[b]
        across = ra != rb
        if not across.any():
            return region
        keys = np.unique(np.minimum(ra[across], rb[across]) * n_regions + np.maximum(ra[across], rb[across]))
        pairs = np.stack([keys // n_regions, keys % n_regions], 1)
        sums = np.stack([np.bincount(region, features[:, f] * counts, n_regions) for f in (0, 1)], 1)
        mass = np.bincount(region, counts, n_regions).astype(np.float64)
        roots = region_merge(n_regions, pairs[:, 0].copy(), pairs[:, 1].copy(), sums, mass, scales,
                             cfg.region_merge_threshold, cfg.region_merge_rounds)
        _, merged = np.unique(roots, return_inverse=True)
        return merged[region]

    def ids_of(self, world_xyz: np.ndarray) -> np.ndarray:
        """Region ids of points (uint32, 0 where the cell is unknown), without adding them."""
        world_xyz = np.asarray(world_xyz, dtype=np.float64)
        if len(world_xyz) == 0 or not self._tile_slot:
            return np.zeros(len(world_xyz), dtype=np.uint32)
        cells = np.floor(world_xyz[:, :2] / self.config.cell_size_m).astype(np.int64)
        flat = self._flat_index(cells, create=False)
        out = np.zeros(len(world_xyz), dtype=np.uint32)
        known = flat >= 0
        out[known] = self._id.reshape(-1)[flat[known]]
        return out
