"""PNG mosaics of a keyframe's pseudo-images for the run's report (pure core, no rclpy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["save_keyframe_picture"]


def save_keyframe_picture(pictures_dir: str | Path, frame_index: int, images: list[np.ndarray]) -> None:
    """All cameras of one keyframe in a 2-row mosaic, written atomically as
    ``pseudo_images_keyframe_<frame>.png``."""
    import cv2

    from salt_common.semantic_kitti import atomic_write_bytes

    columns = (len(images) + 1) // 2 if len(images) > 1 else 1
    blank = np.zeros_like(images[0])
    rows = [np.concatenate((images[r * columns:(r + 1) * columns] + [blank] * columns)[:columns], axis=1)
            for r in range((len(images) + columns - 1) // columns)]
    mosaic = np.concatenate(rows, axis=0)
    scale = min(1.0, 1600 / mosaic.shape[1])
    mosaic = cv2.resize(mosaic, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    ok, png = cv2.imencode(".png", cv2.cvtColor(mosaic, cv2.COLOR_RGB2BGR))
    if ok:
        atomic_write_bytes(f"{pictures_dir}/pseudo_images_keyframe_{frame_index:06d}.png", png.tobytes())
