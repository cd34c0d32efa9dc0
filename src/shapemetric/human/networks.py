"""The networks of thesis §6.2 (Fig. 6.2-6.4): auto-encoder, generator, discriminators.

All maps work on flattened, normalised data vectors of length D (bodies: 3 V coordinates;
poses: the chosen rotation features of the moving joints). Encoders, decoders and generators
use PReLU; discriminators use ReLU and spectral normalisation on every linear map (Miyato et
al. 2018), so each layer is 1-Lipschitz.

The outer layer of the auto-encoder (and of the geometry-space generator) is a rank-K linear
map between the data space and K "basis" coordinates, initialised from the principal
components of the training data. Every MLP decoder ends in a linear map; giving it a
narrow, well-initialised one makes training converge in minutes on a CPU and decoding
cost O(K D) per sample.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn.utils.parametrizations import spectral_norm


def _mlp(widths: list[int], *, activation: str, normalise: bool = False) -> nn.Sequential:
    """Linear layers of the given widths with PReLU/ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
        linear = nn.Linear(a, b)
        layers.append(spectral_norm(linear) if normalise else linear)
        if i < len(widths) - 2:
            layers.append(nn.PReLU(b) if activation == "prelu" else nn.ReLU())
    return nn.Sequential(*layers)


class Basis(nn.Module):
    """The rank-K linear layers between data (D,) and basis coordinates (K,).

    ``encode(x) = (x - mean) @ P`` and ``decode(c) = mean + c @ P.T`` with P (D, K) initialised
    to orthonormal principal directions scaled so the coordinates have unit variance.
    """

    def __init__(self, dim: int, rank: int):
        super().__init__()
        self.down = nn.Linear(dim, rank)
        self.up = nn.Linear(rank, dim)

    @torch.no_grad()
    def initialise(self, data: torch.Tensor) -> float:
        """Set both maps from a PCA of ``data`` (n, D); returns the variance fraction kept."""
        rank = self.down.out_features
        mean = data.mean(0)
        centred = data - mean
        q = min(rank + 8, *centred.shape)
        _, s, v = torch.svd_lowrank(centred, q=q, niter=4)
        k = min(rank, v.shape[1])
        scale = s[:k] / max(len(data) - 1, 1) ** 0.5
        scale = torch.clamp(scale, min=1e-6)
        self.down.weight.zero_()
        self.down.weight[:k] = v[:, :k].T / scale[:, None]
        self.down.bias.copy_(-(mean @ self.down.weight.T))
        self.up.weight.zero_()
        self.up.weight[:, :k] = v[:, :k] * scale[None, :]
        self.up.bias.copy_(mean)
        total = float((centred**2).sum())
        return float((s[:k] ** 2).sum()) / total if total > 0 else 1.0


class AutoEncoder(nn.Module):
    """x (B, D) -> z (B, latent) -> x (B, D); eq. 6.1-6.2 is the squared error of the round trip."""

    def __init__(self, dim: int, rank: int, hidden: list[int], latent: int):
        super().__init__()
        self.basis = Basis(dim, rank)
        self.encoder_mlp = _mlp([rank, *hidden, latent], activation="prelu")
        self.decoder_mlp = _mlp([latent, *reversed(hidden), rank], activation="prelu")

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return self.encoder_mlp(self.basis.down(x))

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.basis.up(self.decoder_mlp(z))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(x))


class Generator(nn.Module):
    """N(0, I) noise (B, noise) -> (B, out) through a PReLU MLP; an optional basis lifts to D."""

    def __init__(self, noise: int, hidden: list[int], out: int, basis: Basis | None = None):
        super().__init__()
        self.noise_dim = noise
        self.mlp = _mlp([noise, *hidden, out], activation="prelu")
        self.basis = basis

    def forward(self, noise: torch.Tensor) -> torch.Tensor:
        out = self.mlp(noise)
        return self.basis.up(out) if self.basis is not None else out


class Discriminator(nn.Module):
    """(B, dim) -> (B,) logits; ReLU MLP with every linear map spectrally normalised."""

    def __init__(self, dim: int, hidden: list[int]):
        super().__init__()
        self.mlp = _mlp([dim, *hidden, 1], activation="relu", normalise=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x).squeeze(-1)


class PointDiscriminator(nn.Module):
    """Fig. 6.4 (left): shared per-point ReLU MLP, max-pool over points, then an MLP.

    Input (B, P, 3) point coordinates in any order; spectral norm on every linear map.
    """

    def __init__(self, point_hidden: list[int], hidden: list[int]):
        super().__init__()
        self.point_mlp = _mlp([3, *point_hidden], activation="relu", normalise=True)
        self.head = _mlp([point_hidden[-1], *hidden, 1], activation="relu", normalise=True)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        features = torch.relu(self.point_mlp(points)).amax(dim=1)
        return self.head(features).squeeze(-1)


def spectral_norms(module: nn.Module) -> list[float]:
    """The largest singular value of every spectrally normalised weight in ``module``."""
    norms = []
    for layer in module.modules():
        if isinstance(layer, nn.Linear) and hasattr(layer, "parametrizations"):
            norms.append(float(torch.linalg.matrix_norm(layer.weight.detach(), ord=2)))
    return norms
