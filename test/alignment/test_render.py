"""Voxel renderer: projection, hull fill against brute force, z-buffer, numba vs numpy backends."""

import sys

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from salt_alignment import render
from salt_alignment.render import (
    PinholeCamera,
    hole_fraction,
    render_points,
    render_voxels,
)
from salt_common.wire import NO_VOXEL

K = np.array([[421.466, 0.0, 319.5], [0.0, 421.466, 239.5], [0.0, 0.0, 1.0]])
BACKENDS = ["numba", "numpy"]


def small_k(focal: float, width: int, height: int) -> np.ndarray:
    return np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])


def look_at(eye: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-in-world pose, optical frame (z forward, x right, y down)."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up))
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, np.cross(z, x), z, eye
    return pose


def brute_force_hull(centre: np.ndarray, size: float, cam: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Pixels whose centre lies in the convex hull of the 8 projected corners (float64), and the
    signed distance of each pixel centre to the hull boundary (for boundary ties)."""
    signs = np.array([[(c >> k) & 1 for k in range(3)] for c in range(8)]) - 0.5
    corners = cam.world_to_camera(centre + size * signs)
    u, v = cam.project(corners)
    hull = ConvexHull(np.column_stack([u, v]))
    cols, rows = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    pts = np.column_stack([cols.ravel(), rows.ravel(), np.ones(cols.size)])
    dist = (pts @ hull.equations.T).max(axis=1)  # <= 0 inside (unit normals: pixels)
    return (dist <= 0).reshape(cam.height, cam.width), dist.reshape(cam.height, cam.width)


@pytest.mark.parametrize("backend", BACKENDS)
def test_known_cube_lands_on_expected_pixels(backend: str) -> None:
    # Camera at the origin looking along +x (world), cube 10 m ahead, face-on: a square of
    # f * s / (d - s/2) pixels centred on the principal point.
    pose = look_at(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    cam = PinholeCamera(K, pose, 640, 480)
    centre = np.array([[10.0, 0.0, 0.0]])
    res = render_voxels(centre, 1.0, cam, np.array([[255, 0, 0]], np.uint8), rect_max_px=0, backend=backend)
    rows, cols = np.nonzero(res.voxel_index == 0)
    half = 421.466 * 0.5 / 9.5  # front face at depth 9.5 m
    assert cols.min() == np.ceil(319.5 - half) and cols.max() == np.floor(319.5 + half)
    assert rows.min() == np.ceil(239.5 - half) and rows.max() == np.floor(239.5 + half)
    assert (res.voxel_index != 0).sum() == (res.voxel_index == NO_VOXEL).sum()
    assert np.all(res.rgb[rows, cols] == [255, 0, 0])
    assert np.allclose(res.depth[rows, cols], 10.0)
    assert np.all(res.depth[res.voxel_index == NO_VOXEL] == 0)


def test_cube_left_of_camera_lands_left() -> None:
    pose = look_at(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    cam = PinholeCamera(K, pose, 640, 480)
    # World +y is left of a camera looking along +x with z up; world +z is up (smaller v).
    res = render_voxels(np.array([[10.0, 2.0, 1.0]]), 0.5, cam, rect_max_px=0)
    rows, cols = np.nonzero(res.filled)
    assert abs(cols.mean() - (319.5 - 421.466 * 2.0 / 10.0)) < 1.0
    assert abs(rows.mean() - (239.5 - 421.466 * 1.0 / 10.0)) < 1.0


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", range(16))
def test_hull_fill_equals_brute_force(seed: int, backend: str) -> None:
    rng = np.random.default_rng(seed)
    cam_eye = rng.uniform(-3, 3, 3)
    centre = cam_eye + rng.uniform(2.0, 6.0) * np.array([1.0, 0.0, 0.0]) + rng.uniform(-1.5, 1.5, 3)
    pose = look_at(cam_eye, centre + rng.normal(0, 0.1, 3))
    cam = PinholeCamera(small_k(rng.uniform(40.0, 160.0), 96, 72), pose, 96, 72)
    size = rng.uniform(0.3, 1.2)
    expected, dist = brute_force_hull(centre, size, cam)
    got = render_voxels(centre[None], size, cam, rect_max_px=0, occlusion_cull=False, backend=backend).filled
    mismatch = got != expected
    # Only pixel centres within float32 rounding of the hull boundary may differ.
    assert np.all(np.abs(dist[mismatch]) < 1e-3), np.abs(dist[mismatch]).max()
    assert expected.sum() > 20


@pytest.mark.parametrize("backend", BACKENDS)
def test_hull_fill_many_voxels_matches_per_voxel_union(backend: str) -> None:
    rng = np.random.default_rng(7)
    pose = look_at(np.array([-4.0, 1.0, 3.0]), np.array([3.0, 0.0, 0.0]))
    cam = PinholeCamera(small_k(90.0, 120, 90), pose, 120, 90)
    centres = rng.uniform([0, -2, -1], [6, 2, 1], size=(40, 3))
    res = render_voxels(centres, 0.4, cam, rect_max_px=0, backend=backend)
    union = np.zeros((90, 120), dtype=bool)
    near = np.zeros((90, 120), dtype=bool)
    for c in centres:
        inside, dist = brute_force_hull(c, 0.4, cam)
        union |= inside
        near |= np.abs(dist) < 1e-3
    assert np.all((res.filled == union) | near)


@pytest.mark.parametrize("backend", BACKENDS)
def test_zbuffer_keeps_nearest_voxel(backend: str) -> None:
    pose = look_at(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    cam = PinholeCamera(K, pose, 640, 480)
    # Far voxel first in the list so list order cannot fake the result.
    centres = np.array([[20.0, 0.0, 0.0], [10.0, 0.0, 0.0], [15.0, 0.1, 0.0]])
    colours = np.array([[0, 0, 255], [255, 0, 0], [0, 255, 0]], np.uint8)
    for occlusion in (True, False):
        res = render_voxels(centres, 1.0, cam, colours, chunk_size=1, occlusion_cull=occlusion, backend=backend)
        assert res.voxel_index[240, 320] == 1
        assert np.all(res.rgb[240, 320] == [255, 0, 0])
        assert res.depth[240, 320] == pytest.approx(10.0)
        assert set(res.visible_voxels().tolist()) == {1}  # both others entirely hidden


@pytest.mark.parametrize("backend", BACKENDS)
def test_voxels_behind_camera_or_outside_are_culled(backend: str) -> None:
    pose = look_at(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    cam = PinholeCamera(K, pose, 640, 480)
    centres = np.array([[-5.0, 0.0, 0.0], [5.0, 50.0, 0.0], [0.01, 0.0, 0.0]])
    assert not render_voxels(centres, 0.2, cam, backend=backend).filled.any()


def test_occlusion_culling_is_exact_on_a_dense_scene() -> None:
    rng = np.random.default_rng(3)
    grid = np.stack(np.meshgrid(np.arange(30), np.arange(-15, 15), np.arange(10), indexing="ij"), -1)
    centres = (grid.reshape(-1, 3) * 0.2 + [4.0, 0.0, -1.0])[rng.random(9000) < 0.6]
    pose = look_at(np.array([0.0, 0.5, 1.0]), np.array([6.0, 0.0, 0.0]))
    cam = PinholeCamera(K, pose, 320, 240)
    a = render_voxels(centres, 0.2, cam, chunk_size=256, occlusion_cull=True, backend="numpy")
    b = render_voxels(centres, 0.2, cam, chunk_size=256, occlusion_cull=False, backend="numpy")
    assert np.array_equal(a.voxel_index, b.voxel_index)
    c = render_voxels(centres, 0.2, cam, occlusion_cull=True, backend="numba")
    d = render_voxels(centres, 0.2, cam, occlusion_cull=False, backend="numba")
    assert np.array_equal(c.voxel_index, a.voxel_index) and np.array_equal(d.voxel_index, a.voxel_index)


def test_point_splat_has_more_holes_than_voxels() -> None:
    grid = np.stack(np.meshgrid(np.arange(60), np.arange(-40, 40), indexing="ij"), -1).reshape(-1, 2) * 0.1
    centres = np.column_stack([np.full(len(grid), 6.0), grid[:, 1], grid[:, 0] - 3.0])
    pose = look_at(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    cam = PinholeCamera(K, pose, 640, 480)
    voxels = render_voxels(centres, 0.1, cam)
    points = render_points(centres, cam)
    assert hole_fraction(voxels.filled) < 0.01 < hole_fraction(points.filled)


def test_culling_keeps_voxels_straddling_the_image_border() -> None:
    # Same voxels rendered into the image and into a 60 px larger canvas: the image is its crop.
    rng = np.random.default_rng(11)
    pose = look_at(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    k = small_k(60.0, 160, 120)
    cam = PinholeCamera(k, pose, 160, 120)
    big_k = k.copy()
    big_k[:2, 2] += 60.0
    big = PinholeCamera(big_k, pose, 280, 240)
    # Directions near the image border (|u - cx| ~ 80 px, |v - cy| ~ 60 px at f = 60).
    depth = rng.uniform(1.0, 4.0, 400)
    tan_u = rng.choice([-1.0, 1.0], 400) * rng.uniform(1.2, 1.45, 400)
    tan_v = rng.uniform(-1.1, 1.1, 400)
    centres = np.column_stack([depth, -tan_u * depth, -tan_v * depth])
    for rect in (0.0, 2.0):
        a = render_voxels(centres, 0.25, cam, rect_max_px=rect, chunk_size=64)
        b = render_voxels(centres, 0.25, big, rect_max_px=rect, chunk_size=64, occlusion_cull=False)
        crop = b.voxel_index[60:180, 60:220]
        assert a.filled.sum() > 500
        assert (a.voxel_index != crop).mean() < 2e-3


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("region", [r for r in range(27) if r != 13])
def test_hull_fill_equals_brute_force_from_every_viewing_region(region: int, backend: str) -> None:
    # The camera centre in each of the 26 regions around the voxel (below / inside / above each slab).
    rng = np.random.default_rng(100 + region)
    side = np.array([region % 3, (region // 3) % 3, region // 9]) - 1
    size = 1.0
    centre = np.array([0.3, -0.2, 0.1])
    offset = np.where(side == 0, rng.uniform(-0.45, 0.45, 3), side * rng.uniform(1.0, 2.5, 3))
    eye = centre + offset * size
    cam = PinholeCamera(small_k(30.0, 80, 60), look_at(eye, centre + rng.normal(0, 0.05, 3),
                                                       up=(0.3, 0.2, 1.0)), 80, 60)
    expected, dist = brute_force_hull(centre, size, cam)
    got = render_voxels(centre[None], size, cam, rect_max_px=0, near=0.01, backend=backend).filled
    assert expected.sum() > 20
    mismatch = got != expected
    assert np.all(np.abs(dist[mismatch]) < 1e-3), np.abs(dist[mismatch]).max()


def assert_same_render(a: render.RenderResult, b: render.RenderResult) -> None:
    """Bit-identical index, depth and colour images."""
    assert np.array_equal(a.voxel_index, b.voxel_index), (a.voxel_index != b.voxel_index).sum()
    assert np.array_equal(a.depth.view(np.uint32), b.depth.view(np.uint32))
    assert np.array_equal(a.rgb, b.rgb)
    assert a.voxel_index.dtype == b.voxel_index.dtype and a.depth.dtype == b.depth.dtype


def random_scene(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Clustered voxels on a 0.2 m grid (walls, blobs, isolated ones) and their colours."""
    rng = np.random.default_rng(seed)
    grid = rng.integers([0, -40, -10], [80, 40, 15], size=(n, 3))
    wall = rng.random(n) < 0.4
    grid[wall, 0] = rng.integers(20, 25)  # a thick wall across the view: occlusion
    centres = np.unique(grid, axis=0) * 0.2 + rng.uniform(-0.1, 0.1, 3)
    colours = rng.integers(0, 256, size=(len(centres), 3), dtype=np.uint8)
    return centres, colours


@pytest.mark.parametrize("seed", range(6))
def test_numba_backend_matches_numpy_reference(seed: int) -> None:
    # Several cameras (skewed intrinsics, image sizes not multiples of the 4 px occlusion block,
    # voxels straddling the border, near voxels with big hulls) and all option combinations.
    centres, colours = random_scene(seed, 6000)
    rng = np.random.default_rng(1000 + seed)
    width, height = [(160, 120), (97, 75), (640, 480), (203, 61), (64, 64), (331, 250)][seed]
    k = small_k(rng.uniform(0.5, 1.2) * width, width, height)
    k[0, 1] = [0.0, 3.5, -7.0][seed % 3]  # skew
    eye = np.array([rng.uniform(-3.0, 1.0), rng.uniform(-2.0, 2.0), rng.uniform(-0.5, 2.5)])
    cam = PinholeCamera(k, look_at(eye, np.array([8.0, 0.0, 0.5]) + rng.normal(0, 0.5, 3)), width, height)
    for rect in (0.0, 2.0, 5.5):
        for occlusion in (True, False):
            for col in (colours, None):
                opts = {"rect_max_px": rect, "occlusion_cull": occlusion}
                a = render_voxels(centres, 0.2, cam, col, backend="numba", **opts)
                b = render_voxels(centres, 0.2, cam, col, backend="numpy", chunk_size=512, **opts)
                assert_same_render(a, b)
                assert a.filled.sum() > 0.05 * width * height


def test_numba_backend_matches_numpy_with_equal_distances() -> None:
    # A grid symmetric about the optical axis: many voxels share the exact same distance (painter key);
    # both backends rank them with numpy's argsort of the same float32 keys, so ties break alike.
    grid = np.stack(np.meshgrid(np.arange(4, 20), np.arange(-12, 13), np.arange(-8, 9), indexing="ij"), -1)
    centres = grid.reshape(-1, 3) * 0.25
    centres = centres[np.random.default_rng(5).random(len(centres)) < 0.3]
    pose = look_at(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    cam = PinholeCamera(small_k(150.0, 200, 150), pose, 200, 150)
    key = (centres * centres).sum(axis=1)
    assert len(np.unique(key)) < len(key) / 4  # ties are common
    colours = np.random.default_rng(6).integers(0, 256, size=(len(centres), 3), dtype=np.uint8)
    for rect in (0.0, 2.0):
        assert_same_render(render_voxels(centres, 0.25, cam, colours, rect_max_px=rect),
                           render_voxels(centres, 0.25, cam, colours, rect_max_px=rect, backend="numpy"))


def test_numba_backend_matches_numpy_on_the_benchmark_superframe() -> None:
    from alignment_synthetic import make_street_scene

    from salt_alignment.rig import PseudoCameraRig, ground_frame

    scene = make_street_scene(voxel_size=0.2)
    colours = (np.repeat(scene.intensity[:, None], 3, axis=1) * 255).astype(np.uint8)
    cameras = PseudoCameraRig.build().cameras(ground_frame([1, 0, 0], [0, 0, 1], 0.0), 6.0, np.deg2rad(20.0))
    visible = 0
    for cam in cameras:
        a = render_voxels(scene.centres, scene.voxel_size, cam, colours)
        assert_same_render(a, render_voxels(scene.centres, scene.voxel_size, cam, colours, backend="numpy"))
        visible += a.visible_count()
    assert visible > 10_000


@pytest.mark.parametrize("backend", BACKENDS)
def test_empty_inputs_render_empty_images(backend: str) -> None:
    cam = PinholeCamera(K, look_at(np.zeros(3), np.array([1.0, 0.0, 0.0])), 64, 48)
    res = render_voxels(np.zeros((0, 3)), 0.2, cam, np.zeros((0, 3), np.uint8), backend=backend)
    assert not res.filled.any() and res.voxel_index.shape == (48, 64) and res.rgb.shape == (48, 64, 3)


def test_unknown_backend_and_short_colours_are_rejected() -> None:
    cam = PinholeCamera(K, look_at(np.zeros(3), np.array([1.0, 0.0, 0.0])), 64, 48)
    centres = np.array([[5.0, 0.0, 0.0], [6.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="backend"):
        render_voxels(centres, 0.2, cam, backend="cuda")
    with pytest.raises(ValueError, match="colours"):  # the compiled kernel does not bounds-check
        render_voxels(centres, 0.2, cam, np.zeros((1, 3), np.uint8))


def test_numba_backend_falls_back_to_numpy_without_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    import salt_alignment

    monkeypatch.setitem(sys.modules, "salt_alignment.render_kernels", None)  # import -> ImportError
    monkeypatch.delattr(salt_alignment, "render_kernels", raising=False)
    monkeypatch.setattr(render, "_numba_missing_warned", False)
    cam = PinholeCamera(K, look_at(np.zeros(3), np.array([1.0, 0.0, 0.0])), 64, 48)
    centres = np.array([[5.0, 0.0, 0.0]])
    with pytest.warns(UserWarning, match="numba unavailable"):
        res = render_voxels(centres, 0.5, cam)
    assert_same_render(res, render_voxels(centres, 0.5, cam, backend="numpy"))
