"""SAM2 behind the segmenter interface (SALT Sec. 3.4, Appendix B; pure core, no rclpy).

``Sam2Segmenter``: the SAM2 video predictor of the PyPI ``sam2`` package (checkpoint and model config as
parameters; nothing is downloaded). Frames go to a temporary JPEG folder for ``init_state``, every prompt
is added with ``add_new_points_or_box`` (the 4D-consistent prompts give every frame its clicks, so a video
can be cut into chunks without losing ids), then ``propagate_in_video`` forward and, if asked, in reverse.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from salt_common.config import check_knobs, knob
from salt_segmentation.prompts import FramePrompt
from salt_segmentation.segmenter_base import Masks, SegmenterFrame, check_inputs

__all__ = ["Sam2CheckpointError", "Sam2Config", "Sam2Segmenter", "build_sam2_predictor", "check_checkpoint"]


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
        check_inputs(frames, prompts)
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
