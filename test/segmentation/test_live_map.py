"""The live profile's world voxel map: ids by lookup, growth, provisional ids, heavy passes aliased."""

from __future__ import annotations

import numpy as np
import pytest

from salt_segmentation.live_map import LiveMapConfig, LiveObjectMap

VOXEL = 0.2
UNSEGMENTED = 1000


def box(lo: tuple[float, float, float], size: tuple[float, float, float], step: float = 0.1) -> np.ndarray:
    axes = [np.arange(a + step / 2, a + s, step) for a, s in zip(lo, size, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def new_map(**config: object) -> LiveObjectMap:
    return LiveObjectMap(LiveMapConfig(**config), unsegmented_id=UNSEGMENTED, allocate=_ids_from(5000))


def _ids_from(first: int):
    state = [first]

    def allocate(count: int) -> np.ndarray:
        state[0] += count
        return np.arange(state[0] - count, state[0], dtype=np.uint32)

    return allocate


def test_separate_objects_get_provisional_ids_that_stay_over_frames() -> None:
    live = new_map()
    a, b = box((0, 0, 0), (1, 1, 1)), box((3, 0, 0), (1, 1, 1))
    first = live.label_points(0, np.concatenate([a, b]))
    assert len(np.unique(first[: len(a)])) == 1 and len(np.unique(first[len(a):])) == 1
    assert first[0] != first[-1] and UNSEGMENTED not in first
    again = live.label_points(1, np.concatenate([b, a]))  # same voxels, other order
    assert (again[: len(b)] == first[-1]).all() and (again[len(b):] == first[0]).all()


def test_a_moving_object_keeps_its_id_by_overlap_and_its_old_place_is_forgotten() -> None:
    live = new_map(forget_after_frames=3)
    car = box((0, 0, 0), (2, 1, 1))
    ids = [live.label_points(f, car + [0.15 * f, 0, 0]) for f in range(12)]
    assert len({int(i[0]) for i in ids}) == 1 and all(len(np.unique(i)) == 1 for i in ids)
    # the first place is gone: something else there later is a new segment
    other = live.label_points(12, box((-3, -3, 0), (0.6, 0.6, 0.6)))
    assert other[0] != ids[0][0]
    assert live.stats["forgotten"] > 0


def test_tiny_isolated_components_stay_unsegmented_and_unknown() -> None:
    live = new_map(provisional_min_voxels=3)
    speck = np.array([[10.05, 10.05, 0.05]])
    assert live.label_points(0, speck)[0] == UNSEGMENTED
    assert len(live) == 0


def test_a_heavy_pass_keeps_the_provisional_id_and_splits_what_the_map_merged() -> None:
    live = new_map()
    wall, hedge = box((0, 0, 0), (2, 0.4, 2)), box((0, 0.4, 0), (2, 0.6, 1))  # touching: one provisional id
    points = np.concatenate([wall, hedge])
    provisional = live.label_points(0, points)
    assert len(np.unique(provisional)) == 1
    centres = (np.floor(points / VOXEL) + 0.5) * VOXEL
    heavy = np.where(np.arange(len(points)) < len(wall), 77, 88).astype(np.uint32)  # the heavy chain's ids
    live.apply_heavy(0, centres, heavy)
    after = live.label_points(1, points)
    wall_id, hedge_id = np.unique(after[: len(wall)]), np.unique(after[len(wall):])
    assert len(wall_id) == 1 and len(hedge_id) == 1 and wall_id[0] != hedge_id[0]
    assert provisional[0] in (wall_id[0], hedge_id[0])  # the bigger part kept the id the annotator saw
    # the next heavy pass with the same heavy ids changes nothing (aliases are kept)
    live.apply_heavy(1, centres, heavy)
    assert (live.label_points(2, points) == after).all()


def test_heavy_unsegmented_and_zero_voxels_are_left_out() -> None:
    live = new_map()
    centres = np.array([[0.1, 0.1, 0.1], [5.1, 0.1, 0.1]])
    live.apply_heavy(0, centres, np.array([0, UNSEGMENTED], np.uint32))
    assert len(live) == 0


@pytest.mark.parametrize("bad", [{"voxel_size_m": 0.0}, {"adopt_share": 1.5}, {"forget_after_frames": 0}])
def test_bad_config_is_refused_by_name(bad: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        LiveMapConfig(**bad).validate()


def test_the_next_heavy_pass_under_fresh_heavy_ids_keeps_the_output_ids() -> None:
    """Each heavy window prompts afresh (new heavy ids): the same objects keep the ids the map gave them."""
    live = new_map()
    a, b = box((0, 0, 0), (1, 1, 1)), box((3, 0, 0), (1, 1, 1))
    points = np.concatenate([a, b])
    centres = (np.floor(points / VOXEL) + 0.5) * VOXEL
    first_heavy = np.where(np.arange(len(points)) < len(a), 11, 12).astype(np.uint32)
    live.label_points(0, points)
    live.apply_heavy(0, centres, first_heavy)
    before = live.label_points(1, points)
    live.apply_heavy(1, centres, first_heavy + 100)  # the next window: the same objects, fresh heavy ids
    after = live.label_points(2, points)
    assert (after == before).all()
    assert live.stats["adopted"] >= 2
