"""Pseudo-colour (Eq. hsi): HSI conversion, depth edges, batch statistics keep colours stable."""

import numpy as np
from alignment_synthetic import make_street_scene

from salt_alignment.pseudo_colour import (
    ColourStatistics,
    EqualisationCurve,
    PseudoColourConfig,
    depth_edges,
    hsi_to_rgb,
    pseudo_colour,
)
from salt_alignment.render import render_voxels
from salt_alignment.rig import PseudoCameraRig, ground_frame


def test_hsi_primaries_and_grey() -> None:
    rgb = hsi_to_rgb(np.array([0.0, 120.0, 240.0, 60.0]), np.array([1.0, 1.0, 1.0, 0.0]),
                     np.array([1 / 3, 1 / 3, 1 / 3, 0.5]))
    assert np.allclose(rgb[0], [1, 0, 0]) and np.allclose(rgb[1], [0, 1, 0])
    assert np.allclose(rgb[2], [0, 0, 1]) and np.allclose(rgb[3], [0.5, 0.5, 0.5])
    # The mean of R, G, B is I for in-gamut colours.
    hue = np.linspace(0, 359, 50)
    assert np.allclose(hsi_to_rgb(hue, 0.4, 0.4).mean(axis=-1), 0.4)


def test_equalisation_is_monotone_and_spans_unit_range() -> None:
    values = np.random.default_rng(0).exponential(size=5000)
    curve = EqualisationCurve.fit(values)
    out = curve(np.sort(values))
    assert out[0] == 0.0 and out[-1] == 1.0 and np.all(np.diff(out) >= 0)
    # Equalised values are roughly uniform.
    assert abs(float(np.median(out)) - 0.5) < 0.05


def test_depth_edges_mark_depth_steps_only() -> None:
    depth = np.full((20, 20), 5.0, np.float32)
    depth[:, 10:] = 8.0
    filled = np.ones_like(depth, bool)
    filled[0] = False
    edges = depth_edges(depth, filled)
    assert np.allclose(edges[1:, 9:11], 3.0)
    assert np.all(edges[1:, :9] == 0) and np.all(edges[1:, 11:] == 0) and np.all(edges[0] == 0)


def _two_frames() -> tuple:
    scene = make_street_scene(seed=1, voxel_size=0.3, length_m=60)
    rig = PseudoCameraRig.build()
    ground = ground_frame([1, 0, 0], [0, 0, 1], 0.0)
    frame_a = scene
    # Frame b: the platform moved 3 m and a dark new object entered the view.
    extra = np.random.default_rng(2).uniform([8, -2, 0], [12, 2, 2], size=(6000, 3)).astype(np.float32)
    frame_b = scene.shifted(3.0)
    centres_b = np.concatenate([frame_b.centres, extra])
    intensity_b = np.concatenate([frame_b.intensity, np.full(len(extra), 0.05, np.float32)])
    cam = rig.primary(ground, 6.0, np.deg2rad(20))
    render_a = render_voxels(frame_a.centres, scene.voxel_size, cam)
    render_b = render_voxels(centres_b, scene.voxel_size, cam)
    return scene, (frame_a.intensity, render_a), (intensity_b, render_b)


def test_batch_statistics_keep_material_colour_stable_across_frames() -> None:
    scene, (int_a, ren_a), (int_b, ren_b) = _two_frames()
    config = PseudoColourConfig()
    batch = ColourStatistics.fit([int_a, int_b], [ren_a, ren_b], config)
    img_a = pseudo_colour(ren_a, int_a, batch, config)
    img_b = pseudo_colour(ren_b, int_b, batch, config)
    # The same voxels (same material, same intensity) in both frames get the same hue.
    n_scene = len(scene.centres)
    vis_a, vis_b = ren_a.voxel_index, ren_b.voxel_index
    both = np.intersect1d(vis_a[ren_a.filled], vis_b[ren_b.filled][vis_b[ren_b.filled] < n_scene])
    assert both.size > 500
    hue_a = batch.intensity(int_a[both])
    hue_b = batch.intensity(int_b[both])
    assert np.array_equal(hue_a, hue_b)
    # Per-image statistics shift the hue of the same voxels (the flicker batch statistics avoid).
    own_a = ColourStatistics.fit([int_a[vis_a[ren_a.filled]]], [ren_a], config)
    own_b = ColourStatistics.fit([int_b[vis_b[ren_b.filled]]], [ren_b], config)
    shift = np.abs(own_a.intensity(int_a[both]) - own_b.intensity(int_b[both]))
    assert shift.mean() > 0.01  # > 3 degrees of hue
    # Rendered colours of the same material agree: the chromaticity (RGB / sum, independent of the
    # edge-driven I channel) of the car pixels in both images.
    cars = both[scene.material[both] == 1]

    def chroma(img: np.ndarray, index: np.ndarray) -> np.ndarray:
        px = img[np.isin(index, cars)].astype(float)
        return (px / px.sum(axis=1, keepdims=True)).mean(axis=0)

    assert np.abs(chroma(img_a, vis_a) - chroma(img_b, vis_b)).max() < 0.02
    assert img_a[~ren_a.filled].max() == 0


def test_numba_colour_pass_gives_the_numpy_bytes() -> None:
    import pytest

    from salt_alignment.pseudo_colour import ColourStatistics, PseudoColourConfig, pseudo_colour

    scene = make_street_scene(voxel_size=0.2)
    cameras = PseudoCameraRig.build().cameras(ground_frame([1, 0, 0], [0, 0, 1], 0.0), 6.0, np.deg2rad(20.0))
    renders = [render_voxels(scene.centres, scene.voxel_size, c, None) for c in cameras[:4]]
    stats = ColourStatistics.fit([scene.intensity], renders)
    for config in (PseudoColourConfig(), PseudoColourConfig(edge_radius=2)):
        for render in renders:
            reference = pseudo_colour(render, scene.intensity, stats, config, backend="numpy")
            assert reference.any()
            np.testing.assert_array_equal(pseudo_colour(render, scene.intensity, stats, config), reference)
    with pytest.raises(ValueError, match="backend"):
        pseudo_colour(renders[0], scene.intensity, stats, backend="gpu")
