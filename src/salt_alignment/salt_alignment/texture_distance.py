"""The texture distance h(.) of Eq. t and the frequency statistics it is built on (SALT Sec. 3.3.1).

* ``to_gray`` + ``frequency_features``: xi(D) = |DFT(D)| / max |DFT(D)| of a resampled gray image (Eq. freq);
* ``histogram_feature``: Gamma, the mean of xi over logarithmic frequency-magnitude bins (Eq. HK / HI);
* ``TextureDistance``: the interface of h; ``FrequencyStatisticsDistance`` is the network-free h (distance
  of an image's Gamma to k-means centres of reference images), ``metric_net.MetricDistance`` the trained one.

Shared by the optimisation (``optimise``) and the metric network (``metric_net``, whose stage-1
pseudo-labels are k-means clusters of Gamma).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy import ndimage
from scipy.cluster.vq import kmeans2

__all__ = [
    "FEATURE_SIZE",
    "FrequencyStatisticsDistance",
    "TextureDistance",
    "frequency_features",
    "histogram_feature",
    "image_descriptor",
    "pink_noise_images",
    "to_gray",
]


class TextureDistance(Protocol):
    """h(.): distance of each image (H, W, 3) uint8 to the reference (VFM training) domain."""

    def __call__(self, images: Sequence[np.ndarray]) -> np.ndarray: ...


FEATURE_SIZE = (96, 128)  # images are resampled to this size before the DFT


def to_gray(image: np.ndarray, size: tuple[int, int] = FEATURE_SIZE) -> np.ndarray:
    """RGB uint8 (or gray) -> float gray in [0, 1] resampled to ``size`` (rows, cols)."""
    img = np.asarray(image, dtype=np.float32)
    gray = img @ np.array([0.299, 0.587, 0.114], dtype=np.float32) if img.ndim == 3 else img
    gray = gray / 255.0 if gray.max(initial=0.0) > 1.0 else gray
    zoom = (size[0] / gray.shape[0], size[1] / gray.shape[1])
    return ndimage.zoom(gray, zoom, order=1, grid_mode=True, mode="nearest")[: size[0], : size[1]]


def frequency_features(gray: np.ndarray) -> np.ndarray:
    """Eq. freq: xi(D) = |DFT(D)| / max |DFT(D)|, DC at the centre (fftshift)."""
    magnitude = np.abs(np.fft.fftshift(np.fft.fft2(gray)))
    return magnitude / max(float(magnitude.max()), 1e-12)


def _radial_bins(shape: tuple[int, int], n_bins: int) -> np.ndarray:
    rows, cols = shape
    fy = (np.arange(rows) - rows // 2) / rows
    fx = (np.arange(cols) - cols // 2) / cols
    radius = np.hypot(fy[:, None], fx[None, :]) / 0.5  # 1 at the Nyquist frequency of each axis
    # Bin edges m_k spaced logarithmically: natural-image spectra fall off as a power law.
    edges = np.concatenate([[0.0], np.geomspace(1.0 / min(rows, cols), np.sqrt(2.0), n_bins)])
    return np.clip(np.searchsorted(edges, radius, side="right") - 1, 0, n_bins - 1)


def histogram_feature(features: np.ndarray, n_bins: int = 16) -> np.ndarray:
    """Eq. HK / HI: gamma_k = mean(I_[m_k, m_k+1)(Freq(F)) * F) over frequency-magnitude bins k;
    Gamma = [gamma_0 .. gamma_K]. Returned as log10 (the spectrum spans decades)."""
    bins = _radial_bins(features.shape, n_bins)
    gamma = np.bincount(bins.ravel(), weights=features.ravel(), minlength=n_bins) / features.size
    return np.log10(gamma + 1e-9)


def image_descriptor(image: np.ndarray, n_bins: int = 16) -> np.ndarray:
    return histogram_feature(frequency_features(to_gray(image)), n_bins)


def pink_noise_images(n: int, seed: int = 0, size: tuple[int, int] = FEATURE_SIZE) -> list[np.ndarray]:
    """Stand-in natural images: amplitude spectra ~ 1 / f^beta with beta in [0.8, 1.4] (the
    statistics of natural photographs), uint8 gray."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(size[0])[:, None]
    fx = np.fft.fftfreq(size[1])[None, :]
    radius = np.hypot(fy, fx)
    radius[0, 0] = 1.0
    images = []
    for _ in range(n):
        beta = rng.uniform(0.8, 1.4)
        spectrum = radius**-beta * np.exp(2j * np.pi * rng.random(size))
        spectrum[0, 0] = 0.0
        img = np.real(np.fft.ifft2(spectrum))
        img = (img - img.min()) / (np.ptp(img) + 1e-12)
        images.append((img * 255).astype(np.uint8))
    return images


@dataclass
class FrequencyStatisticsDistance:
    """Network-free h: L2 distance of an image's Gamma (Eq. HI) to the nearest of k reference centres
    (k-means of the Gamma of reference images, as in the metric network's stage-1 pseudo-labels)."""

    centres: np.ndarray
    n_bins: int = 16

    @classmethod
    def from_images(cls, images: Sequence[np.ndarray], n_clusters: int = 8, n_bins: int = 16,
                    seed: int = 0) -> FrequencyStatisticsDistance:
        desc = np.stack([image_descriptor(img, n_bins) for img in images])
        k = min(n_clusters, len(desc))
        centres, _ = kmeans2(desc, k, minit="++", seed=seed)
        return cls(centres=centres, n_bins=n_bins)

    @classmethod
    def natural_default(cls, n_clusters: int = 8) -> FrequencyStatisticsDistance:
        """Reference centres from 1/f pink-noise images (used until a metric model is trained)."""
        return cls.from_images(pink_noise_images(64), n_clusters)

    def __call__(self, images: Sequence[np.ndarray]) -> np.ndarray:
        desc = np.stack([image_descriptor(img, self.n_bins) for img in images])
        d = np.linalg.norm(desc[:, None, :] - self.centres[None, :, :], axis=2)
        return d.min(axis=1)
