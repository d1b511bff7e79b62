"""A simulated camera: a calibrated pinhole with plumb_bob distortion, rendered by ray casting
the scene the LiDAR sees (same primitives, ground, ceiling and moving objects, same raycaster).

Geometry: OpenCV / ROS conventions. The optical frame has z forward, x right, y down; pixel
(u, v) = (0, 0) is the centre of the top-left pixel. A point X in the optical frame projects as
``cv2.projectPoints(X, 0, 0, K, D)`` with ``D = (k1, k2, p1, p2, k3)`` (plumb_bob). Each pixel's ray
is found by inverting that model on the *distorted* pixel grid, so the CameraInfo's K and D
describe the rendered image exactly (no rectification was applied).

Appearance: an albedo per material (car paint per instance), a spatially correlated texture
from :func:`salt_sim.materials.texture`, Lambert shading with a sun direction plus ambient,
haze towards a sky gradient, sRGB gamma, and Gaussian noise. The night variant keeps ~3 % of
the light and adds heavy sensor noise: the images carry almost nothing.

The camera is a global shutter exposed at the LiDAR frame stamp (the sweep start), so an image
and the cloud of the same frame share a header stamp. Its randomness (foliage depth, noise)
has its own seed, so adding a camera changes nothing in the LiDAR, IMU or ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from salt_sim import materials
from salt_sim.classes import THING_CLASSES
from salt_sim.raycast import cast_rays
from salt_sim.scene import Scene
from salt_sim.sensors import rotation_rpy

CAMERA_CHOICES = ("none", "front", "front-night")
DEFAULT_SIZE = (640, 360)
# Optical frame (z forward, x right, y down) in a body frame (x forward, y left, z up).
OPTICAL_IN_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

# Linear RGB albedo per material (salt_sim.materials.MATERIAL_LIST order; by name, so a new
# material without a colour fails loudly in _albedo_table).
ALBEDO: dict[str, tuple[float, float, float]] = {
    "asphalt": (0.09, 0.09, 0.10), "paint": (0.85, 0.85, 0.80), "concrete": (0.42, 0.41, 0.38),
    "grass": (0.10, 0.28, 0.06), "dirt": (0.30, 0.21, 0.12), "brick": (0.45, 0.16, 0.10),
    "plaster": (0.72, 0.68, 0.58), "glass": (0.10, 0.14, 0.18), "car_paint": (0.5, 0.5, 0.5),
    "rubber": (0.03, 0.03, 0.03), "foliage": (0.07, 0.22, 0.05), "bark": (0.20, 0.13, 0.07),
    "metal": (0.45, 0.47, 0.50), "sign": (0.80, 0.75, 0.10), "fabric": (0.22, 0.20, 0.35),
    "skin_cloth": (0.55, 0.30, 0.22), "wood": (0.40, 0.26, 0.13), "tiles": (0.60, 0.58, 0.55),
    "ceiling_panel": (0.80, 0.80, 0.78), "upholstery": (0.30, 0.10, 0.12), "paving": (0.48, 0.44, 0.40),
    "asphalt_worn": (0.16, 0.16, 0.16), "asphalt_patch": (0.06, 0.06, 0.07), "paving_grey": (0.32, 0.32, 0.33),
    "cobble": (0.30, 0.27, 0.24), "kerb_stone": (0.50, 0.50, 0.48), "grass_lawn": (0.14, 0.33, 0.08),
    "paint_worn": (0.60, 0.60, 0.56),
}
SKY_HORIZON = np.array([0.78, 0.84, 0.92])
SKY_ZENITH = np.array([0.30, 0.50, 0.85])
SUN_DIRECTION = np.array([0.45, 0.30, 0.84]) / np.linalg.norm([0.45, 0.30, 0.84])  # towards the sun, world
AMBIENT = 0.35
HAZE_M = 450.0


def _albedo_table() -> np.ndarray:
    return np.array([ALBEDO[m.name] for m in materials.MATERIAL_LIST], dtype=np.float64)


_ALBEDO = _albedo_table()
_TEXTURE_GAIN = np.clip(np.array([m.texture_amplitude / max(m.reflectivity, 0.05)
                                  for m in materials.MATERIAL_LIST]), 0.05, 0.6)


@dataclass(frozen=True)
class CameraModel:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float]  # plumb_bob k1 k2 p1 p2 k3
    night: bool = False
    max_range: float = 250.0
    noise: float = 2.0          # 8-bit levels, 1 sigma (day)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=np.float64)


@dataclass(frozen=True)
class MountedCamera:
    name: str                 # topics /camera/<name>/image_raw and /camera/<name>/camera_info
    model: CameraModel
    extrinsic: np.ndarray     # 4x4, optical frame in base_link

    @property
    def frame_id(self) -> str:
        return f"camera_{self.name}_optical"


@dataclass
class CameraFrame:
    name: str
    frame_id: str
    stamp_ns: int
    image: np.ndarray         # (H, W, 3) uint8 rgb8
    semantic: np.ndarray      # (H, W) uint16 class id of what each pixel sees (0 = sky / nothing)
    instance: np.ndarray      # (H, W) uint16
    depth: np.ndarray         # (H, W) float32 z in the optical frame (inf = nothing)


def image_topic(name: str) -> str:
    return f"/camera/{name}/image_raw"


def info_topic(name: str) -> str:
    return f"/camera/{name}/camera_info"


def parse_size(value: str) -> tuple[int, int]:
    width, _, height = value.lower().partition("x")
    size = (int(width), int(height))
    if not (16 <= size[0] <= 4096 and 16 <= size[1] <= 4096):
        raise ValueError(f"camera size {value!r}: width and height must be in 16..4096")
    return size


def camera_model(width: int, height: int, night: bool = False) -> CameraModel:
    """About 90 deg horizontal field of view, a little barrel distortion and decentring."""
    f = width / 2.0  # fx = W / (2 tan(45 deg))
    return CameraModel(width, height, f, f, (width - 1) / 2.0 + 0.013 * width, (height - 1) / 2.0 - 0.011 * height,
                       (-0.12, 0.035, 0.0008, -0.0006, -0.004), night)


def make_cameras(setting: str, mount_height: float, size: tuple[int, int] = DEFAULT_SIZE) -> list[MountedCamera]:
    """Cameras of a ``--camera`` setting: none, front (forward-looking, pitched 5 deg down,
    behind the windscreen) or front-night (same, rendered at night)."""
    if setting not in CAMERA_CHOICES:
        raise ValueError(f"unknown camera {setting!r}; choose from {', '.join(CAMERA_CHOICES)}")
    if setting == "none":
        return []
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rotation_rpy(0.0, np.radians(5.0), 0.0) @ OPTICAL_IN_BODY
    extrinsic[:3, 3] = (0.9, 0.0, max(0.6, mount_height - 0.35))
    return [MountedCamera("front", camera_model(*size, night=setting.endswith("night")), extrinsic)]


def undistort_normalized(model: CameraModel, u: np.ndarray, v: np.ndarray, iterations: int = 40) -> np.ndarray:
    """(N, 2) normalised undistorted coordinates (x/z, y/z) of distorted pixels (u, v):
    the fixed-point inversion OpenCV's undistortPoints uses, run to convergence."""
    k1, k2, p1, p2, k3 = model.distortion
    xd = (np.asarray(u, dtype=np.float64) - model.cx) / model.fx
    yd = (np.asarray(v, dtype=np.float64) - model.cy) / model.fy
    x, y = xd.copy(), yd.copy()
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        x, y = (xd - dx) / radial, (yd - dy) / radial
    return np.stack([x, y], axis=1)


def distort_normalized(model: CameraModel, xy: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of normalised undistorted coordinates (the forward plumb_bob model)."""
    k1, k2, p1, p2, k3 = model.distortion
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([model.fx * xd + model.cx, model.fy * yd + model.cy], axis=1)


_RAY_CACHE: dict[CameraModel, np.ndarray] = {}


def pixel_rays(model: CameraModel) -> np.ndarray:
    """(H*W, 3) unit rays in the optical frame, row-major over the distorted pixel grid."""
    rays = _RAY_CACHE.get(model)
    if rays is None:
        v, u = np.mgrid[0:model.height, 0:model.width]
        xy = undistort_normalized(model, u.ravel(), v.ravel())
        rays = np.column_stack([xy, np.ones(len(xy))])
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        _RAY_CACHE[model] = rays
    return rays


def _instance_tint(instance: np.ndarray) -> np.ndarray:
    """A stable car-paint colour per instance id."""
    h = (instance.astype(np.uint32) * np.uint32(2654435761)) >> np.uint32(8)
    palette = np.array([[0.60, 0.05, 0.04], [0.05, 0.12, 0.45], [0.70, 0.70, 0.72], [0.04, 0.04, 0.05],
                        [0.35, 0.36, 0.38], [0.12, 0.30, 0.14], [0.75, 0.55, 0.10], [0.55, 0.55, 0.60]])
    return palette[(h % np.uint32(len(palette))).astype(np.intp)]


def render(scene: Scene, camera: MountedCamera, base_pose: np.ndarray, primitives, stamp_ns: int,
           rng: np.random.Generator) -> CameraFrame:
    """One image of ``camera`` on a vehicle at ``base_pose`` (4x4 base_link in world) among ``primitives``."""
    model = camera.model
    pose = base_pose @ camera.extrinsic
    rays = pixel_rays(model)
    dirs = rays @ pose[:3, :3].T
    origin = pose[:3, 3]
    hits = cast_rays(origin, dirs, primitives, scene.ground, scene.ceiling, model.max_range, rng)
    hit = np.isfinite(hits.t)
    n = rays.shape[0]
    # Sky: a gradient with elevation (indoor scenes have a ceiling, so every ray hits).
    elevation = np.clip(dirs[:, 2], 0.0, 1.0)[:, None]
    colour = SKY_HORIZON * (1.0 - elevation) + SKY_ZENITH * elevation
    idx = np.flatnonzero(hit)
    t = hits.t[idx]
    points = origin + t[:, None] * dirs[idx]
    material = hits.material[idx].astype(np.intp)
    albedo = _ALBEDO[material] * np.minimum(hits.scale[idx], 1.5)[:, None]
    car = (material == materials.mat("car_paint")) & np.isin(hits.semantic[idx], list(THING_CLASSES))
    albedo[car] = _instance_tint(hits.instance[idx][car])
    tex = materials.texture(points, material, scene.seed).astype(np.float64)
    albedo = albedo * (1.0 + _TEXTURE_GAIN[material] * tex)[:, None]
    normal = hits.normal[idx]
    facing = np.einsum("ij,ij->i", normal, dirs[idx])
    normal = np.where((facing > 0)[:, None], -normal, normal)   # the side the camera sees
    light = np.array([0.0, 0.0, 1.0]) if scene.ceiling is not None else SUN_DIRECTION
    lambert = np.clip(normal @ light, 0.0, 1.0)
    diffuse = hits.diffuse[idx]
    lambert[diffuse] = 0.35 + 0.3 * tex[diffuse]     # foliage: self-shadowed leaves
    shade = AMBIENT + (1.0 - AMBIENT) * lambert
    haze = np.exp(-t / HAZE_M)[:, None]
    colour[idx] = albedo * shade[:, None] * haze + colour[idx] * (1.0 - haze)
    if model.night:
        # ~3 % of the light, crushed by a low gain, a dark offset and heavy read noise:
        # the scene is a few levels above black under noise of about 6 levels.
        srgb = 255.0 * np.clip(colour * 0.03, 0.0, 1.0) ** (1.0 / 2.2) * 0.15 + 2.0
        srgb = srgb + rng.normal(0.0, 6.0, srgb.shape)
    else:
        srgb = 255.0 * np.clip(colour, 0.0, 1.0) ** (1.0 / 2.2)
        srgb = srgb + rng.normal(0.0, model.noise, srgb.shape)
    image = np.clip(np.rint(srgb), 0, 255).astype(np.uint8).reshape(model.height, model.width, 3)
    semantic = np.zeros(n, np.uint16)
    instance = np.zeros(n, np.uint16)
    semantic[idx] = hits.semantic[idx]
    instance[idx] = hits.instance[idx]
    depth = np.full(n, np.inf, np.float32)
    depth[idx] = t * rays[idx, 2]
    shape = (model.height, model.width)
    return CameraFrame(camera.name, camera.frame_id, stamp_ns, image, semantic.reshape(shape),
                       instance.reshape(shape), depth.reshape(shape))
