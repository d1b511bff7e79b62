"""Promptable segmenters behind one interface (SALT Sec. 3.4 and Appendix B; pure core, no rclpy).

``segment(frames, prompts)``: the frames of one pseudo-camera (a video, in frame order) and, per frame,
the prompts of that frame (``FramePrompt``: object id, positive and negative pixels) -> per frame a dict
``{object_id: bool mask (H, W)}``. Masks of different objects may overlap; fusion resolves that in 3D.

Backends:

* ``WatershedSegmenter`` (default, weights-free): marker-based watershed (``cv2.watershed``) over the
  pseudo-image, seeded by the prompts. LiDAR gaps are filled first (morphological closing of the valid
  mask, nearest-valid fill of depth and colour, median blur); the flooding image carries the pseudo-colour
  and a depth-discontinuity barrier, and each mask is further cut to the depth-connected region of its
  seeds, so objects do not bleed across depth edges. Masks are restricted to valid (rendered) pixels.
* ``Sam2Segmenter``: the SAM2 video predictor of the PyPI ``sam2`` package (checkpoint and model config as
  parameters; nothing is downloaded). Frames go to a temporary JPEG folder for ``init_state``, every
  prompt is added with ``add_new_points_or_box`` (the 4D-consistent prompts give every frame its clicks,
  so a video can be cut into chunks without losing ids), then ``propagate_in_video`` forward and, if asked,
  in reverse.

``segment_parallel`` runs several videos (cameras, chunks) on a process pool, one segmenter per worker
process, GPUs assigned round-robin (the paper's parallel SAM2 inference, Appendix B).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from salt_common.config import check_knobs, knob
from salt_common.wire import NO_VOXEL
from salt_segmentation.prompts import FramePrompt
from salt_segmentation.watershed_kernels import draw_markers, prepare_watershed, seed_mask_pixels

BACKGROUND = 1  # watershed marker label of empty space and negative clicks; objects are 2..


@dataclass
class SegmenterFrame:
    """One pseudo-image: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 (0 = empty) and the per-pixel
    ``voxel_index`` (H, W) uint32 (``NO_VOXEL`` = empty; optional, depth alone decides validity)."""

    rgb: np.ndarray
    depth: np.ndarray
    voxel_index: np.ndarray | None = None

    @property
    def valid(self) -> np.ndarray:
        if self.voxel_index is not None:
            return np.asarray(self.voxel_index) != NO_VOXEL
        return np.asarray(self.depth) > 0


Masks = dict[int, np.ndarray]


class PixelMask(np.ndarray):
    """A boolean mask (H, W) that also carries its pixels as sorted flat indices, so a consumer that
    only needs the pixels (unprojection: ~40 masks x 8 images per frame) reads those instead of
    scanning the whole image per mask. Any array derived from it (a slice, ``mask & other``) is a
    plain mask again: ``pixels`` is None there."""

    pixels: np.ndarray | None

    @classmethod
    def from_pixels(cls, shape: tuple[int, int], pixels: np.ndarray) -> PixelMask:
        mask = np.zeros(shape, dtype=bool)
        mask.ravel()[pixels] = True
        out = mask.view(cls)
        out.pixels = pixels
        return out

    def __array_finalize__(self, obj: object) -> None:
        self.pixels = None


@dataclass(frozen=True)
class SparseMask:
    """A mask as its pixels only: ``shape`` (H, W) and sorted flat ``pixels``. ``dense()`` (or
    ``np.asarray``) gives the boolean image, a ``PixelMask`` that keeps the pixels."""

    shape: tuple[int, int]
    pixels: np.ndarray

    def dense(self) -> PixelMask:
        return PixelMask.from_pixels(self.shape, self.pixels)

    def __array__(self, dtype: object = None, copy: object = None) -> np.ndarray:
        mask = np.asarray(self.dense())
        return mask if dtype is None else mask.astype(dtype)


def mask_pixels(mask: np.ndarray | SparseMask) -> np.ndarray:
    """Flat indices of a mask's pixels in raster order (what ``index[mask]`` visits)."""
    pixels = getattr(mask, "pixels", None)
    return pixels if pixels is not None else np.flatnonzero(np.asarray(mask, dtype=bool))


class Segmenter(Protocol):
    def segment(self, frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]) -> list[Masks]:
        ...


def _check_inputs(frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]) -> None:
    if len(frames) != len(prompts):
        raise ValueError(f"{len(frames)} frames but prompts for {len(prompts)} frames")
    for index, frame in enumerate(frames):
        rgb = np.asarray(frame.rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"frame {index}: rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
        if np.asarray(frame.depth).shape != rgb.shape[:2]:
            raise ValueError(f"frame {index}: depth {np.asarray(frame.depth).shape} != image {rgb.shape[:2]}")
        if frame.voxel_index is not None and np.asarray(frame.voxel_index).shape != rgb.shape[:2]:
            raise ValueError(f"frame {index}: voxel_index shape != image {rgb.shape[:2]}")


def masks_to_id_image(masks: Masks, shape: tuple[int, int]) -> np.ndarray:
    """One id image (SegmentMasks.object_ids): where masks overlap, the smaller mask wins (it is the more
    specific one; a larger duplicate usually holds it)."""
    out = np.zeros(shape, dtype=np.uint32)
    for object_id, mask in sorted(masks.items(), key=lambda item: -int(item[1].sum())):
        out[mask] = object_id
    return out


# --------------------------------------------------------------------------------------------------
# Weights-free default: marker-based watershed


@dataclass
class WatershedConfig:
    close_px: int = knob(5, "closing kernel over the valid mask: LiDAR gaps narrower than this (px) are filled",
                         min_value=0, max_value=101)
    median_px: int = knob(5, "median blur of the gap-filled colour image (0 or 1 = off, else odd in [3, 31])",
                          min_value=0, max_value=31)
    depth_edge_abs_m: float = knob(0.5, "neighbours whose depths differ by > abs + rel * depth are a depth "
                                   "discontinuity: abs, m", min_value=0.0)
    depth_edge_rel: float = knob(0.05, "depth discontinuity: rel (per metre of depth)", min_value=0.0)
    seed_radius_px: int = knob(2, "prompts become discs of this radius in the marker image", min_value=0,
                               max_value=50)
    cut_at_depth_edges: bool = knob(True, "keep only the depth-connected region of a mask's seeds")
    min_mask_px: int = knob(1, "smaller masks are dropped", min_value=1)

    def validate(self) -> None:
        check_knobs(self)
        if self.median_px not in (0, 1) and (self.median_px % 2 == 0 or self.median_px < 3):
            raise ValueError(f"median_px={self.median_px!r}: must be 0, 1 or odd in [3, 31]")


def fill_gaps(rgb: np.ndarray, depth: np.ndarray, valid: np.ndarray, close_px: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(filled region, depth, rgb): the valid mask closed with a ``close_px`` ellipse; inside it, empty
    pixels take depth and colour of their nearest valid pixel. The nearest pixel comes from OpenCV's
    labelled distance transform (5x5 chamfer, ~4x faster than scipy's exact one; the gaps are a few
    pixels wide, where the two agree up to ties)."""
    region = _closed_region(valid, close_px)
    depth_f = np.where(valid, depth, 0.0).astype(np.float32)
    rgb_f = np.where(valid[..., None], rgb, 0).astype(np.uint8)
    gaps = np.flatnonzero(region & ~valid)
    if not valid.any() or not len(gaps):
        return region, depth_f, rgb_f
    nearest = np.flatnonzero(valid.ravel())[_nearest_valid_labels(valid).ravel()[gaps] - 1]
    depth_f.ravel()[gaps] = np.asarray(depth, dtype=np.float32).ravel()[nearest]
    rgb_f.reshape(-1, rgb_f.shape[-1])[gaps] = np.asarray(rgb).reshape(-1, rgb.shape[-1])[nearest]
    return region, depth_f, rgb_f


def _closed_region(valid: np.ndarray, close_px: int) -> np.ndarray:
    """The valid mask closed with a ``close_px`` ellipse (LiDAR gaps narrower than that filled)."""
    region = valid.copy()
    if close_px >= 2 and valid.any():
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_px, close_px))
        region |= cv2.morphologyEx(valid.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
    return region


def _nearest_valid_labels(valid: np.ndarray) -> np.ndarray:
    """Per pixel, the 1-based raster rank of its nearest valid pixel (OpenCV's DIST_LABEL_PIXEL: the
    zero pixels of the input are the features, numbered 1.. in raster order)."""
    _, labels = cv2.distanceTransformWithLabels((~valid).astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    return labels


def depth_edges(depth: np.ndarray, region: np.ndarray, abs_m: float, rel: float) -> np.ndarray:
    """Pixels on the *far* side of a depth discontinuity with a 4-neighbour (the near side keeps its
    pixels, so a thin occluder in front is not erased), and region pixels next to empty space."""
    edge = np.zeros(depth.shape, dtype=bool)
    # (first, second) neighbour pairs as views: rows r / r + 1, then columns c / c + 1
    for a, b, both, edge_a, edge_b in (
            (depth[:-1], depth[1:], region[:-1] & region[1:], edge[:-1], edge[1:]),
            (depth[:, :-1], depth[:, 1:], region[:, :-1] & region[:, 1:], edge[:, :-1], edge[:, 1:])):
        jump = both & (np.abs(a - b) > abs_m + rel * np.minimum(a, b))
        edge_a |= jump & (a > b)
        edge_b |= jump & (b > a)
    return edge


def prepare_frame(rgb: np.ndarray, depth: np.ndarray, valid: np.ndarray, config: WatershedConfig,
                  backend: str = "numba") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(region, gap-filled rgb, barrier, cut, markers) of one frame: the filled region (``fill_gaps``),
    barrier 255 at depth edges (``depth_edges``) and outside the region, cut = region minus edges as
    uint8 (its 4-connected parts are the depth-connected surfaces), markers = BACKGROUND outside the
    region. ``backend`` "numba" (one compiled pass, ``watershed_kernels``) or "numpy" (the reference):
    identical results."""
    if backend == "numpy":
        region, depth_f, rgb_f = fill_gaps(rgb, depth, valid, config.close_px)
        edge = depth_edges(depth_f, region, config.depth_edge_abs_m, config.depth_edge_rel)
        barrier = np.where(edge | ~region, 255, 0).astype(np.uint8)
        markers = np.where(region, 0, BACKGROUND).astype(np.int32)
        return region, rgb_f, barrier, (region & ~edge).astype(np.uint8), markers
    if backend != "numba":
        raise ValueError(f"backend={backend!r}: must be 'numba' or 'numpy'")
    region = _closed_region(valid, config.close_px)
    # no gap pixel reads the labels when there is no gap: skip the distance transform then
    nearest_label = _nearest_valid_labels(valid) if (region & ~valid).any() else np.zeros(valid.shape, np.int32)
    _, rgb_f, barrier, cut, markers = prepare_watershed(
        np.ascontiguousarray(rgb), np.ascontiguousarray(depth, dtype=np.float32), valid, region, nearest_label,
        config.depth_edge_abs_m, config.depth_edge_rel, BACKGROUND)
    return region, rgb_f, barrier, cut, markers


def _sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique`` by one sort (the union of an object's mask pieces): numpy's hash-based unique
    costs ~50 us a call more on small arrays."""
    values = np.sort(values, axis=None)
    if values.size < 2:
        return values
    keep = np.empty(values.size, dtype=bool)
    keep[0] = True
    np.not_equal(values[1:], values[:-1], out=keep[1:])
    return values[keep]


def _is_sorted(values: np.ndarray) -> bool:
    return values.size < 2 or bool((values[1:] > values[:-1]).all())


def _disc_offsets(radius: int) -> tuple[np.ndarray, np.ndarray]:
    r = np.arange(-radius, radius + 1)
    dr, dc = np.meshgrid(r, r, indexing="ij")
    inside = dr**2 + dc**2 <= radius**2
    return dr[inside], dc[inside]


class WatershedSegmenter:
    """Marker-based watershed, per frame (no temporal model: the 4D-consistent prompts carry the ids)."""

    def __init__(self, config: WatershedConfig | None = None):
        self.config = config or WatershedConfig()
        self.config.validate()

    def segment(self, frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]) -> list[Masks]:
        return [{object_id: mask.dense() for object_id, mask in masks.items()}
                for masks in self.segment_sparse(frames, prompts)]

    def segment_sparse(self, frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]
                       ) -> list[dict[int, SparseMask]]:
        """``segment`` with each mask as its pixels (``SparseMask``): what unprojection reads, without
        a full boolean image per object (~370 per superframe)."""
        _check_inputs(frames, prompts)
        return [self.segment_frame_sparse(frame, frame_prompts)
                for frame, frame_prompts in zip(frames, prompts, strict=True)]

    def segment_frame(self, frame: SegmenterFrame, prompts: Sequence[FramePrompt]) -> Masks:
        return {object_id: mask.dense() for object_id, mask in self.segment_frame_sparse(frame, prompts).items()}

    def segment_frame_sparse(self, frame: SegmenterFrame, prompts: Sequence[FramePrompt]) -> dict[int, SparseMask]:
        cfg = self.config
        rgb = np.asarray(frame.rgb, dtype=np.uint8)
        depth = np.asarray(frame.depth, dtype=np.float32)
        valid = frame.valid & (depth > 0)
        height, width = depth.shape
        if not prompts or not valid.any():
            return {}
        region, rgb_f, barrier, cut, markers = prepare_frame(rgb, depth, valid, cfg)
        # Flooding image: cv2.watershed floods by the largest channel difference between neighbours, so a
        # 255 step at depth edges and at empty space makes them the last pixels any basin crosses.
        if cfg.median_px >= 3:
            rgb_f = cv2.medianBlur(rgb_f, cfg.median_px)
        image = cv2.merge([cv2.cvtColor(rgb_f, cv2.COLOR_RGB2GRAY), barrier, barrier])
        dr, dc = _disc_offsets(cfg.seed_radius_px)
        negatives = [np.asarray(p.negative, dtype=np.int64).reshape(-1, 2) for p in prompts]
        positives = [np.asarray(p.positive, dtype=np.int64).reshape(-1, 2) for p in prompts]
        positive_starts = np.zeros(len(prompts) + 1, dtype=np.int64)
        np.cumsum([len(p) for p in positives], out=positive_starts[1:])
        seed_prompt, seed_starts, seed_rows, seed_cols = draw_markers(
            markers, np.ascontiguousarray(region), np.concatenate(negatives), np.concatenate(positives),
            positive_starts, dr.astype(np.int64), dc.astype(np.int64), BACKGROUND)
        if not seed_prompt.size:
            return {}
        basins = cv2.watershed(image, markers)
        # watershed lines (-1) between two basins: give them to a neighbouring basin (3x3 max)
        lines = basins == -1
        if lines.any():  # basin ids are small integers: exact in float32, which OpenCV dilates fast
            grown = cv2.dilate(basins.astype(np.float32), np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
            basins = np.where(lines, grown.astype(np.int32), basins)

        if cfg.cut_at_depth_edges:
            # 4-connected parts (ndimage.label's default); the numbering does not matter, only the sets
            n_parts, parts = cv2.connectedComponents(cut, connectivity=4)
            n_parts -= 1  # label 0 is the background
        else:
            parts, n_parts = region.astype(np.int32), 1
        # An object's mask: the basins its seeds ended in (a duplicate prompt whose marker another
        # overwrote gets that one's mask: 3D / 4D NMS see the duplicate), cut to the depth-connected
        # parts holding its seeds; all seeds in one compiled pass (watershed_kernels.seed_mask_pixels).
        pixels, starts = seed_mask_pixels(
            np.ascontiguousarray(basins, dtype=np.int32), np.ascontiguousarray(parts, dtype=np.int32),
            np.ascontiguousarray(valid), int(n_parts), seed_starts, seed_rows, seed_cols, int(cfg.min_mask_px),
            BACKGROUND)
        pixels_of: dict[int, list[np.ndarray]] = {}
        for s, p in enumerate(seed_prompt):
            if starts[s + 1] > starts[s]:
                pixels_of.setdefault(int(prompts[p].object_id), []).append(pixels[starts[s]:starts[s + 1]])
        # one basin's pixels are in raster order already; several basins (or seeds) need a sort
        return {object_id: SparseMask((height, width), pieces[0] if len(pieces) == 1 and _is_sorted(pieces[0])
                                      else _sorted_unique(np.concatenate(pieces)))
                for object_id, pieces in pixels_of.items()}


# --------------------------------------------------------------------------------------------------
# SAM2 video predictor


class Sam2CheckpointError(RuntimeError):
    """The SAM2 checkpoint is missing, unreadable or does not match the model config."""


@dataclass
class Sam2Config:
    checkpoint: str = knob("", "SAM2 / SAM2.1 checkpoint (.pt) for backend 'sam2' (required unless "
                           "allow_random_weights)")
    model_config: str = knob("configs/sam2.1/sam2.1_hiera_t.yaml", "SAM2 model config: name inside the sam2 "
                             "package, or a .yaml path")
    device: str = knob("cuda", "torch device for SAM2: cuda, cuda:N or cpu")
    devices: str = knob("", "SAM2 workers' devices, comma-separated and taken round-robin (e.g. 'cuda:0,cuda:1' "
                        "with workers 4); empty = device for every worker")
    bf16: bool = knob(True, "bfloat16 autocast where the device supports it (needed on CPU for reverse tracking)")
    chunk_frames: int = knob(0, "frames per video state (0 = all frames of a batch at once); bounds memory on long "
                             "batches", min_value=0, max_value=100000)
    offload_video_to_cpu: bool = knob(False, "keep the video frames in host memory (long videos)")
    offload_state_to_cpu: bool = knob(False, "keep the inference state in host memory (long videos)")
    async_loading_frames: bool = knob(False, "load the video frames in the background")
    reverse: bool = knob(False, "also propagate backwards from each prompt (masks: max of both directions' logits)")
    image_size_px: int = knob(0, "model input size (a multiple of 16, >= 64; 0 = the model's, 1024)", min_value=0,
                              max_value=4096)
    fill_hole_area: int | None = None  # None: keep the model's; 0 avoids the missing-_C-extension path
    mask_threshold: float = knob(0.0, "mask logits above this are the mask", min_value=-1e12, max_value=1e12)
    jpeg_quality: int = knob(95, "JPEG quality of the frames handed to SAM2", min_value=1, max_value=100)
    allow_random_weights: bool = knob(False, "SAM2 without a checkpoint, randomly initialised: plumbing tests only, "
                                      "the masks mean nothing")
    hydra_overrides: list[str] = field(default_factory=list)

    @property
    def device_list(self) -> tuple[str, ...]:
        """``devices`` split at the commas."""
        return tuple(d.strip() for d in self.devices.split(",") if d.strip())

    def validate(self) -> None:
        check_knobs(self)
        if self.image_size_px and (self.image_size_px < 64 or self.image_size_px % 16):
            raise ValueError(f"image_size_px={self.image_size_px!r}: must be 0 or a multiple of 16, >= 64")


def check_checkpoint(path: str | None, allow_random_weights: bool = False) -> Path | None:
    """The checkpoint path, validated before any model is built; raises ``Sam2CheckpointError`` with the
    reason (missing path, not a file, empty) so a misconfigured run fails at start-up with a clear message."""
    if path is None or str(path) == "":
        if allow_random_weights:
            return None
        raise Sam2CheckpointError(
            "SAM2 backend: no checkpoint given. Set the checkpoint parameter to a SAM2/SAM2.1 .pt file "
            "(e.g. sam2.1_hiera_tiny.pt from the SAM2 release; nothing is downloaded here) together with the "
            "matching model config, or use the weights-free watershed backend.")
    checkpoint = Path(path).expanduser()
    if not checkpoint.exists():
        raise Sam2CheckpointError(f"SAM2 checkpoint {str(checkpoint)!r} does not exist")
    if not checkpoint.is_file():
        raise Sam2CheckpointError(f"SAM2 checkpoint {str(checkpoint)!r} is not a file")
    if checkpoint.stat().st_size == 0:
        raise Sam2CheckpointError(f"SAM2 checkpoint {str(checkpoint)!r} is empty")
    return checkpoint


def build_sam2_predictor(config: Sam2Config) -> Any:
    """Build the SAM2 video predictor. The checkpoint is checked and read before the model is built, so a
    bad path or file fails fast with ``Sam2CheckpointError``; a config/checkpoint mismatch too."""
    config.validate()
    checkpoint = check_checkpoint(config.checkpoint, config.allow_random_weights)
    try:
        import torch  # noqa: F401
        from sam2.build_sam import build_sam2_video_predictor
    except ImportError as error:  # pragma: no cover - the venv has them
        raise RuntimeError(f"SAM2 backend needs torch and the sam2 package: {error}") from error
    state = _read_checkpoint(checkpoint) if checkpoint is not None else None
    overrides = list(config.hydra_overrides)
    if config.image_size_px:
        overrides.append(f"++model.image_size={int(config.image_size_px)}")
    name = config.model_config
    try:
        if Path(name).suffix in (".yaml", ".yml") and Path(name).is_file() and not name.startswith("configs/"):
            predictor = _build_from_yaml(name, overrides)
        else:
            predictor = build_sam2_video_predictor(name, ckpt_path=None, device="cpu",
                                                   hydra_overrides_extra=overrides)
    except Exception as error:
        raise ValueError(f"SAM2 model config {name!r} could not be loaded ({type(error).__name__}: {error}); "
                         "use a config name inside the sam2 package such as "
                         "'configs/sam2.1/sam2.1_hiera_t.yaml' or a .yaml file path") from error
    if state is not None:
        _load_weights(predictor, state, str(checkpoint), name)
    return _finish_predictor(predictor, config)


def _build_from_yaml(path: str, overrides: list[str]) -> Any:
    """A config file of one's own (Hydra's compose only takes names inside the package)."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(path)
    cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist([o.lstrip("+") for o in overrides]))
    cfg.model._target_ = "sam2.sam2_video_predictor.SAM2VideoPredictor"
    OmegaConf.resolve(cfg)
    return instantiate(cfg.model, _recursive_=True)


def _read_checkpoint(checkpoint: Path) -> dict[str, Any]:
    import torch

    try:
        state = torch.load(str(checkpoint), map_location="cpu", weights_only=True)
    except Exception as error:
        raise Sam2CheckpointError(f"SAM2 checkpoint {str(checkpoint)!r} is not a readable torch file "
                                  f"({type(error).__name__}: {str(error)[:200]})") from error
    if not isinstance(state, dict) or "model" not in state:
        raise Sam2CheckpointError(f"SAM2 checkpoint {str(checkpoint)!r} has no 'model' state dict "
                                  "(is it a SAM2 release checkpoint?)")
    return state["model"]


def _load_weights(predictor: Any, weights: dict[str, Any], checkpoint: str, config_name: str) -> None:
    missing, unexpected = predictor.load_state_dict(weights, strict=False)
    if missing or unexpected:
        raise Sam2CheckpointError(
            f"SAM2 checkpoint {checkpoint!r} does not match model config {config_name!r}: "
            f"{len(missing)} missing keys (e.g. {list(missing)[:3]}), {len(unexpected)} unexpected "
            f"(e.g. {list(unexpected)[:3]}); pick the config of the checkpoint's model size")


def _finish_predictor(predictor: Any, config: Sam2Config) -> Any:
    predictor = predictor.to(config.device)
    predictor.eval()
    if config.fill_hole_area is not None:
        predictor.fill_hole_area = int(config.fill_hole_area)
    return predictor


def _autocast(device: str, enabled: bool) -> contextlib.AbstractContextManager:
    import torch

    device_type = "cuda" if device.startswith("cuda") else "cpu"
    if not enabled:
        return contextlib.nullcontext()
    if device_type == "cuda" and not torch.cuda.is_bf16_supported():
        return contextlib.nullcontext()
    return torch.autocast(device_type, dtype=torch.bfloat16)


def _chunks(n: int, size: int) -> Iterator[range]:
    size = n if size <= 0 else size
    for start in range(0, n, max(size, 1)):
        yield range(start, min(start + size, n))


class Sam2Segmenter:
    """SAM2 video predictor behind the segmenter interface (see module docstring)."""

    def __init__(self, config: Sam2Config, predictor: Any | None = None):
        config.validate()
        self.config = config
        self.predictor = predictor if predictor is not None else build_sam2_predictor(config)

    def segment(self, frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]) -> list[Masks]:
        _check_inputs(frames, prompts)
        out: list[Masks] = [{} for _ in frames]
        for chunk in _chunks(len(frames), self.config.chunk_frames):
            if not any(prompts[i] for i in chunk):
                continue
            for offset, masks in self._segment_chunk([frames[i] for i in chunk], [prompts[i] for i in chunk]).items():
                out[chunk.start + offset] = masks
        return out

    def _segment_chunk(self, frames: Sequence[SegmenterFrame], prompts: Sequence[Sequence[FramePrompt]]
                       ) -> dict[int, Masks]:
        import torch

        cfg = self.config
        predictor = self.predictor
        logits: dict[int, dict[int, np.ndarray]] = {}
        with tempfile.TemporaryDirectory(prefix="salt_sam2_") as folder, torch.inference_mode(), \
                _autocast(cfg.device, cfg.bf16):
            for index, frame in enumerate(frames):
                # init_state reads "<integer>.jpg" files in numeric order
                bgr = cv2.cvtColor(np.asarray(frame.rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR)
                if not cv2.imwrite(os.path.join(folder, f"{index:05d}.jpg"), bgr,
                                   [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality]):
                    raise OSError(f"could not write frame {index} to {folder}")
            state = predictor.init_state(video_path=folder, offload_video_to_cpu=cfg.offload_video_to_cpu,
                                         offload_state_to_cpu=cfg.offload_state_to_cpu,
                                         async_loading_frames=cfg.async_loading_frames)
            try:
                prompted: list[int] = []
                for index, frame_prompts in enumerate(prompts):
                    for prompt in frame_prompts:
                        positive = np.asarray(prompt.positive, dtype=np.float32).reshape(-1, 2)
                        negative = np.asarray(prompt.negative, dtype=np.float32).reshape(-1, 2)
                        if len(positive) == 0:
                            continue
                        points = np.concatenate([positive, negative])
                        labels = np.concatenate([np.ones(len(positive), np.int32), np.zeros(len(negative), np.int32)])
                        predictor.add_new_points_or_box(state, frame_idx=index, obj_id=int(prompt.object_id),
                                                        points=points, labels=labels)
                        prompted.append(index)
                if not prompted:
                    return {}
                # forward from the first prompted frame; reverse from the last one back to frame 0
                directions = [(False, min(prompted))] + ([(True, max(prompted))] if cfg.reverse else [])
                for reverse, start in directions:
                    for frame_idx, obj_ids, mask_logits in predictor.propagate_in_video(
                            state, start_frame_idx=start, reverse=reverse):
                        scores = mask_logits[:, 0].float().cpu().numpy()
                        per_frame = logits.setdefault(int(frame_idx), {})
                        for object_id, score in zip(obj_ids, scores, strict=True):
                            previous = per_frame.get(int(object_id))
                            per_frame[int(object_id)] = score if previous is None else np.maximum(previous, score)
            finally:
                predictor.reset_state(state)
                del state
        out: dict[int, Masks] = {}
        for index, per_frame in logits.items():
            valid = frames[index].valid
            masks = {oid: (score > cfg.mask_threshold) & valid for oid, score in per_frame.items()}
            out[index] = {oid: m for oid, m in masks.items() if m.any()}
        return out


# --------------------------------------------------------------------------------------------------
# Factory and process pool

SegmenterConfig = WatershedConfig | Sam2Config


def make_segmenter(config: SegmenterConfig | None = None) -> Segmenter:
    if config is None or isinstance(config, WatershedConfig):
        return WatershedSegmenter(config)
    if isinstance(config, Sam2Config):
        return Sam2Segmenter(config)
    raise TypeError(f"unknown segmenter config {type(config).__name__}")


_WORKER: dict[str, Any] = {}


def _worker_init(config: SegmenterConfig, devices: Sequence[str], counter: Any) -> None:
    with counter.get_lock():
        rank = counter.value
        counter.value += 1
    if isinstance(config, Sam2Config) and devices:
        config = replace(config, device=devices[rank % len(devices)])
    _WORKER["segmenter"] = make_segmenter(config)


def _worker_run(job: tuple[Sequence[SegmenterFrame], Sequence[Sequence[FramePrompt]]]) -> list[Masks]:
    return _WORKER["segmenter"].segment(*job)


Job = tuple[Sequence[SegmenterFrame], Sequence[Sequence[FramePrompt]]]


class SegmenterPool:
    """A persistent pool of worker processes (spawned: safe with CUDA), each holding its own segmenter (a
    SAM2 model is built once per worker, not per call); SAM2 workers take ``devices`` round-robin, e.g.
    ["cuda:0", "cuda:1"]. ``workers <= 1`` runs in this process. Use as a context manager or ``close()``."""

    def __init__(self, config: SegmenterConfig | None = None, workers: int = 1, devices: Sequence[str] = ()):
        self.config = config or WatershedConfig()
        self.workers = int(workers)
        self._local: Segmenter | None = None
        self._pool: Any = None
        if self.workers <= 1:
            self._local = make_segmenter(self.config)
        else:
            import multiprocessing as mp

            context = mp.get_context("spawn")
            counter = context.Value("i", 0)
            self._pool = context.Pool(processes=self.workers, initializer=_worker_init,
                                      initargs=(self.config, list(devices), counter))

    def map(self, jobs: Sequence[Job]) -> list[list[Masks]]:
        """Segment several videos (one per camera or chunk); results in job order."""
        if self._local is not None:
            return [self._local.segment(frames, prompts) for frames, prompts in jobs]
        return self._pool.map(_worker_run, list(jobs), chunksize=1)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None

    def __enter__(self) -> SegmenterPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def segment_parallel(config: SegmenterConfig | None, jobs: Sequence[Job], workers: int = 1,
                     devices: Sequence[str] = ()) -> list[list[Masks]]:
    """One-shot ``SegmenterPool``: segment ``jobs`` on ``workers`` processes and shut the pool down."""
    with SegmenterPool(config, min(workers, max(len(jobs), 1)), devices) as pool:
        return pool.map(jobs)
