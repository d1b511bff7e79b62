"""Segmenters built from their config, one or many processes (SALT Appendix B; pure core, no rclpy).

``make_segmenter``: the backend of a config (``WatershedConfig`` or ``Sam2Config``). ``SegmenterPool`` /
``segment_parallel`` run several videos (cameras, chunks) on a process pool, one segmenter per worker
process, GPUs assigned round-robin (the paper's parallel SAM2 inference).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from salt_segmentation.prompts import FramePrompt
from salt_segmentation.sam2_backend import Sam2Config, Sam2Segmenter
from salt_segmentation.segmenter_base import Masks, Segmenter, SegmenterFrame
from salt_segmentation.watershed import WatershedConfig, WatershedSegmenter

__all__ = ["Job", "SegmenterConfig", "SegmenterPool", "make_segmenter", "segment_parallel"]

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
