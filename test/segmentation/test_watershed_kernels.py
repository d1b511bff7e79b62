"""The compiled watershed preparation gives the numpy reference's images, bit for bit."""

import numpy as np
import pytest

from salt_segmentation.segmenters import WatershedConfig, _sorted_unique, prepare_frame


def lidar_like_frame(seed: int, height: int = 120, width: int = 160) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocks at different depths with scan-line gaps and dropouts: gaps to fill, depth edges to find."""
    rng = np.random.default_rng(seed)
    depth = np.zeros((height, width), np.float32)
    for _ in range(6):
        r, c = rng.integers(0, height - 20), rng.integers(0, width - 20)
        depth[r:r + rng.integers(10, 60), c:c + rng.integers(10, 80)] = rng.uniform(2.0, 40.0)
    depth[20:70, 30:90] = rng.uniform(20.0, 30.0)  # a near block in front of a far one: a depth edge
    depth[40:100, 60:120] = rng.uniform(3.0, 8.0)
    depth += rng.normal(0.0, 0.05, depth.shape).astype(np.float32) * (depth > 0)
    depth[::4] = 0.0  # missing scan lines
    depth[rng.random(depth.shape) < 0.1] = 0.0
    rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    return rgb, depth, depth > 0


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("close_px", [0, 5, 9])
def test_numba_preparation_is_the_numpy_reference(seed: int, close_px: int) -> None:
    rgb, depth, valid = lidar_like_frame(seed)
    config = WatershedConfig(close_px=close_px)
    fast = prepare_frame(rgb, depth, valid, config, backend="numba")
    reference = prepare_frame(rgb, depth, valid, config, backend="numpy")
    names = ("region", "rgb", "barrier", "cut", "markers")
    for name, a, b in zip(names, fast, reference, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert np.array_equal(a, b), f"{name}: {np.count_nonzero(a != b)} pixels differ"
    region, _, barrier, cut, _ = fast
    assert (region & ~valid).any() == (close_px >= 2), "the fixture must have gaps to fill when closing"
    assert (barrier[region] == 255).any() and cut.any(), "and depth edges to find"


def test_no_gaps_and_empty_frames() -> None:
    rgb, depth, valid = lidar_like_frame(0)
    config = WatershedConfig(close_px=0)  # nothing to fill: the distance transform is skipped
    for a, b in zip(prepare_frame(rgb, depth, valid, config), prepare_frame(rgb, depth, valid, config, "numpy"),
                    strict=True):
        assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="backend"):
        prepare_frame(rgb, depth, valid, config, backend="cuda")


def test_sorted_unique_is_numpy_unique() -> None:
    rng = np.random.default_rng(3)
    for size in (0, 1, 2, 7, 50):
        values = rng.integers(0, 5, (size, 1)).astype(np.int32)
        assert np.array_equal(_sorted_unique(values), np.unique(values))
