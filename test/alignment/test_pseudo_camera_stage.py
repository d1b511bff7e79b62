"""The pseudo-camera stage core: image size parameter (same field of view at any size)."""

import numpy as np
import pytest

from salt_alignment.pseudo_camera import PseudoCameraConfig, PseudoCameraStage


def street(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Voxel centres of a few walls and boxes around the platform, 0.2 m grid."""
    rng = np.random.default_rng(seed)
    blocks = []
    for _ in range(12):
        lo = np.array([rng.uniform(-30, 30), rng.uniform(-30, 30), 0.0])
        size = rng.uniform(1.0, 6.0, 3)
        axes = [np.arange(a, a + s, 0.2) for a, s in zip(lo, size, strict=True)]
        blocks.append(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3))
    centres = np.concatenate(blocks)
    return centres, rng.uniform(0.0, 1.0, len(centres)).astype(np.float32)


@pytest.mark.parametrize(("width", "height"), [(640, 480), (480, 360), (320, 240)])
def test_image_size_scales_the_focal_length(width: int, height: int) -> None:
    centres, intensity = street()
    config = PseudoCameraConfig(optimise=False, image_width_px=width, image_height_px=height)
    views = PseudoCameraStage(config).process(centres, intensity, 0.2, np.eye(4), True)
    assert len(views) == 8
    for view in views:
        assert view.rgb.shape == (height, width, 3)
        assert view.render.depth.shape == (height, width)
        k = view.camera.k
        assert k[0, 0] == pytest.approx(421.466 * width / 640) and k[1, 1] == pytest.approx(421.466 * height / 480)


def test_same_field_of_view_at_every_size() -> None:
    centres, intensity = street()
    filled = {}
    for width, height in [(640, 480), (320, 240)]:
        config = PseudoCameraConfig(optimise=False, image_width_px=width, image_height_px=height)
        views = PseudoCameraStage(config).process(centres, intensity, 0.2, np.eye(4), True)
        filled[width] = [float((v.render.depth > 0).mean()) for v in views]
    # the same scene covers the same share of each image
    assert np.allclose(filled[640], filled[320], atol=0.02)


def test_image_size_is_validated() -> None:
    with pytest.raises(ValueError, match="image_width_px=8: 8 is below the minimum 32"):
        PseudoCameraStage(PseudoCameraConfig(image_width_px=8, image_height_px=480))


def test_cameras_rendered_on_threads_give_the_same_images() -> None:
    centres, intensity = street()
    views = {}
    for threads in (1, 2):
        stage = PseudoCameraStage(PseudoCameraConfig(optimise=False, image_width_px=320, image_height_px=240,
                                                     threads=threads))
        views[threads] = [stage.process(centres + [0.5 * t, 0.0, 0.0], intensity, 0.2, np.eye(4), t == 0)
                          for t in range(3)]
    for frame_one, frame_two in zip(views[1], views[2], strict=True):
        for one, two in zip(frame_one, frame_two, strict=True):
            assert one.camera_index == two.camera_index
            np.testing.assert_array_equal(one.rgb, two.rgb)
            np.testing.assert_array_equal(one.render.voxel_index, two.render.voxel_index)
            np.testing.assert_array_equal(one.render.depth, two.render.depth)
