"""Algorithm 2 (unprojection, region growth, bleeding reduction, 3D NMS, label growth), Eq. ter 4D NMS with
union-find, inter-frame smoothing and the streaming window, on small hand-made cases."""

import numpy as np
import pytest
from seg_scenes import VOXEL, box_voxels

from salt_segmentation.superframe_fusion import (
    Boxes,
    FrameSegmentation,
    FusionConfig,
    ablation_config,
    box_overlaps,
    grow_labels,
    label_boxes,
    nms_3d,
    reduce_bleeding,
    same_label_components,
    segment_superframe,
    unproject_masks,
)
from salt_segmentation.temporal_fusion import TemporalFusion, UnionFind, matched_by_smoothing, psi
from salt_segmentation.voxel_graph import voxel_keys


def boxes(*items: tuple[int, tuple, tuple]) -> Boxes:
    ids = np.array([i for i, _, _ in items], np.uint32)
    lo = np.array([lo for _, lo, _ in items], float)
    hi = np.array([hi for _, _, hi in items], float)
    return Boxes(ids, lo, hi, np.ones(len(items), np.int64))


# ---- Algorithm 2 -----------------------------------------------------------------------------------


def test_unprojection_votes_per_voxel_across_cameras():
    index_a = np.array([[0, 1], [2, 0xFFFFFFFF]], np.uint32)
    index_b = np.array([[1, 1], [1, 3]], np.uint32)
    mask_a = {10: np.array([[1, 1], [0, 1]], bool), 20: np.array([[0, 0], [1, 0]], bool)}
    mask_b = {20: np.array([[1, 1], [1, 0]], bool)}
    labels = unproject_masks([(mask_a, index_a), (mask_b, index_b)], 4)
    # voxel 1: one vote for 10, three for 20; voxel 2 only 20; voxel 3 nobody; the empty pixel is ignored
    assert labels.tolist() == [10, 20, 20, 0]


def test_region_growth_splits_same_id_into_touching_clusters_only():
    first = box_voxels((0, 0, 0), (0.5, 0.5, 0.5), solid=True)
    second = box_voxels((3, 0, 0), (3.5, 0.5, 0.5), solid=True)
    centres = np.concatenate([first, second])
    n1 = len(first)
    labels = np.full(len(centres), 7, np.uint32)
    labels[:5] = 8  # another id touching the rest of the first block
    comp = same_label_components(voxel_keys(centres, VOXEL), labels)
    assert len(np.unique(comp[5:n1])) == 1 and len(np.unique(comp[n1:])) == 1
    assert comp[5] != comp[n1]  # same id, not touching: two clusters
    assert len(np.unique(comp[:5])) == 1 and comp[0] not in comp[5:]  # ids never share a cluster
    wide = same_label_components(voxel_keys(centres, VOXEL), labels, radius=5)  # gap 2.5 m = 12 voxels
    assert wide[5] != wide[n1]
    bridged = same_label_components(voxel_keys(centres, VOXEL) // np.array([4, 1, 1]), labels, radius=5)
    assert bridged[5] == bridged[n1]


def test_bleeding_reduction_keeps_the_cluster_nearest_the_prompt():
    near = box_voxels((0, 0, 0), (0.4, 0.4, 0.4), solid=True)
    far = box_voxels((5, 0, 0), (6.0, 1.0, 1.0), solid=True)  # larger, but away from the prompt
    centres = np.concatenate([near, far])
    labels = np.full(len(centres), 1000, np.uint32)
    comp = same_label_components(voxel_keys(centres, VOXEL), labels)
    kept = reduce_bleeding(labels, comp, centres, {1000: np.array([0.1, 0.1, 0.1])})
    assert (kept[:len(near)] == 1000).all() and (kept[len(near):] == 0).all()
    # without a prompt the largest cluster stays
    kept = reduce_bleeding(labels, comp, centres, {})
    assert (kept[:len(near)] == 0).all() and (kept[len(near):] == 1000).all()


def test_box_overlap_rules_iou_and_containment():
    b = boxes((1, (0, 0, 0), (2, 2, 2)),
              (2, (0.2, 0, 0), (2.2, 2, 2)),   # IoU 0.82 with 1
              (3, (1.5, 0, 0), (3.5, 2, 2)),   # IoU 0.14 with 1
              (4, (0.5, 0.5, 0.5), (1, 1, 1)),  # inside 1: IoU 0.016 but contained
              (5, (10, 10, 10), (11, 11, 11)))
    eq = box_overlaps(b, iou=0.5, containment=0.9)
    assert eq[0, 1] and eq[1, 0]
    assert not eq[0, 2]
    assert eq[0, 3] and eq[1, 3]
    assert not eq[4].any() and not np.diag(eq).any()
    assert not box_overlaps(b, iou=0.9, containment=1.0)[0, 1]  # stricter IoU


def test_3d_nms_merges_overlapping_ids_into_the_largest_and_reports_eq_pairs():
    big = box_voxels((0, 0, 0), (2, 2, 2), solid=True)
    inner = box_voxels((0.8, 0.8, 0.8), (1.2, 1.2, 1.2), solid=True)
    other = box_voxels((5, 0, 0), (6, 1, 1), solid=True)
    centres = np.concatenate([big, inner, other])
    labels = np.concatenate([np.full(len(big), 1000), np.full(len(inner), 1001), np.full(len(other), 1002)])
    labels = labels.astype(np.uint32)
    # the inner block sits inside the big one: its voxels are duplicates of big's, relabel them
    merged_labels, pairs, merged = nms_3d(labels, centres, VOXEL, 0.5, 0.9)
    assert merged == {1001: 1000}
    assert pairs.tolist() == [[1000, 1001]]
    assert set(np.unique(merged_labels).tolist()) == {1000, 1002}


def test_3d_nms_below_iou_keeps_both():
    a = box_voxels((0, 0, 0), (2, 2, 2), solid=True)
    b = box_voxels((1.4, 0, 0), (3.4, 2, 2), solid=True)
    centres = np.concatenate([a, b])
    labels = np.repeat(np.array([1, 2], np.uint32), [len(a), len(b)])
    _, pairs, merged = nms_3d(labels, centres, VOXEL, 0.5, 0.9)
    assert merged == {} and len(pairs) == 0


def test_label_growth_fills_hidden_voxels_with_the_most_frequent_neighbour_label():
    centres = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0.8, 0.8, 0],  # labelled
                        [0.2, 0.2, 0],  # hidden: neighbours within the radius 1, 1, 2
                        [5, 5, 5]], float)  # far from everything
    labels = np.array([1, 1, 2, 2, 0, 0], np.uint32)
    grown = grow_labels(labels, centres, radius=0.45, neighbours=8, iterations=1)
    assert grown[4] == 1
    assert grown[5] == 0
    # a chain of hidden voxels fills over several iterations, not across a gap wider than the radius
    line = np.array([[x * 0.2, 0, 0] for x in range(6)] + [[3.0, 0, 0]], float)
    grown = grow_labels(np.array([9, 0, 0, 0, 0, 0, 0], np.uint32), line, radius=0.25, neighbours=4, iterations=10)
    assert grown.tolist() == [9, 9, 9, 9, 9, 9, 0]


def test_label_growth_majority_beats_nearest():
    centres = np.array([[0.1, 0, 0], [-0.3, 0, 0], [-0.3, 0.1, 0], [0, 0, 0]], float)
    labels = np.array([5, 6, 6, 0], np.uint32)
    assert grow_labels(labels, centres, radius=0.5)[3] == 6  # 6 twice, 5 once (though 5 is nearest)


def test_segment_superframe_runs_algorithm_2():
    car = box_voxels((0, 0, 0), (2, 1, 1))
    pole = box_voxels((4, 0, 0), (4.2, 0.2, 3), solid=True)
    centres = np.concatenate([car, pole])
    n = len(centres)
    # a fake camera sees every voxel once: pixel i shows voxel i
    index = np.arange(n, dtype=np.uint32).reshape(1, n)
    car_mask = np.zeros((1, n), bool)
    car_mask[0, :len(car) // 2] = True  # the camera's mask covers half the car ...
    pole_mask = np.zeros((1, n), bool)
    pole_mask[0, len(car):] = True
    pole_mask[0, :3] = True  # ... and the pole's mask bled onto a few car voxels
    seg = segment_superframe(centres, VOXEL, [({1000: car_mask, 1001: pole_mask}, index)],
                             {1000: car[0], 1001: pole[0]}, FusionConfig(growth_radius_m=0.3, growth_iterations=20))
    assert (seg.labels[:len(car)] == 1000).mean() > 0.95  # growth filled the rest of the car
    assert (seg.labels[len(car):] == 1001).all()
    assert set(seg.present_ids.tolist()) == {1000, 1001}


# ---- 4D NMS and union-find ---------------------------------------------------------------------------


def test_psi_is_eq_frames_over_common_lifespan():
    assert psi(3, 0, 9, 5, 7) == pytest.approx(1.0)
    assert psi(2, 0, 9, 5, 7) == pytest.approx(2 / 3)
    assert psi(1, 0, 3, 5, 7) == 0.0  # disjoint lifespans


def test_union_find_is_transitive_and_keeps_the_oldest_id():
    uf = UnionFind()
    uf.union(1005, 1003)
    uf.union(1003, 1010)
    assert uf.find(1005) == uf.find(1010) == uf.find(1003) == 1003
    assert uf.roots(np.array([1010, 1005, 7], np.uint32)).tolist() == [1003, 1003, 7]
    uf.keep_only({1010})
    assert uf.find(1010) == 1003


def frame(labels: dict[int, tuple[float, float]], eq=(), size=1.0) -> tuple[FrameSegmentation, np.ndarray]:
    """A superframe whose ids are cubes centred at (x, y) (edge ``size``)."""
    parts, lab = [], []
    for object_id, (x, y) in labels.items():
        cube = box_voxels((x, y, 0.0), (x + size, y + size, size), solid=True)
        parts.append(cube)
        lab.append(np.full(len(cube), object_id, np.uint32))
    centres = np.concatenate(parts) if parts else np.zeros((0, 3))
    lab_arr = np.concatenate(lab) if lab else np.zeros(0, np.uint32)
    pairs = np.array([sorted(p) for p in eq], np.uint32).reshape(-1, 2)
    return FrameSegmentation(lab_arr, pairs, np.unique(lab_arr)), centres


def run(config: FusionConfig, frames: list) -> list:
    fusion = TemporalFusion(config)
    out = []
    for t, (seg, centres) in enumerate(frames):
        out += fusion.push(t, seg, centres, np.eye(4), VOXEL)
    return out + fusion.flush()


def ids_of(final) -> list[set[int]]:
    return [set(np.unique(f.voxel_labels).tolist()) - {0} for f in final]


def test_4d_nms_merges_transitively_across_the_sequence():
    # a~b in frames 0-3 and b~c in frames 2-5: with union-find all three become one id everywhere,
    # also in frames where only one of them is present (4D NMS is sequence-wide, not per frame)
    frames = [frame({1000: (0, 0), 1001: (0, 0)}, [(1000, 1001)]),
              frame({1000: (0, 0), 1001: (0, 0)}, [(1000, 1001)]),
              frame({1000: (0, 0), 1001: (0, 0), 1002: (0, 0)}, [(1000, 1001), (1001, 1002)]),
              frame({1000: (0, 0), 1001: (0, 0), 1002: (0, 0)}, [(1000, 1001), (1001, 1002)]),
              frame({1001: (0, 0), 1002: (0, 0)}, [(1001, 1002)]),
              frame({1002: (30, 0)})]
    final = run(FusionConfig(use_smoothing=False, window_frames=6), frames)
    assert ids_of(final) == [{1000}] * 6


def test_4d_nms_respects_the_psi_threshold():
    # EQ in 2 of 4 common frames: Psi = 0.5 < 0.7, stay apart
    frames = [frame({1: (0, 0), 2: (0, 0)}, [(1, 2)] if t < 2 else []) for t in range(4)]
    final = run(FusionConfig(use_smoothing=False, window_frames=4), frames)
    assert ids_of(final) == [{1, 2}] * 4
    final = run(FusionConfig(use_smoothing=False, window_frames=4, psi_threshold=0.4), frames)
    assert ids_of(final) == [{1}] * 4


def test_disabling_4d_nms_keeps_ids_apart():
    frames = [frame({1000: (0, 0), 1001: (0, 0)}, [(1000, 1001)]) for _ in range(3)]
    assert ids_of(run(ablation_config("3d_nms_only"), frames)) == [{1000, 1001}] * 3
    assert ids_of(run(ablation_config("4d_nms_without_smoothing"), frames)) == [{1000}] * 3


# ---- inter-frame smoothing -----------------------------------------------------------------------


def test_smoothing_inherits_the_previous_frames_id():
    # the object's id changes between keyframe neighbourhoods (1000 -> 1050) while it barely moves
    frames = [frame({1000: (0, 0), 1001: (10, 0)}), frame({1000: (0.3, 0), 1001: (10, 0)}),
              frame({1050: (0.6, 0), 1001: (10, 0)}), frame({1050: (0.9, 0), 1001: (10, 0)})]
    final = run(FusionConfig(window_frames=2), frames)
    assert ids_of(final) == [{1000, 1001}] * 4
    assert ids_of(run(ablation_config("4d_nms_without_smoothing", window_frames=2), frames))[2] == {1050, 1001}


def test_smoothing_thresholds_distance_and_size_ratio():
    prev = boxes((1, (0, 0, 0), (1, 1, 1)), (2, (10, 0, 0), (11, 1, 1)), (3, (20, 0, 0), (21, 1, 1)))
    cur = boxes((11, (0.5, 0, 0), (1.5, 1, 1)),   # 0.5 m away, same size: inherits 1
                (12, (12.5, 0, 0), (13.5, 1, 1)),  # 2.5 m away: no
                (13, (20, 0, 0), (21, 1, 1.5)))    # same place, height ratio 0.67: no
    assert matched_by_smoothing(cur, prev, 2.0, 0.8) == [(11, 1)]


def test_smoothing_does_not_steal_an_id_still_present():
    prev = boxes((1, (0, 0, 0), (1, 1, 1)))
    cur = boxes((1, (0, 0, 0), (1, 1, 1)), (5, (0.2, 0, 0), (1.2, 1, 1)))
    assert matched_by_smoothing(cur, prev, 2.0, 0.8) == []


def test_label_boxes():
    b = label_boxes(np.array([0, 3, 3, 4], np.uint32), np.array([[9, 9, 9], [0, 0, 0], [1, 2, 3], [5, 5, 5.0]]))
    assert b.ids.tolist() == [3, 4]
    assert b.lo[0].tolist() == [0, 0, 0] and b.hi[0].tolist() == [1, 2, 3]
    assert b.count.tolist() == [2, 1]


# ---- streaming -------------------------------------------------------------------------------------


def test_streaming_latency_and_bounded_state():
    config = FusionConfig(window_frames=3)
    fusion = TemporalFusion(config)
    emitted = []
    sizes = []
    for t in range(200):
        # fresh ids every 5 frames (as new keyframes bring new prompts), overlapping duplicates
        base = 1000 + 2 * (t // 5)
        seg, centres = frame({base: (t * 0.1, 0), base + 1: (t * 0.1, 0)}, [(base, base + 1)])
        out = fusion.push(t, seg, centres, np.eye(4), VOXEL)
        emitted += [f.frame_index for f in out]
        if t >= 3:
            assert emitted[-1] == t - 3  # frame t - window is final once frame t is in
        sizes.append(sum(fusion.state_size.values()))
    emitted += [f.frame_index for f in fusion.flush()]
    assert emitted == list(range(200))
    assert max(sizes[100:]) <= max(sizes[:50]) + 2  # flat, not growing with the run length
    with pytest.raises(ValueError, match="in order"):
        fusion.push(5, *frame({1: (0, 0)}), np.eye(4), VOXEL)


def test_leftover_clusters_join_the_segment_they_belong_to_or_get_fresh_ids():
    from salt_segmentation.label_space import IdAllocator
    from salt_segmentation.superframe_fusion import label_leftover_clusters

    seen = box_voxels((0, 0, 0), (2, 1, 1), solid=True)
    hidden = box_voxels((2.2, 0, 0), (2.6, 1, 1), solid=True)  # touches `seen`, smaller: its hidden rest
    alone = box_voxels((10, 0, 0), (11, 1, 1), solid=True)  # an unprompted object
    speck = np.array([[20.1, 0.1, 0.1]])  # under min_voxels
    centres = np.concatenate([seen, hidden, alone, speck])
    labels = np.concatenate([np.full(len(seen), 1000), np.zeros(len(hidden) + len(alone) + 1)]).astype(np.uint32)
    out = label_leftover_clusters(labels, centres, VOXEL, IdAllocator(5000).allocate, min_voxels=5)
    n2 = len(seen) + len(hidden)
    assert (out[:n2] == 1000).all()
    assert len(np.unique(out[n2:-1])) == 1 and out[n2] == 5000
    assert out[-1] == 0


def test_overlap_smoothing_matches_new_ids_to_the_previous_segment_they_cover():
    from salt_segmentation.temporal_fusion import matched_by_overlap

    prev_ids = np.array([1, 1, 1, 1, 2, 2], np.uint32)
    prev_keys = np.array([10, 11, 12, 13, 20, 21], np.int64)
    cur_ids = np.array([7, 7, 7, 2, 2, 9, 9], np.uint32)  # 7 covers 3 of 1's voxels; 9 lands nowhere
    cur_keys = np.array([10, 11, 99, 20, 21, 50, 51], np.int64)
    assert matched_by_overlap(cur_ids, cur_keys, prev_ids, prev_keys, 0.5) == [(7, 1)]
    assert matched_by_overlap(cur_ids, cur_keys, prev_ids, prev_keys, 0.7) == []  # 2/3 of 7 only


def test_overlap_smoothing_keeps_ids_when_boxes_change_size():
    # the keyframe change brings a new id (1050) whose box is only half as long (partial view): the box rule
    # fails (size ratio 0.5), the voxel overlap keeps the id
    def cube(object_id, x0, length):
        c = box_voxels((x0, 0, 0), (x0 + length, 1, 1), solid=True)
        return c, np.full(len(c), object_id, np.uint32)

    frames = []
    for object_id, length in ((1000, 4.0), (1000, 4.0), (1050, 2.0), (1050, 2.0)):
        c, lab = cube(object_id, 0.0, length)
        frames.append((FrameSegmentation(lab, np.zeros((0, 2), np.uint32), np.unique(lab)), c))
    assert ids_of(run(FusionConfig(window_frames=1), frames)) == [{1000}] * 4
    assert ids_of(run(FusionConfig(window_frames=1, overlap_fraction=0.0), frames))[2] == {1050}


def test_a_superframe_no_mask_reaches_stays_unlabelled():
    # e.g. a frame whose prompts are all hidden: every step must cope with zero labelled voxels
    centres = box_voxels((0, 0, 0), (2, 1, 1))
    empty_index = np.full((4, 4), 0xFFFFFFFF, np.uint32)
    result = segment_superframe(centres, VOXEL, [({}, empty_index)], {})
    assert result.labels.shape == (len(centres),) and not result.labels.any()
    assert result.eq_pairs.shape == (0, 2) and result.present_ids.size == 0
    boxes = label_boxes(result.labels, centres)
    assert boxes.ids.size == 0 and boxes.lo.shape == (0, 3)
