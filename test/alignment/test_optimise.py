"""t / alpha optimisation (Eq. t, Eq. r) and the frequency texture distance."""

import numpy as np
from alignment_synthetic import make_street_scene

from salt_alignment.optimise import (
    BatchEvaluator,
    Keyframe,
    OptimisationResult,
    OptimiserConfig,
    StreamingCameraEstimator,
    optimise_batch,
)
from salt_alignment.rig import PseudoCameraRig, ground_frame, pitch_range
from salt_alignment.texture_distance import (
    FrequencyStatisticsDistance,
    frequency_features,
    histogram_feature,
    pink_noise_images,
)

CONFIG = OptimiserConfig(render_scale=0.25, t_candidates=7, alpha_candidates=5, max_iterations=3)


def _batch() -> list[Keyframe]:
    scene = make_street_scene(seed=4, voxel_size=0.3, length_m=70)
    ground = ground_frame([1, 0, 0], [0, 0, 1], 0.0)
    return [Keyframe(s.centres, s.intensity, s.voxel_size, ground) for s in (scene, scene.shifted(6.0))]


def test_frequency_features_are_normalised_and_ranked() -> None:
    rng = np.random.default_rng(0)
    natural = pink_noise_images(16, seed=1)
    dist = FrequencyStatisticsDistance.from_images(natural[:12], n_clusters=4)
    f = frequency_features(natural[0].astype(float))
    assert np.isclose(f.max(), 1.0)
    assert histogram_feature(f).shape == (16,)
    noise = [rng.integers(0, 256, (96, 128), dtype=np.uint8) for _ in range(4)]
    flat = [np.full((96, 128), 128, np.uint8) + rng.integers(0, 2, (96, 128), dtype=np.uint8) for _ in range(4)]
    h_nat, h_noise, h_flat = dist(natural[12:]), dist(noise), dist(flat)
    assert h_nat.max() < h_noise.min() and h_nat.max() < h_flat.min()


def test_optimiser_lowers_h_from_its_initial_pose() -> None:
    keyframes = _batch()
    rig = PseudoCameraRig.build()
    distance = FrequencyStatisticsDistance.natural_default()
    t0, alpha0 = 1.5, float(np.deg2rad(8))
    result = optimise_batch(keyframes, rig, distance, t0, alpha0, CONFIG)
    evaluator = BatchEvaluator(keyframes, rig, distance, CONFIG)
    assert evaluator.texture_distance(result.t, result.alpha).mean() < evaluator.texture_distance(t0, alpha0).mean()
    a, b = pitch_range(result.t, CONFIG.max_ground_range, CONFIG.max_pitch)
    assert a - 1e-9 <= result.alpha <= b + 1e-9
    assert CONFIG.t_range[0] <= result.t <= CONFIG.t_range[1]
    assert OptimisationResult.from_json(result.to_json()) == result


def test_streaming_estimator_moves_smoothly() -> None:
    keyframes = _batch()
    est = StreamingCameraEstimator(PseudoCameraRig.build(), FrequencyStatisticsDistance.natural_default(),
                                   t=1.5, alpha=float(np.deg2rad(60)),
                                   config=OptimiserConfig(render_scale=0.25, t_candidates=5,
                                                          alpha_candidates=4, max_iterations=1))
    previous = (est.t, est.alpha)
    for _ in range(2):
        t, alpha = est.update(keyframes)
        assert abs(t - previous[0]) <= est.max_step_t + 1e-9
        assert abs(alpha - previous[1]) <= est.max_step_alpha + 1e-9
        previous = (t, alpha)


def test_default_texture_distance_without_model_is_frequency_statistics() -> None:
    from salt_alignment.optimise import default_texture_distance

    assert isinstance(default_texture_distance(), FrequencyStatisticsDistance)
