"""``salt train-metric --images DIR --out MODEL.pt``: train the deep-fast-clustering metric network
(``metric_net``) on any folder of frames (SA-V frames, or natural photos) and save weights and
cluster centres."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp"}


def load_images(folder: Path, limit: int | None = None) -> list[np.ndarray]:
    """RGB uint8 images found recursively under ``folder`` (sorted by path)."""
    import cv2

    paths = sorted(p for p in Path(folder).rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
    images = []
    for path in paths[:limit]:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is not None and min(img.shape[:2]) >= 32:
            images.append(img[..., ::-1].copy())
    return images


def main(argv: list[str] | None = None) -> int:
    from .metric_net import MetricConfig, random_crops, save_model, train_metric

    defaults = MetricConfig()
    parser = argparse.ArgumentParser(prog="salt train-metric", description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=Path, required=True, help="folder of frames (searched recursively)")
    parser.add_argument("--out", type=Path, required=True, help="output model file (.pt)")
    parser.add_argument("--crops-per-image", type=int, default=64)
    parser.add_argument("--max-images", type=int, default=None)
    parser.add_argument("--size", type=int, default=defaults.size)
    parser.add_argument("--clusters", type=int, default=defaults.clusters)
    parser.add_argument("--epochs-stage1", type=int, default=defaults.epochs_stage1)
    parser.add_argument("--epochs-stage2", type=int, default=defaults.epochs_stage2)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    args = parser.parse_args(argv)

    images = load_images(args.images, args.max_images)
    if not images:
        parser.error(f"no images (*.jpg, *.png, ...) under {args.images}")
    config = MetricConfig(size=args.size, clusters=args.clusters, epochs_stage1=args.epochs_stage1,
                          epochs_stage2=args.epochs_stage2, seed=args.seed)
    crops = random_crops(images, args.crops_per_image, config.size, config.seed)
    print(f"{len(images)} images -> {len(crops)} crops of {config.size}x{config.size}")
    net, centres, _ = train_metric(crops, config)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_model(args.out, net, centres, config)
    print(f"saved {args.out} ({args.out.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
