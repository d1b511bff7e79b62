"""Surface materials and the LiDAR intensity model.

Each material has a mean reflectivity, a spatial texture (cell size and amplitude,
so neighbouring points share a value the way real asphalt or grass patches do) and a
per-point speckle. The returned intensity follows Velodyne/Livox conventions (0..255)
and falls off with range and incidence angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Material:
    name: str
    reflectivity: float      # mean, 0..1
    texture_amplitude: float  # +- around the mean, spatially correlated
    texture_cell: float       # m, size of a texture cell
    speckle: float            # per-point standard deviation
    retro: bool = False       # retro-reflective: little incidence falloff


MATERIAL_LIST: tuple[Material, ...] = (
    Material("asphalt", 0.10, 0.025, 0.6, 0.015),
    Material("paint", 0.62, 0.05, 0.3, 0.05),
    Material("concrete", 0.34, 0.04, 0.5, 0.03),
    Material("grass", 0.24, 0.10, 0.35, 0.07),
    Material("dirt", 0.18, 0.14, 0.15, 0.08),
    Material("brick", 0.30, 0.06, 0.25, 0.04),
    Material("plaster", 0.55, 0.03, 1.0, 0.03),
    Material("glass", 0.06, 0.02, 1.0, 0.02),
    Material("car_paint", 0.45, 0.05, 0.5, 0.06),
    Material("rubber", 0.05, 0.01, 0.2, 0.01),
    Material("foliage", 0.32, 0.12, 0.2, 0.10),
    Material("bark", 0.20, 0.05, 0.1, 0.04),
    Material("metal", 0.40, 0.08, 0.2, 0.05),
    Material("sign", 0.90, 0.03, 0.3, 0.03, retro=True),
    Material("fabric", 0.22, 0.06, 0.1, 0.05),
    Material("skin_cloth", 0.28, 0.10, 0.15, 0.06),
    Material("wood", 0.33, 0.06, 0.15, 0.04),
    Material("tiles", 0.46, 0.05, 0.6, 0.03),
    Material("ceiling_panel", 0.62, 0.04, 0.6, 0.03),
    Material("upholstery", 0.15, 0.04, 0.2, 0.04),
    Material("paving", 0.40, 0.08, 0.3, 0.04),
    # urban_real: the wide, overlapping distributions of real street surfaces (road, parking,
    # sidewalk and lawn read alike; scene_real.py). Appended, so the ids above never change.
    Material("asphalt_worn", 0.19, 0.06, 0.5, 0.05),
    Material("asphalt_patch", 0.14, 0.05, 0.9, 0.045),
    Material("paving_grey", 0.26, 0.07, 0.2, 0.05),
    Material("cobble", 0.23, 0.08, 0.12, 0.06),
    Material("kerb_stone", 0.30, 0.05, 0.3, 0.045),
    Material("grass_lawn", 0.30, 0.09, 0.3, 0.065),
    Material("paint_worn", 0.40, 0.10, 0.2, 0.08),
)
MATERIAL_ID: dict[str, int] = {m.name: i for i, m in enumerate(MATERIAL_LIST)}

_REFLECTIVITY = np.array([m.reflectivity for m in MATERIAL_LIST])
_TEXTURE_AMP = np.array([m.texture_amplitude for m in MATERIAL_LIST])
_TEXTURE_CELL = np.array([m.texture_cell for m in MATERIAL_LIST])
_SPECKLE = np.array([m.speckle for m in MATERIAL_LIST])
_RETRO = np.array([m.retro for m in MATERIAL_LIST])


def mat(name: str) -> int:
    return MATERIAL_ID[name]


def _hash_cells(cells: np.ndarray, salt: np.ndarray) -> np.ndarray:
    """Deterministic uniform [-1, 1) per integer cell (murmur3-style 32-bit mixing)."""
    c = cells.astype(np.uint32)
    h = (c[:, 0] * np.uint32(0x9E3779B1)) ^ (c[:, 1] * np.uint32(0x85EBCA77)) ^ (c[:, 2] * np.uint32(0xC2B2AE3D))
    h ^= salt.astype(np.uint32) * np.uint32(0x27D4EB2F)
    h ^= h >> np.uint32(16)
    h *= np.uint32(0x85EBCA6B)
    h ^= h >> np.uint32(13)
    h *= np.uint32(0xC2B2AE35)
    h ^= h >> np.uint32(16)
    return (h >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 23)) - np.float32(1.0)


def texture(points_world: np.ndarray, material: np.ndarray, scene_salt: int) -> np.ndarray:
    """Spatially correlated texture in [-1, 1]: two octaves of hashed cells."""
    inv_cell = (1.0 / _TEXTURE_CELL[material]).astype(np.float32)[:, None]
    salt = material.astype(np.int64) + np.int64(scene_salt) * 131
    scaled = points_world.astype(np.float32) * inv_cell
    t1 = _hash_cells(np.floor(scaled).astype(np.int32), salt)
    t2 = _hash_cells(np.floor(scaled * np.float32(1.0 / 0.37)).astype(np.int32), salt + 7)
    return 0.7 * t1 + 0.3 * t2


def intensity(points_world: np.ndarray, material: np.ndarray, object_scale: np.ndarray,
              ranges: np.ndarray, cos_incidence: np.ndarray, rng: np.random.Generator,
              scene_salt: int, noise_scale: float = 1.0) -> np.ndarray:
    """Intensity 0..255 (float32, integer-valued like the real sensors' 8-bit field)."""
    material = material.astype(np.intp)
    rho = _REFLECTIVITY[material] * object_scale
    rho = rho + _TEXTURE_AMP[material] * texture(points_world, material, scene_salt)
    rho = rho + _SPECKLE[material] * noise_scale * rng.standard_normal(material.shape[0])
    cos_i = np.clip(cos_incidence, 0.02, 1.0)
    # Partly Lambertian: real surfaces still return at grazing angles.
    angular = np.where(_RETRO[material], 0.85 + 0.15 * cos_i, 0.3 + 0.7 * cos_i)
    falloff = 1.0 / np.sqrt(1.0 + (ranges / 70.0) ** 2)
    value = 255.0 * np.clip(rho, 0.0, 1.0) * angular * (0.55 + 0.45 * falloff)
    return np.clip(np.rint(value), 0, 255).astype(np.float32)


def reflectivity_of(material: np.ndarray) -> np.ndarray:
    return _REFLECTIVITY[material.astype(np.intp)]
