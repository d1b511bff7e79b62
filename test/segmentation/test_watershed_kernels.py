"""The compiled watershed preparation gives the numpy reference's images, bit for bit."""

import numpy as np
import pytest

from salt_segmentation.watershed import WatershedConfig, _sorted_unique, prepare_frame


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


def reference_masks(frame, prompts, config: WatershedConfig) -> dict[int, np.ndarray]:
    """The watershed's markers and masks as the per-prompt / per-seed numpy loops computed them before
    ``draw_markers`` / ``seed_mask_pixels`` (session 3's code): the reference the kernels must match."""
    import cv2

    from salt_segmentation.watershed import BACKGROUND, _disc_offsets

    rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth, np.float32)
    valid = frame.valid & (depth > 0)
    height, width = depth.shape
    region, rgb_f, barrier, cut, markers = prepare_frame(rgb, depth, valid, config, backend="numpy")
    if config.median_px >= 3:
        rgb_f = cv2.medianBlur(rgb_f, config.median_px)
    image = cv2.merge([cv2.cvtColor(rgb_f, cv2.COLOR_RGB2GRAY), barrier, barrier])
    dr, dc = _disc_offsets(config.seed_radius_px)

    def disc(pixels):
        rows, cols = (pixels[:, 1:2] + dr[None]).ravel(), (pixels[:, 0:1] + dc[None]).ravel()
        keep = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
        rows, cols = rows[keep], cols[keep]
        keep = region[rows, cols]
        return rows[keep], cols[keep]

    negatives = [p.negative for p in prompts if len(p.negative)]
    if negatives:
        rows, cols = disc(np.concatenate(negatives).astype(np.int64))
        markers[rows, cols] = BACKGROUND
    seeds = []
    for label, prompt in enumerate(prompts, start=BACKGROUND + 1):
        positive = np.asarray(prompt.positive, dtype=np.int64).reshape(-1, 2)
        positive = positive[(positive[:, 0] >= 0) & (positive[:, 0] < width) & (positive[:, 1] >= 0)
                            & (positive[:, 1] < height)]
        positive = positive[region[positive[:, 1], positive[:, 0]]]
        if len(positive) == 0:
            continue
        taken = markers[positive[:, 1], positive[:, 0]]
        taken = taken[taken > BACKGROUND]
        rows, cols = disc(positive)
        markers[rows, cols] = int(taken[0]) if taken.size else label
        seeds.append((int(prompt.object_id), positive[:, 1], positive[:, 0]))
    if not seeds:
        return {}
    basins = cv2.watershed(image, markers)
    lines = basins == -1
    if lines.any():
        grown = cv2.dilate(basins.astype(np.float32), np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
        basins = np.where(lines, grown.astype(np.int32), basins)
    _, parts = cv2.connectedComponents(cut, connectivity=4)
    masks: dict[int, np.ndarray] = {}
    for object_id, rows, cols in seeds:
        own_basins = np.unique(basins[rows, cols])
        own_basins = own_basins[own_basins > BACKGROUND]
        if own_basins.size == 0:
            continue
        own_parts = parts[rows, cols]
        if (own_parts == 0).any():
            window = parts[max(rows.min() - 2, 0):rows.max() + 3, max(cols.min() - 2, 0):cols.max() + 3]
            own_parts = np.concatenate([own_parts, window.ravel()])
        mask = valid & np.isin(basins, own_basins) & np.isin(parts, own_parts[own_parts > 0])
        if mask.sum() >= config.min_mask_px:
            masks[object_id] = masks.get(object_id, np.zeros_like(mask)) | mask
    return masks


@pytest.mark.parametrize("seed", range(8))
def test_compiled_markers_and_masks_are_the_numpy_loops(seed: int) -> None:
    """Prompts off the image, on empty pixels, duplicates clicking the same surface, seeds on depth
    edges, several positives and negatives: the same masks as the numpy loops, pixel for pixel."""
    from salt_segmentation.prompts import FramePrompt
    from salt_segmentation.segmenter_base import SegmenterFrame
    from salt_segmentation.watershed import WatershedSegmenter

    rgb, depth, _ = lidar_like_frame(seed)
    height, width = depth.shape
    frame = SegmenterFrame(rgb, depth)
    rng = np.random.default_rng(100 + seed)
    prompts = []
    for object_id in range(1, 25):
        n_positive = int(rng.integers(1, 4))
        positive = np.stack([rng.integers(-10, width + 10, n_positive), rng.integers(-10, height + 10, n_positive)],
                            axis=1)
        negative = np.stack([rng.integers(0, width, 2), rng.integers(0, height, 2)], axis=1)[:rng.integers(0, 3)]
        prompts.append(FramePrompt(object_id, positive.astype(np.int32), negative.astype(np.int32)))
    prompts.append(FramePrompt(99, prompts[0].positive.copy(), np.zeros((0, 2), np.int32)))  # a duplicate
    config = WatershedConfig()
    sparse = WatershedSegmenter(config).segment_frame_sparse(frame, prompts)
    reference = reference_masks(frame, prompts, config)
    assert sorted(sparse) == sorted(reference) and len(reference) >= 5
    for object_id, mask in reference.items():
        assert np.array_equal(sparse[object_id].pixels, np.flatnonzero(mask)), object_id
        dense = WatershedSegmenter(config).segment_frame(frame, prompts)[object_id]
        assert dense.dtype == bool and np.array_equal(dense, mask)
        assert np.array_equal(np.asarray(sparse[object_id]), mask)
