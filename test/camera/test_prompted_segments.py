"""The camera stage with a promptable segmenter (SAM2): the LiDAR segments seen in the image are the prompts,
the masks one segment image (smaller masks on top); a random tiny SAM2 runs the real path on CPU."""

from __future__ import annotations

import numpy as np

from salt_camera.camera_model import CameraModel
from salt_camera.frame_refine import CameraStageConfig, CameraView, label_with_cameras
from salt_camera.prompted_segments import PromptConfig, masks_to_segments, segment_prompts
from salt_common.wire import OBJECT_ID_BASE
from salt_segmentation.sam2_backend import Sam2Config

W, H, F = 160, 120, 80.0
CAMERA_FROM_LIDAR = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0, 0, 0, 1.0]])
LEFT, RIGHT, ROAD = OBJECT_ID_BASE + 5, OBJECT_ID_BASE + 6, 3


def model() -> CameraModel:
    return CameraModel(W, H, np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]]), np.zeros(5), "plumb_bob")


def scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A box left (+y) at 6 m, one right (-y) at 9 m, a strip of road below them: points, labels, is_ground."""
    rng = np.random.default_rng(0)
    left = rng.uniform((5.8, 0.5, -0.5), (6.2, 1.5, 0.5), (300, 3))
    right = rng.uniform((8.8, -1.5, -0.5), (9.2, -0.5, 0.5), (300, 3))
    road = np.c_[rng.uniform(6, 12, 400), rng.uniform(-2, 2, 400), np.full(400, -1.2)]
    labels = np.r_[np.full(300, LEFT), np.full(300, RIGHT), np.full(400, ROAD)].astype(np.uint32)
    return np.vstack([left, right, road]), labels, np.r_[np.zeros(600, bool), np.ones(400, bool)]


class HalfSegmenter:
    """A stand-in promptable segmenter: the mask of each prompt is the image half its first pixel lies in."""

    def __init__(self) -> None:
        self.prompts: list = []

    def segment(self, frames, prompts):
        frame, frame_prompts = frames[0], prompts[0]
        self.prompts = list(frame_prompts)
        h, w = frame.rgb.shape[:2]
        masks = {}
        for prompt in frame_prompts:
            mask = np.zeros((h, w), bool)
            x = int(prompt.positive[0][0])
            if x < w // 2:
                mask[:, : w // 2] = True
            else:
                mask[:, w // 2:] = True
            masks[prompt.object_id] = mask
        return [masks]


def test_prompts_are_the_seen_lidar_segments_nearest_their_median_pixel() -> None:
    pixel_rc = np.array([[10, 20], [12, 22], [50, 50], [11, 21], [30, 40], [31, 41]])
    labels = np.array([7, 7, 7, 7, 9, 9], np.uint32)
    seen = np.array([True, True, True, True, True, False])
    ids, pixels = segment_prompts(pixel_rc, labels, seen, np.zeros(6, bool), PromptConfig(min_points=2,
                                                                                          points_per_prompt=2))
    assert ids.tolist() == [7]  # segment 9 has one seen point only
    assert {tuple(p) for p in pixels[0]} <= {(20, 10), (22, 12), (21, 11)}  # (x, y), not the far (50, 50)
    ids, _ = segment_prompts(pixel_rc, labels, seen, np.ones(6, bool), PromptConfig(min_points=2, ground=False))
    assert ids.size == 0


def test_masks_paint_larger_first_so_a_small_object_stays_on_top() -> None:
    big = np.zeros((4, 6), bool)
    big[:, :5] = True
    small = np.zeros((4, 6), bool)
    small[1:3, 1:3] = True
    out = masks_to_segments({20: small, 10: big, 30: np.zeros((4, 6), bool)}, (4, 6))
    assert out[1, 1] == 1 and out[0, 0] == 0 and out[0, 5] == -1  # ids in the masks' id order, the empty dropped
    assert set(np.unique(out)) == {-1, 0, 1}


def test_the_camera_pass_takes_the_promptable_segments() -> None:
    points, labels, is_ground = scene()
    image = np.full((H, W, 3), 128, np.uint8)
    fake = HalfSegmenter()
    config = CameraStageConfig(segmenter="sam2", crop_to_points=False, prompts=PromptConfig(min_points=20))
    result = label_with_cameras(points, labels, [CameraView(image, model(), CAMERA_FROM_LIDAR)], is_ground,
                                config, segmenter=fake)
    assert sorted(p.object_id for p in fake.prompts) == [ROAD, LEFT, RIGHT]
    left, right = result.point_segment[:300], result.point_segment[300:600]
    seen_left, seen_right = left[left >= 0], right[right >= 0]
    assert seen_left.size > 100 and seen_right.size > 100
    assert len(np.unique(seen_left)) == 1 and len(np.unique(seen_right)) == 1 and seen_left[0] != seen_right[0]


def test_a_random_tiny_sam2_runs_the_real_path_on_cpu() -> None:
    points, labels, is_ground = scene()
    rng = np.random.default_rng(1)
    image = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    # a threshold below any logit: every prompt's mask is the whole crop, whatever random weights predict
    sam2 = Sam2Config(allow_random_weights=True, device="cpu", image_size_px=256, fill_hole_area=0,
                      mask_threshold=-1e9)
    config = CameraStageConfig(segmenter="sam2", sam2=sam2, prompts=PromptConfig(min_points=20))
    result = label_with_cameras(points, labels, [CameraView(image, model(), CAMERA_FROM_LIDAR)], is_ground, config)
    seen = result.point_segment >= 0
    assert seen.sum() > 500 and len(np.unique(result.point_segment[seen])) == 1
    assert result.labels.shape == labels.shape and result.ms["segment"] > 0


def test_sam2_on_cuda_without_a_gpu_is_a_clear_error() -> None:
    import pytest
    import torch

    from salt_camera.frame_refine import make_image_segmenter

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA device: the error is for machines without one")
    with pytest.raises(ValueError, match=r"camera.sam2.device 'cuda': no CUDA device.*device: cpu"):
        make_image_segmenter(CameraStageConfig(segmenter="sam2", sam2=Sam2Config(allow_random_weights=True)))
    assert make_image_segmenter(CameraStageConfig()) is None
