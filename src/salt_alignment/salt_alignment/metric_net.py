"""Metric network through deep fast clustering (SALT Sec. 3.3.1, Eqs. freq, HK, HI, lossce, dis, recon).

* Input: frequency features F = xi(D) = |DFT(D)| / max |DFT(D)| (Eq. freq) of gray crops of the
  preset size; the network sees log10(F) rescaled (the magnitudes span decades).
* f_theta: a small ResNet-18-like backbone (4 stages x 2 basic blocks); f_c: MLP classification
  head; f_r: reconstruction head (decodes the embedding back to a pooled xi(x)).
* Stage 1 (Eq. loss1): pseudo-labels from k-means on the frequency-histogram statistics Gamma
  (Eq. HK / HI), trained with l_ce (Eq. lossce).
* Stage 2 (Eq. loss2): w1 l_ce + w2 l_recon (Eq. recon) + w3 l_dis (Eq. dis, distance to the cluster
  centre of the previous epoch); at each epoch end the pseudo-labels are re-assigned by k-means on
  the f_theta features (matched to the previous labels so f_c stays consistent).
* h(.) = distance of f_theta(xi(image)) to the nearest cluster centre: ``MetricDistance`` plugs into
  the t optimisation (Eq. t) as a ``TextureDistance``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.cluster.vq import kmeans2
from scipy.optimize import linear_sum_assignment
from torch import nn
from torch.nn import functional as fn

from .texture_distance import histogram_feature, to_gray


@dataclass(frozen=True)
class MetricConfig:
    size: int = 64  # crop side (pixels) fed to the DFT
    widths: tuple[int, ...] = (8, 16, 32, 64)  # channels of the 4 ResNet stages
    embedding: int = 32
    clusters: int = 8
    recon_size: int = 16  # side of the pooled xi(x) the reconstruction head predicts
    epochs_stage1: int = 6
    epochs_stage2: int = 6
    batch_size: int = 64
    lr: float = 2e-3
    w_ce: float = 1.0  # w1
    w_recon: float = 1.0  # w2
    w_dis: float = 0.1  # w3
    seed: int = 0


def spectrum_input(gray: np.ndarray) -> np.ndarray:
    """Network input of one gray crop: log10 of xi (Eq. freq), DC centred, scaled to about [0, 1]."""
    magnitude = np.abs(np.fft.fftshift(np.fft.fft2(gray - 0.0)))
    xi = magnitude / max(float(magnitude.max()), 1e-12)
    return (np.log10(xi + 1e-5) / 5.0 + 1.0).astype(np.float32)


class BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.skip = (nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))
                     if stride != 1 or c_in != c_out else nn.Identity())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = fn.relu(self.bn1(self.conv1(x)))
        return fn.relu(self.bn2(self.conv2(y)) + self.skip(x))


class MetricNet(nn.Module):
    """f_theta (ResNet-18 layout, small widths) with the heads f_c and f_r."""

    def __init__(self, config: MetricConfig = MetricConfig()) -> None:
        super().__init__()
        w = config.widths
        self.stem = nn.Sequential(nn.Conv2d(1, w[0], 3, 1, 1, bias=False), nn.BatchNorm2d(w[0]), nn.ReLU())
        layers: list[nn.Module] = []
        c_in = w[0]
        for i, c_out in enumerate(w):
            layers += [BasicBlock(c_in, c_out, 1 if i == 0 else 2), BasicBlock(c_out, c_out, 1)]
            c_in = c_out
        self.stages = nn.Sequential(*layers)
        self.project = nn.Linear(w[-1], config.embedding)
        self.f_c = nn.Sequential(nn.Linear(config.embedding, 64), nn.ReLU(), nn.Linear(64, config.clusters))
        r = config.recon_size
        self.f_r = nn.Sequential(nn.Linear(config.embedding, 32 * (r // 4) ** 2), nn.ReLU(),
                                 nn.Unflatten(1, (32, r // 4, r // 4)),
                                 nn.ConvTranspose2d(32, 16, 4, 2, 1), nn.ReLU(),
                                 nn.ConvTranspose2d(16, 1, 4, 2, 1))

    def f_theta(self, x: torch.Tensor) -> torch.Tensor:
        y = self.stages(self.stem(x))
        # Unit-length embeddings keep l_dis and the k-means distances bounded.
        return fn.normalize(self.project(y.mean(dim=(2, 3))), dim=1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        z = self.f_theta(x)
        return z, self.f_c(z), self.f_r(z)


def random_crops(images: Sequence[np.ndarray], per_image: int, size: int, seed: int = 0) -> np.ndarray:
    """D_sample: random square crops (side 30-100 % of the shorter image side) resampled to
    ``size``, gray in [0, 1], random horizontal flips. Returns (N, size, size) float32."""
    rng = np.random.default_rng(seed)
    crops = []
    for image in images:
        gray = to_gray(image, image.shape[:2])
        rows, cols = gray.shape
        for _ in range(per_image):
            side = int(rng.uniform(0.3, 1.0) * min(rows, cols))
            r0, c0 = rng.integers(0, rows - side + 1), rng.integers(0, cols - side + 1)
            crop = to_gray(gray[r0:r0 + side, c0:c0 + side], (size, size))
            crops.append(crop[:, ::-1] if rng.random() < 0.5 else crop)
    return np.stack(crops).astype(np.float32)


def _inputs(crops: np.ndarray) -> np.ndarray:
    return np.stack([spectrum_input(c) for c in crops])[:, None]


def _recon_target(inputs: np.ndarray, size: int) -> np.ndarray:
    t = torch.from_numpy(inputs)
    return fn.adaptive_avg_pool2d(t, size).numpy()


def _kmeans(data: np.ndarray, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    centres, labels = kmeans2(data.astype(np.float64), k, minit="++", seed=seed)
    return centres, labels


def _match_labels(old: np.ndarray, new: np.ndarray, k: int) -> np.ndarray:
    """Permute new cluster ids to agree best with the old ones (Hungarian on the overlap)."""
    overlap = np.zeros((k, k))
    np.add.at(overlap, (new, old), 1)
    rows, cols = linear_sum_assignment(-overlap)
    perm = np.arange(k)
    perm[rows] = cols
    return perm[new]


@dataclass
class TrainingLog:
    stage1_ce: list[float]
    stage2_ce: list[float]
    stage2_recon: list[float]
    stage2_dis: list[float]


def train_metric(crops: np.ndarray, config: MetricConfig = MetricConfig(), log=print,
                 threads: int | None = 1) -> tuple[MetricNet, np.ndarray, TrainingLog]:
    """Two-stage deep fast clustering on gray crops (N, S, S). Returns the network (eval mode), the
    cluster centres in feature space (clusters, embedding) and the per-epoch losses. ``threads``:
    torch intra-op threads (1 is fastest on a small shared machine; None keeps torch's choice)."""
    if threads is not None:
        torch.set_num_threads(threads)
    torch.manual_seed(config.seed)
    inputs = _inputs(crops)
    recon = _recon_target(inputs, config.recon_size)
    # Stage-1 pseudo-labels: k-means on Gamma (Eq. HK / HI) of xi.
    gamma = np.stack([histogram_feature(10 ** ((x[0] - 1.0) * 5.0)) for x in inputs])
    _, labels = _kmeans(gamma, config.clusters, config.seed)
    net = MetricNet(config)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    x_all, r_all = torch.from_numpy(inputs), torch.from_numpy(recon)
    n = len(inputs)
    gen = torch.Generator().manual_seed(config.seed)
    history = TrainingLog([], [], [], [])
    centres = torch.zeros(config.clusters, config.embedding)

    def features() -> np.ndarray:
        net.eval()
        with torch.no_grad():
            out = torch.cat([net.f_theta(x_all[i:i + 256]) for i in range(0, n, 256)]).numpy()
        net.train()
        return out

    for epoch in range(config.epochs_stage1 + config.epochs_stage2):
        stage2 = epoch >= config.epochs_stage1
        y_all = torch.from_numpy(labels.astype(np.int64))
        sums = np.zeros(3)
        for idx in torch.randperm(n, generator=gen).split(config.batch_size):
            z, logits, rec = net(x_all[idx])
            l_ce = fn.cross_entropy(logits, y_all[idx])  # Eq. lossce
            loss = l_ce
            l_recon = l_dis = torch.zeros(())
            if stage2:
                l_recon = ((rec - r_all[idx]) ** 2).flatten(1).sum(1).mean()  # Eq. recon
                l_dis = ((z - centres[y_all[idx]]) ** 2).sum(1).mean()  # Eq. dis
                loss = config.w_ce * l_ce + config.w_recon * l_recon + config.w_dis * l_dis  # Eq. loss2
            opt.zero_grad()
            loss.backward()
            opt.step()
            sums += np.array([l_ce.item(), l_recon.item(), l_dis.item()]) * len(idx)
        ce, rc, ds = sums / n
        feats = features()
        if stage2 or epoch == config.epochs_stage1 - 1:
            # Pseudo-labels re-assigned by k-means on f_theta features at the epoch end.
            _, new = _kmeans(feats, config.clusters, config.seed + epoch)
            labels = _match_labels(labels, new, config.clusters)
        centres = torch.from_numpy(np.stack([
            feats[labels == k].mean(axis=0) if np.any(labels == k) else feats.mean(axis=0)
            for k in range(config.clusters)]).astype(np.float32))
        if stage2:
            history.stage2_ce.append(ce)
            history.stage2_recon.append(rc)
            history.stage2_dis.append(ds)
            log(f"stage 2 epoch {epoch - config.epochs_stage1 + 1}: ce {ce:.4f} recon {rc:.4f} dis {ds:.4f}")
        else:
            history.stage1_ce.append(ce)
            log(f"stage 1 epoch {epoch + 1}: ce {ce:.4f}")
    net.eval()
    return net, centres.numpy(), history


def save_model(path: Path, net: MetricNet, centres: np.ndarray, config: MetricConfig) -> None:
    """Weights in float16 (small file), cluster centres and the config."""
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in net.state_dict().items()}
    torch.save({"state_dict": state, "centres": torch.from_numpy(centres), "config": asdict(config)},
               Path(path))


def load_model(path: Path) -> tuple[MetricNet, np.ndarray, MetricConfig]:
    blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    cfg = dict(blob["config"])
    cfg["widths"] = tuple(cfg["widths"])
    config = MetricConfig(**cfg)
    net = MetricNet(config)
    net.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in blob["state_dict"].items()})
    net.eval()
    return net, blob["centres"].float().numpy(), config


def _centre_square(image: np.ndarray, size: int) -> np.ndarray:
    gray = to_gray(image, image.shape[:2])
    rows, cols = gray.shape
    side = min(rows, cols)
    r0, c0 = (rows - side) // 2, (cols - side) // 2
    return to_gray(gray[r0:r0 + side, c0:c0 + side], (size, size))


class MetricDistance:
    """h(.) of Eq. t from a trained model: distance of f_theta(xi(image)) to the nearest centre.
    Images are centre-cropped to a square and resampled to the training crop size."""

    def __init__(self, net: MetricNet, centres: np.ndarray, config: MetricConfig) -> None:
        self.net, self.centres, self.config = net, torch.from_numpy(np.asarray(centres, np.float32)), config

    @classmethod
    def load(cls, path: Path) -> MetricDistance:
        return cls(*load_model(path))

    def embed(self, images: Sequence[np.ndarray]) -> torch.Tensor:
        crops = np.stack([_centre_square(img, self.config.size) for img in images])
        with torch.no_grad():
            return self.net.f_theta(torch.from_numpy(_inputs(crops)))

    def __call__(self, images: Sequence[np.ndarray]) -> np.ndarray:
        z = self.embed(images)
        return torch.cdist(z, self.centres).min(dim=1).values.numpy().astype(np.float64)


def bundled_model_path() -> Path:
    """The small model shipped with the package (see ``models/README.md`` for the rebuild command)."""
    return Path(__file__).resolve().parent / "models" / "metric_small.pt"
