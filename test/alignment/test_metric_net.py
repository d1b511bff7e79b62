"""Metric network (deep fast clustering): losses fall, natural images rank closer than noise/flat."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from salt_alignment.metric_net import (  # noqa: E402
    MetricConfig,
    MetricDistance,
    load_model,
    random_crops,
    save_model,
    spectrum_input,
    train_metric,
)
from salt_alignment.texture_distance import pink_noise_images  # noqa: E402

TINY = MetricConfig(size=32, widths=(4, 8, 16, 32), embedding=16, clusters=4, epochs_stage1=3,
                    epochs_stage2=3, batch_size=32)


@pytest.fixture(scope="module")
def trained() -> tuple:
    images = pink_noise_images(6, seed=3, size=(96, 128))
    crops = random_crops(images, 16, TINY.size, seed=0)
    return train_metric(crops, TINY, log=lambda _msg: None)


def test_spectrum_input_is_bounded() -> None:
    x = spectrum_input(np.random.default_rng(0).random((32, 32)))
    assert x.shape == (32, 32) and x.max() == pytest.approx(1.0) and x.min() >= 0.0


def test_training_lowers_losses(trained: tuple) -> None:
    _, centres, log = trained
    assert log.stage1_ce[-1] < log.stage1_ce[0]
    assert log.stage2_recon[-1] < log.stage2_recon[0]
    assert centres.shape == (TINY.clusters, TINY.embedding)


def test_natural_images_rank_closer_than_noise_or_flat(trained: tuple, tmp_path) -> None:
    net, centres, _ = trained
    save_model(tmp_path / "m.pt", net, centres, TINY)
    distance = MetricDistance(*load_model(tmp_path / "m.pt"))
    rng = np.random.default_rng(0)
    natural = pink_noise_images(6, seed=9, size=(96, 128))
    noise = [rng.integers(0, 256, (96, 128), dtype=np.uint8) for _ in range(6)]
    flat = [np.full((96, 128), 128, np.uint8) + rng.integers(0, 2, (96, 128), dtype=np.uint8) for _ in range(6)]
    h_nat, h_noise, h_flat = distance(natural), distance(noise), distance(flat)
    assert h_nat.max() < h_noise.min() and h_nat.max() < h_flat.min()


def test_train_metric_cli_writes_a_model(tmp_path) -> None:
    cv2 = pytest.importorskip("cv2")
    from salt_alignment.metric_cli import main

    for i, img in enumerate(pink_noise_images(2, seed=5, size=(64, 80))):
        cv2.imwrite(str(tmp_path / f"frame_{i}.png"), img)
    out = tmp_path / "model.pt"
    assert main(["--images", str(tmp_path), "--out", str(out), "--size", "32", "--crops-per-image", "8",
                 "--clusters", "2", "--epochs-stage1", "1", "--epochs-stage2", "1"]) == 0
    net, centres, config = load_model(out)
    assert centres.shape == (2, config.embedding) and config.size == 32
