"""segment_image(): weights-free Felzenszwalb segmentation follows colour edges."""

import numpy as np
import pytest

from salt_camera.image_segments import ImageSegmentConfig, image_lab, segment_image, segment_lab


def test_two_colour_halves_give_two_regions_at_full_resolution():
    rng = np.random.default_rng(0)
    image = np.zeros((120, 200, 3), dtype=np.uint8)
    image[:, :100] = (40, 160, 40)  # grass
    image[:, 100:] = (150, 150, 170)  # a puddle reflecting the sky
    image = np.clip(image + rng.normal(0, 4, image.shape), 0, 255).astype(np.uint8)
    segments = segment_image(image, ImageSegmentConfig(max_width_px=100))
    assert segments.shape == (120, 200) and segments.dtype == np.int32
    left, right = np.unique(segments[:, :95]), np.unique(segments[:, 105:])
    assert len(left) == 1 and len(right) == 1 and left[0] != right[0]
    small = segment_image(image, ImageSegmentConfig(max_width_px=100, output_full_resolution=False))
    assert small.shape == (60, 100)


def test_min_region_merges_specks_and_config_is_checked():
    image = np.full((80, 80, 3), 100, dtype=np.uint8)
    image[40:42, 40:42] = 255  # a 4-pixel speck
    segments = segment_image(image, ImageSegmentConfig(min_region_px=60))  # blurred, the speck covers ~30 px
    assert len(np.unique(segments)) == 1
    with pytest.raises(ValueError, match="scale"):
        segment_image(image, ImageSegmentConfig(scale=0.0))


def test_image_lab_is_what_segment_lab_segments():
    image = np.zeros((60, 200, 3), dtype=np.uint8)
    image[:, 100:] = (255, 255, 255)
    config = ImageSegmentConfig(max_width_px=100, sigma_px=0.0)
    lab = image_lab(image, config)
    assert lab.shape == (30, 100, 3) and lab.dtype == np.float32
    np.testing.assert_allclose(lab[0, 0], (0.0, 128.0, 128.0), atol=0.5)  # black: L 0, neutral a and b
    np.testing.assert_allclose(lab[0, -1], (100.0, 128.0, 128.0), atol=0.5)  # white: L 100
    np.testing.assert_array_equal(segment_lab(lab, config, image.shape[:2]), segment_image(image, config))
