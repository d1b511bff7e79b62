"""4D-consistent prompts (SALT Sec. 3.4, first paragraph; pure core).

At each keyframe the object voxels are clustered twice with DBSCAN: a *fine* level (small eps; the
paper's "high-density" clusters) and a *coarse* level (large eps; "low-density"). Every fine cluster
becomes one object with one sequence-wide id:

* positive prompt = the voxel of the fine cluster nearest its centroid (a point on the object, unlike the
  centroid itself, which may lie in free space inside a hollow shell);
* the fine cluster is matched to the coarse cluster holding most of its voxels; its negative prompts are
  the nearest voxels of the *other* coarse clusters near it (the neighbours the segmenter must not
  bleed into).

The prompts are 3D points in the keyframe's base frame. For every superframe of the keyframe's
neighbourhood they are moved with the odometry poses (``T_frame^-1 T_keyframe``) and projected into each
pseudo-camera; a prompt is kept only where it is visible: its depth along the optical axis matches the
rendered depth at its pixel (within a tolerance), so a prompt behind another surface is dropped instead
of clicking the occluder. One object id for the whole sequence is what makes the prompts 4D-consistent.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from salt_common.config import check_knobs, knob
from salt_segmentation import grid_dbscan
from salt_segmentation.label_space import IdAllocator
from salt_segmentation.voxel_graph import first_per_group, group_extents

NOISE = -1


@dataclass
class PromptConfig:
    fine_eps_m: float = knob(0.6, "fine DBSCAN eps, m", min_value=0.05, max_value=10.0)
    fine_min_samples: int = knob(30, "fine DBSCAN min_samples (points)", min_value=1, max_value=100000)
    coarse_eps_m: float = knob(1.2, "coarse DBSCAN eps, m", min_value=0.05, max_value=20.0)
    coarse_min_samples: int = knob(50, "coarse DBSCAN min_samples (points)", min_value=1, max_value=100000)
    weight_by_point_count: bool = knob(True, "DBSCAN weighs each voxel by its point count (given counts), so "
                                       "min_samples counts points as on the raw superframe; false: voxels")
    min_object_voxels: int = knob(1, "fine clusters smaller than this (voxels) give no prompt", min_value=1)
    face_fallbacks: bool = knob(True, "fallback positives: the member voxels nearest the centres of the cluster "
                                "box's 6 faces, tried in turn when the positive is hidden in a view (the voxel "
                                "nearest the centroid of a hollow shell often lies on its far side)")
    max_negatives: int = knob(3, "negatives per positive (from distinct neighbouring coarse clusters)", min_value=0)
    negative_radius_m: float = knob(3.0, "a coarse cluster is a neighbour when its nearest voxel is this close, m",
                                    min_value=0.0)
    depth_tolerance_m: float = knob(0.5, "visibility: |projected - rendered depth| <= this + rel * depth, m",
                                    min_value=0.0)
    depth_tolerance_rel: float = knob(0.02, "visibility: depth tolerance per metre of depth", min_value=0.0)
    search_radius_px: int = knob(1, "visibility is also accepted at a pixel this close (thin objects)",
                                 min_value=0, max_value=10)
    near_m: float = knob(0.05, "prompts nearer the camera than this are not projected, m", min_value=0.0)
    dbscan_n_jobs: int | None = None  # scikit-learn backend only
    dbscan_backend: str = knob("grid", "prompt clustering: 'grid' (numba, ~5x faster) or 'sklearn'; the same core "
                               "points, noise and numbering", choices=("grid", "sklearn"))
    # urban64 sim, 40 frames at 0.4 m: PQ 52.8 / LSTQ 54.4 against 52.1 / 56.9 exact
    dbscan_cell_m: float = knob(0.0, "> 0: DBSCAN on cells of this size (voxels merged, weights summed; ~6x faster "
                                "at 0.4 m on 0.2 m voxels), used only when smaller than fine_eps_m; 0 = on the "
                                "voxels", min_value=0.0)

    def validate(self) -> None:
        check_knobs(self)


@dataclass
class KeyframePrompts:
    """Prompts of one keyframe: P objects, each one positive and up to M negatives (padded)."""

    keyframe_index: int
    object_ids: np.ndarray  # (P,) uint32, sequence-wide
    positives: np.ndarray  # (P, 3) float64, keyframe base frame
    negatives: np.ndarray  # (P, M, 3) float64
    negative_valid: np.ndarray  # (P, M) bool
    positive_voxels: np.ndarray  # (P,) int64 voxel index of each positive in the keyframe
    candidates: np.ndarray = field(repr=False)  # (P, C, 3) positive candidates, [:, 0] = positives
    fine_labels: np.ndarray = field(repr=False)  # (V,) int64, NOISE = -1
    coarse_labels: np.ndarray = field(repr=False)  # (V,) int64

    def __len__(self) -> int:
        return int(self.object_ids.size)

    def positive_of(self) -> dict[int, np.ndarray]:
        return {int(i): p for i, p in zip(self.object_ids, self.positives, strict=True)}


@dataclass
class FramePrompt:
    """Prompt of one object in one pseudo-image: pixels as (x = column, y = row), SAM's point order."""

    object_id: int
    positive: np.ndarray  # (n, 2) int32
    negative: np.ndarray  # (m, 2) int32


@dataclass
class CameraView:
    """What the visibility test needs of a rendered pseudo-camera: intrinsics ``k`` (3x3), ``pose``
    (4x4 camera-in-base, optical frame z forward / x right / y down) and the rendered ``depth``
    (H, W) float32, 0 where empty."""

    k: np.ndarray
    pose: np.ndarray
    depth: np.ndarray


def _dbscan(centres: np.ndarray, eps: float, min_samples: int, weights: np.ndarray | None,
            n_jobs: int | None, backend: str = "grid") -> np.ndarray:
    if len(centres) == 0:
        return np.zeros(0, dtype=np.int64)
    if backend == "grid":  # same core points and noise as scikit-learn's, ~5x faster (grid_dbscan)
        return grid_dbscan.dbscan(centres, eps, min_samples, weights)
    from sklearn.cluster import DBSCAN  # only this backend needs scikit-learn (~0.8 s to import)

    model = DBSCAN(eps=eps, min_samples=min_samples, n_jobs=n_jobs)
    return model.fit_predict(centres, sample_weight=weights).astype(np.int64)


def bilevel_dbscan(centres: np.ndarray, config: PromptConfig, counts: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(fine, coarse) DBSCAN labels per voxel (NOISE = -1)."""
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    weights = None
    if config.weight_by_point_count and counts is not None:
        weights = np.asarray(counts, dtype=np.float64)
    if 0.0 < config.dbscan_cell_m < config.fine_eps_m and len(centres):
        cells, inverse = np.unique(np.floor(centres / config.dbscan_cell_m).astype(np.int64), axis=0,
                                   return_inverse=True)
        inverse = inverse.reshape(-1)
        mass = np.bincount(inverse, weights if weights is not None else None, minlength=len(cells))
        cell_centres = np.stack([np.bincount(inverse, centres[:, a], minlength=len(cells)) for a in range(3)], axis=1)
        cell_centres /= np.bincount(inverse, minlength=len(cells))[:, None]
        coarse_config = PromptConfig(**{**config.__dict__, "dbscan_cell_m": 0.0, "weight_by_point_count": True})
        fine, coarse = bilevel_dbscan(cell_centres, coarse_config, mass)
        return fine[inverse], coarse[inverse]
    fine = _dbscan(centres, config.fine_eps_m, config.fine_min_samples, weights, config.dbscan_n_jobs,
                   config.dbscan_backend)
    coarse = _dbscan(centres, config.coarse_eps_m, config.coarse_min_samples, weights, config.dbscan_n_jobs,
                     config.dbscan_backend)
    return fine, coarse


def make_keyframe_prompts(keyframe_index: int, centres: np.ndarray, allocator: IdAllocator,
                          config: PromptConfig | None = None, counts: np.ndarray | None = None) -> KeyframePrompts:
    """Bi-level DBSCAN prompts of one keyframe (voxel ``centres`` (V, 3) in its base frame)."""
    config = config or PromptConfig()
    config.validate()
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    fine, coarse = bilevel_dbscan(centres, config, counts)
    members = np.flatnonzero(fine >= 0)
    m = config.max_negatives
    n_fine = int(fine.max()) + 1 if members.size else 0
    sizes = np.bincount(fine[members], minlength=n_fine)
    keep_cluster = sizes >= config.min_object_voxels
    members = members[keep_cluster[fine[members]]]
    # compact the kept fine clusters to 0..P-1
    remap = np.cumsum(keep_cluster) - 1
    group = remap[fine[members]]
    n_obj = int(keep_cluster.sum())
    if n_obj == 0:
        empty3 = np.zeros((0, 3))
        return KeyframePrompts(keyframe_index, np.zeros(0, np.uint32), empty3, np.zeros((0, m, 3)),
                               np.zeros((0, m), bool), np.zeros(0, np.int64), np.zeros((0, 1, 3)), fine, coarse)

    # Positive: the member voxel nearest its cluster's centroid.
    pts = centres[members]
    size = np.bincount(group, minlength=n_obj).astype(np.float64)
    centroid = np.stack([np.bincount(group, pts[:, a], minlength=n_obj) for a in range(3)], axis=1) / size[:, None]
    dist = np.linalg.norm(pts - centroid[group], axis=1)
    positive_voxels = members[first_per_group(group, dist)]
    positives = centres[positive_voxels]

    # Match each fine cluster to the coarse cluster holding most of its voxels (NOISE if none).
    matched = np.full(n_obj, NOISE, dtype=np.int64)
    in_coarse = coarse[members] >= 0
    if in_coarse.any():
        pair, pair_count = np.unique(np.stack([group[in_coarse], coarse[members][in_coarse]]), axis=1,
                                     return_counts=True)
        best = first_per_group(pair[0], -pair_count)
        matched[pair[0, best]] = pair[1, best]

    negatives = np.zeros((n_obj, m, 3))
    negative_valid = np.zeros((n_obj, m), dtype=bool)
    if m > 0 and (coarse >= 0).any():
        negatives, negative_valid = _negatives(centres, coarse, positives, matched, config)

    candidates = positives[:, None, :]
    if config.face_fallbacks:
        lo, hi = group_extents(group, pts, n_obj)
        faces = []
        for axis in range(3):
            for bound in (lo, hi):
                target = centroid.copy()
                target[:, axis] = bound[:, axis]
                faces.append(pts[first_per_group(group, np.linalg.norm(pts - target[group], axis=1))])
        faces_arr = np.stack(faces, axis=1)  # (P, 6, 3)
        # try the faces nearest the centroid first
        order = np.argsort(np.linalg.norm(faces_arr - centroid[:, None], axis=2), axis=1, kind="stable")
        candidates = np.concatenate([candidates, np.take_along_axis(faces_arr, order[..., None], axis=1)], axis=1)

    object_ids = allocator.allocate(n_obj)
    return KeyframePrompts(keyframe_index, object_ids, positives, negatives, negative_valid,
                           positive_voxels.astype(np.int64), candidates, fine, coarse)


def _negatives(centres: np.ndarray, coarse: np.ndarray, positives: np.ndarray, matched: np.ndarray,
               config: PromptConfig) -> tuple[np.ndarray, np.ndarray]:
    """For each positive, the nearest voxel of each of the (up to M) nearest other coarse clusters within
    ``negative_radius_m``. One KD-tree per coarse cluster; a bounding-sphere test prunes the queries."""
    m, radius = config.max_negatives, config.negative_radius_m
    n_obj = len(positives)
    clustered = np.flatnonzero(coarse >= 0)
    labels = coarse[clustered]
    order = np.argsort(labels, kind="stable")
    clustered, labels = clustered[order], labels[order]
    n_coarse = int(labels.max()) + 1
    starts = np.searchsorted(labels, np.arange(n_coarse + 1))
    count = np.diff(starts).astype(np.float64)
    pts = centres[clustered]
    centre = np.stack([np.bincount(labels, pts[:, a], minlength=n_coarse) for a in range(3)], axis=1)
    centre /= np.maximum(count, 1.0)[:, None]
    _, reach = group_extents(labels, np.linalg.norm(pts - centre[labels], axis=1), n_coarse)
    reach = np.maximum(reach, 0.0)  # as np.maximum.at on zeros (a group without voxels reaches 0)
    # lower bound of the distance from each positive to each coarse cluster
    bound = np.linalg.norm(positives[:, None, :] - centre[None], axis=2) - reach[None]
    own = np.flatnonzero(matched >= 0)
    bound[own, matched[own]] = np.inf  # negatives come from the *other* coarse clusters
    trees: dict[int, cKDTree] = {}
    dist = np.full((n_obj, n_coarse), np.inf)
    nearest = np.zeros((n_obj, n_coarse), dtype=np.int64)
    for c in np.unique(np.nonzero(bound <= radius)[1]):
        rows = np.flatnonzero(bound[:, c] <= radius)
        tree = trees.setdefault(int(c), cKDTree(pts[starts[c]:starts[c + 1]]))
        d, i = tree.query(positives[rows], k=1)
        dist[rows, c] = d
        nearest[rows, c] = i + starts[c]
    dist[dist > radius] = np.inf
    if n_coarse < m:  # fewer clusters than negative slots: pad with "none"
        dist = np.pad(dist, ((0, 0), (0, m - n_coarse)), constant_values=np.inf)
        nearest = np.pad(nearest, ((0, 0), (0, m - n_coarse)))
    pick = np.argsort(dist, axis=1)[:, :m]
    picked_dist = np.take_along_axis(dist, pick, axis=1)
    valid = np.isfinite(picked_dist)
    negatives = np.zeros((n_obj, m, 3))
    negatives[valid] = pts[np.take_along_axis(nearest, pick, axis=1)[valid]]
    return negatives, valid


def keyframe_neighbourhood(keyframe_index: int, next_keyframe_index: int | None, extend_frames: int = 0,
                           last_frame: int | None = None) -> range:
    """Frames whose superframes receive a keyframe's prompts: from the keyframe up to (not including) the
    next keyframe, widened by ``extend_frames`` on both sides (an overlap between the neighbourhoods of
    consecutive keyframes gives 4D NMS common frames to compare ids in)."""
    start = max(0, keyframe_index - extend_frames)
    stop = keyframe_index + 1 if next_keyframe_index is None else next_keyframe_index
    stop += extend_frames
    if last_frame is not None:
        stop = min(stop, last_frame + 1)
    return range(start, stop)


def project_points(points_base: np.ndarray, camera: CameraView, config: PromptConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (x = column, y = row) int32 (N, 2) of base-frame points and whether each is visible: in front
    of the camera, inside the image and matching the rendered depth within the tolerance at its pixel or
    at a pixel within ``search_radius_px`` (then that pixel, the best depth match, is returned)."""
    pts = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
    depth = np.asarray(camera.depth, dtype=np.float32)
    height, width = depth.shape
    pose = np.asarray(camera.pose, dtype=np.float64)
    cam = (pts - pose[:3, 3]) @ pose[:3, :3]  # R^T (p - t), row vectors
    z = cam[:, 2]
    in_front = z > config.near_m
    safe_z = np.where(in_front, z, 1.0)
    k = np.asarray(camera.k, dtype=np.float64)
    u = (k[0, 0] * cam[:, 0] + k[0, 1] * cam[:, 1]) / safe_z + k[0, 2]
    v = k[1, 1] * cam[:, 1] / safe_z + k[1, 2]
    col = np.rint(np.where(in_front, u, -1e6)).clip(-1e6, 1e6).astype(np.int64)
    row = np.rint(np.where(in_front, v, -1e6)).clip(-1e6, 1e6).astype(np.int64)
    r = config.search_radius_px
    offsets = np.arange(-r, r + 1)
    d_row, d_col = (a.ravel() for a in np.meshgrid(offsets, offsets, indexing="ij"))
    # search the centre pixel first so that ties keep it
    centre_first = np.argsort(np.abs(d_row) + np.abs(d_col), kind="stable")
    d_row, d_col = d_row[centre_first], d_col[centre_first]
    rr = row[:, None] + d_row[None]
    cc = col[:, None] + d_col[None]
    inside = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width) & in_front[:, None]
    rendered = np.where(inside, depth[rr.clip(0, height - 1), cc.clip(0, width - 1)], 0.0)
    error = np.abs(rendered - z[:, None])
    tolerance = config.depth_tolerance_m + config.depth_tolerance_rel * np.abs(z)
    match = inside & (rendered > 0) & (error <= tolerance[:, None])
    error = np.where(match, error, np.inf)
    best = np.argmin(error, axis=1)
    visible = match[np.arange(len(pts)), best]
    pixels = np.stack([cc[np.arange(len(pts)), best], rr[np.arange(len(pts)), best]], axis=1)
    pixels[~visible] = -1
    return pixels.astype(np.int32), visible


def project_prompts(prompts: KeyframePrompts, keyframe_pose: np.ndarray, frame_pose: np.ndarray,
                    camera: CameraView, config: PromptConfig | None = None) -> list[FramePrompt]:
    """The keyframe's prompts in one pseudo-camera of one superframe (poses 4x4 base in odom).

    Objects whose positive is not visible get no prompt in this image; invisible negatives are dropped."""
    config = config or PromptConfig()
    n_obj, m = prompts.negative_valid.shape if len(prompts) else (0, 0)
    if n_obj == 0:
        return []
    # keyframe base -> frame base: T_frame^-1 T_keyframe
    relative = np.linalg.solve(np.asarray(frame_pose, dtype=np.float64), np.asarray(keyframe_pose, dtype=np.float64))
    n_cand = prompts.candidates.shape[1]
    stacked = np.concatenate([prompts.candidates.reshape(-1, 3), prompts.negatives.reshape(-1, 3)])
    moved = stacked @ relative[:3, :3].T + relative[:3, 3]
    pixels, visible = project_points(moved, camera, config)
    cand_px = pixels[:n_obj * n_cand].reshape(n_obj, n_cand, 2)
    cand_vis = visible[:n_obj * n_cand].reshape(n_obj, n_cand)
    first = np.argmax(cand_vis, axis=1)  # the first visible candidate (the positive itself when visible)
    pos_px = cand_px[np.arange(n_obj), first]
    pos_vis = cand_vis[np.arange(n_obj), first]
    neg_px = pixels[n_obj * n_cand:].reshape(n_obj, m, 2)
    neg_vis = visible[n_obj * n_cand:].reshape(n_obj, m) & prompts.negative_valid
    out = []
    for i in np.flatnonzero(pos_vis):
        out.append(FramePrompt(int(prompts.object_ids[i]), pos_px[i:i + 1].copy(), neg_px[i][neg_vis[i]].copy()))
    return out


def prompts_in_frame(keyframes: Sequence[tuple[KeyframePrompts, np.ndarray]], frame_pose: np.ndarray
                     ) -> dict[int, np.ndarray]:
    """Object id -> its positive prompt moved into this frame's base frame (for bleeding reduction)."""
    out: dict[int, np.ndarray] = {}
    for prompts, pose in keyframes:
        if len(prompts) == 0:
            continue
        relative = np.linalg.solve(np.asarray(frame_pose, dtype=np.float64), np.asarray(pose, dtype=np.float64))
        moved = prompts.positives @ relative[:3, :3].T + relative[:3, 3]
        out.update({int(i): p for i, p in zip(prompts.object_ids, moved, strict=True)})
    return out
