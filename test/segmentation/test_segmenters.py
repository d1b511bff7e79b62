"""Segmenter backends: weights-free watershed quality on synthetic pseudo-images, SAM2 plumbing."""

import time

import numpy as np
import pytest

from salt_segmentation.prompts import FramePrompt
from salt_segmentation.sam2_backend import Sam2CheckpointError, Sam2Config, Sam2Segmenter
from salt_segmentation.segmenter_base import SegmenterFrame
from salt_segmentation.segmenter_pool import make_segmenter, segment_parallel
from salt_segmentation.watershed import WatershedConfig, WatershedSegmenter

H, W = 240, 320


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


def synthetic_frame(seed: int = 0, dropout: float = 0.1, touching: bool = False
                    ) -> tuple[SegmenterFrame, np.ndarray, np.ndarray]:
    """Two objects on an empty background, pseudo-coloured alike (only depth tells them apart when
    touching), with LiDAR-like dropouts. Returns the frame and the two ground-truth masks."""
    rng = np.random.default_rng(seed)
    depth = np.zeros((H, W), np.float32)
    a = np.zeros((H, W), bool)
    b = np.zeros((H, W), bool)
    a[60:180, 40:140] = True
    if touching:
        b[40:200, 120:260] = True  # behind a, overlapping it in the image
    else:
        b[40:200, 170:290] = True
    b &= ~a
    depth[b] = 16.0 + rng.normal(0, 0.03, int(b.sum()))
    depth[a] = 10.0 + rng.normal(0, 0.03, int(a.sum()))
    hole = rng.random((H, W)) < dropout
    depth[hole] = 0.0
    valid = depth > 0
    grey = np.where(valid, 150 + rng.normal(0, 12, (H, W)), 0).clip(0, 255).astype(np.uint8)
    rgb = np.dstack([grey, (grey * 0.8).astype(np.uint8), (grey * 0.6).astype(np.uint8)])
    index = np.where(valid, np.arange(H * W, dtype=np.uint32).reshape(H, W), np.uint32(0xFFFFFFFF))
    return SegmenterFrame(rgb, depth, index), a & valid, b & valid


def prompt(object_id: int, col: int, row: int, negatives: list[tuple[int, int]] = ()) -> FramePrompt:
    return FramePrompt(object_id, np.array([[col, row]], np.int32), np.array(negatives, np.int32).reshape(-1, 2))


@pytest.mark.parametrize("touching", [False, True])
def test_watershed_segments_two_objects_from_prompts(touching):
    frame, truth_a, truth_b = synthetic_frame(touching=touching)
    prompts = [prompt(1000, 90, 120), prompt(1001, 220 if touching else 230, 120)]
    started = time.perf_counter()
    masks = WatershedSegmenter().segment([frame], [prompts])[0]
    elapsed = time.perf_counter() - started
    assert set(masks) == {1000, 1001}
    assert masks[1000].shape == (H, W) and masks[1000].dtype == bool
    assert iou(masks[1000], truth_a) > 0.9
    assert iou(masks[1001], truth_b) > 0.9
    assert not (masks[1000] & ~frame.valid).any()  # masks only on rendered pixels
    assert elapsed < 5.0  # generous: ~20 ms on an idle core


def test_watershed_does_not_bleed_across_a_depth_edge_into_an_unprompted_object():
    frame, truth_a, truth_b = synthetic_frame(touching=True)
    masks = WatershedSegmenter().segment([frame], [[prompt(1000, 90, 120)]])[0]
    assert iou(masks[1000], truth_a) > 0.9
    assert (masks[1000] & truth_b).sum() < 0.02 * truth_b.sum()


def test_watershed_negative_prompt_stops_the_mask():
    # one flat surface, same depth and colour: without depth or colour edges only the negative click and
    # the other object's marker bound the basins
    frame, truth_a, _ = synthetic_frame(dropout=0.0)
    masks = WatershedSegmenter().segment([frame], [[prompt(1000, 60, 120, [(130, 120)])]])[0]
    assert masks[1000][120, 60] and not masks[1000][120, 130]


def test_duplicate_prompts_on_one_object_give_overlapping_masks():
    frame, truth_a, _ = synthetic_frame()
    masks = WatershedSegmenter().segment([frame], [[prompt(1000, 90, 120), prompt(2000, 91, 120)]])[0]
    assert set(masks) == {1000, 2000}
    assert iou(masks[1000], masks[2000]) > 0.9
    assert iou(masks[1000] | masks[2000], truth_a) > 0.9


def test_watershed_frames_without_prompts_or_pixels_give_no_masks():
    frame, _, _ = synthetic_frame()
    empty = SegmenterFrame(np.zeros((H, W, 3), np.uint8), np.zeros((H, W), np.float32))
    out = WatershedSegmenter().segment([frame, empty], [[], [prompt(1, 10, 10)]])
    assert out == [{}, {}]
    with pytest.raises(ValueError, match="prompts for"):
        WatershedSegmenter().segment([frame], [])


def test_segment_parallel_matches_serial():
    frames = [synthetic_frame(seed)[0] for seed in range(2)]
    jobs = [([f], [[prompt(1000, 90, 120)]]) for f in frames]
    serial = segment_parallel(WatershedConfig(), jobs, workers=1)
    parallel = segment_parallel(WatershedConfig(), jobs, workers=2)
    for s, p in zip(serial, parallel, strict=True):
        assert np.array_equal(s[0][1000], p[0][1000])


def test_make_segmenter_default_is_watershed():
    assert isinstance(make_segmenter(), WatershedSegmenter)
    with pytest.raises(TypeError):
        make_segmenter(object())  # type: ignore[arg-type]


# ---- SAM2 plumbing ---------------------------------------------------------------------------------


def test_sam2_without_checkpoint_is_a_clear_error():
    with pytest.raises(Sam2CheckpointError, match="no checkpoint given"):
        Sam2Segmenter(Sam2Config(checkpoint="", device="cpu"))


def test_sam2_missing_checkpoint_path_is_a_clear_error(tmp_path):
    missing = tmp_path / "nope" / "sam2.1_hiera_tiny.pt"
    with pytest.raises(Sam2CheckpointError, match="does not exist"):
        Sam2Segmenter(Sam2Config(checkpoint=str(missing), device="cpu"))
    with pytest.raises(Sam2CheckpointError, match="is not a file"):
        Sam2Segmenter(Sam2Config(checkpoint=str(tmp_path), device="cpu"))
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    with pytest.raises(Sam2CheckpointError, match="is empty"):
        Sam2Segmenter(Sam2Config(checkpoint=str(empty), device="cpu"))


def test_sam2_wrong_checkpoint_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "sam2.1_hiera_tiny.pt"
    bad.write_bytes(b"this is not a torch checkpoint" * 10)
    with pytest.raises(Sam2CheckpointError, match="not a readable torch file"):
        Sam2Segmenter(Sam2Config(checkpoint=str(bad), device="cpu"))
    import torch

    wrong = tmp_path / "other.pt"
    torch.save({"state": {}}, str(wrong))
    with pytest.raises(Sam2CheckpointError, match="no 'model' state dict"):
        Sam2Segmenter(Sam2Config(checkpoint=str(wrong), device="cpu"))


def test_sam2_tiny_random_model_runs_the_video_path_on_cpu(tmp_path):
    """Real code path (JPEG folder, init_state, add_new_points_or_box, propagate forward and reverse)
    with a randomly initialised sam2.1 tiny model on CPU, at 256 px: ~5 s on the 2-core machine."""
    h, w = 48, 64
    rng = np.random.default_rng(0)
    frames = [SegmenterFrame(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), np.ones((h, w), np.float32))
              for _ in range(3)]
    prompts = [[], [FramePrompt(1001, np.array([[10, 10]]), np.array([[40, 30]])),
                    FramePrompt(1002, np.array([[50, 40]]), np.zeros((0, 2)))],
               [FramePrompt(1001, np.array([[12, 10]]), np.zeros((0, 2)))]]
    # threshold far below any logit: every tracked object gets a full mask, so ids and shapes are checked
    # independently of what random weights predict
    config = Sam2Config(allow_random_weights=True, device="cpu", image_size_px=256,
                        fill_hole_area=0, reverse=True, mask_threshold=-1e9)
    out = Sam2Segmenter(config).segment(frames, prompts)
    assert len(out) == 3
    for masks in out:  # reverse propagation from frame 2 reaches frame 0
        assert set(masks) == {1001, 1002}
        for mask in masks.values():
            assert mask.shape == (h, w) and mask.dtype == bool
    # chunked: each chunk is its own init_state; ids stay what the prompts say
    chunked = Sam2Segmenter(Sam2Config(**{**config.__dict__, "chunk_frames": 2, "reverse": False})).segment(
        frames, prompts)
    assert set(chunked[1]) == {1001, 1002} and set(chunked[2]) == {1001}
    assert chunked[0] == {}


def test_watershed_masks_carry_their_pixels_and_unproject_like_dense_masks():
    from salt_segmentation.segmenter_base import PixelMask, mask_pixels
    from salt_segmentation.superframe_fusion import unproject_masks

    frame, _, _ = synthetic_frame(seed=3)
    masks = WatershedSegmenter().segment([frame], [[prompt(1000, 90, 120), prompt(2000, 91, 120),
                                                    prompt(3000, 230, 120)]])[0]
    assert all(isinstance(m, PixelMask) for m in masks.values())
    for mask in masks.values():
        np.testing.assert_array_equal(mask_pixels(mask), np.flatnonzero(np.asarray(mask)))
        assert (mask & mask).pixels is None  # derived arrays are plain masks again
    dense = {k: np.array(m, dtype=bool) for k, m in masks.items()}
    n_voxels = H * W
    np.testing.assert_array_equal(unproject_masks([(masks, frame.voxel_index)], n_voxels),
                                  unproject_masks([(dense, frame.voxel_index)], n_voxels))
    with pytest.raises(ValueError, match="mask of object"):
        unproject_masks([({1: np.zeros((2, 2), bool)}, frame.voxel_index)], n_voxels)


def test_sam2_workers_take_the_devices_round_robin_and_keep_the_ids():
    """Two SAM2 worker processes (random tiny model, CPU), one camera video each: the same ids and mask
    shapes as one process would give."""
    h, w = 32, 48
    rng = np.random.default_rng(1)
    frames = [SegmenterFrame(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), np.ones((h, w), np.float32))
              for _ in range(2)]
    jobs = [(frames, [[FramePrompt(1001 + camera, np.array([[10, 10]]), np.zeros((0, 2)))], []])
            for camera in range(2)]
    config = Sam2Config(allow_random_weights=True, device="cuda", image_size_px=64,
                        fill_hole_area=0, mask_threshold=-1e9)
    out = segment_parallel(config, jobs, workers=2, devices=["cpu", "cpu"])  # "cuda" replaced per worker
    for camera, masks_per_frame in enumerate(out):
        assert [set(m) for m in masks_per_frame] == [{1001 + camera}] * 2
        assert all(m.shape == (h, w) and m.all() for masks in masks_per_frame for m in masks.values())
