"""The networks of thesis §6.2 (Fig. 6.2-6.4): auto-encoder, generator, discriminators.

All maps work on flattened, normalised data vectors of length D (bodies: 3 V coordinates;
poses: the chosen rotation features of the moving joints). Encoders, decoders and generators
use PReLU; discriminators use ReLU and spectral normalisation on every linear map (Miyato et
al. 2018), so each layer is 1-Lipschitz.

Bodies (D = 41,154) are handled in a fixed linear chart of K principal coordinates of the
training data (`Basis`): anny's bodies span fewer than 64 dimensions exactly, so this is a
lossless change of variables for the data, it makes a training step cost O(K) instead of
O(D), and decoding a sample costs one (K, D) product. Both our decoder and the baseline
generator output chart coordinates, so the two methods differ only where the discriminator
looks, as in Fig. 6.4.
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
    """A fixed rank-K linear chart of the data: x (D,) = mean + c @ up, c (K,) whitened.

    ``up`` (K, D) holds the principal directions of the training data scaled by their standard
    deviations, so the coordinates c have unit variance. The chart is frozen (buffers, not
    parameters): it is only a change of variables, and with ``weights`` = the variances,
    sum_k weights_k (c_k - c'_k)^2 equals the squared Frobenius distance of the two data
    vectors when both lie in the chart's span (the training data do, to ``kept``).
    """

    def __init__(self, dim: int, rank: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("up", torch.zeros(rank, dim))
        self.register_buffer("weights", torch.ones(rank))

    @property
    def rank(self) -> int:
        return self.up.shape[0]

    @torch.no_grad()
    def initialise(self, data: torch.Tensor) -> float:
        """Fit the chart to ``data`` (n, D) by PCA; returns the fraction of variance kept.

        Directions of (numerically) zero variance are left as zero rows.
        """
        rank = self.rank
        mean = data.mean(0)
        centred = data - mean
        q = min(rank + 8, *centred.shape)
        _, s, v = torch.svd_lowrank(centred, q=q, niter=4)
        s, v = s[:rank], v[:, :rank]
        keep = s > 1e-6 * s[0]
        std = s / max(len(data) - 1, 1) ** 0.5
        self.mean.copy_(mean)
        self.up.zero_()
        self.weights.fill_(0.0)
        k = int(keep.sum())
        self.up[:k] = (v[:, :k] * std[:k]).T
        self.weights[:k] = std[:k] ** 2
        total = float((centred**2).sum())
        return float((s[:k] ** 2).sum()) / total if total > 0 else 1.0

    def down(self, x: torch.Tensor) -> torch.Tensor:
        """(B, D) -> (B, K) whitened coordinates of the projection onto the chart."""
        scale = torch.where(self.weights > 0, self.weights, torch.ones_like(self.weights))
        return ((x - self.mean) @ self.up.T) / scale

    def lift(self, c: torch.Tensor, columns: torch.Tensor | None = None) -> torch.Tensor:
        """(B, K) -> (B, D) data vectors, or only the given ``columns`` of them."""
        if columns is None:
            return self.mean + c @ self.up
        return self.mean[columns] + c @ self.up[:, columns]

    def squared_distance(self, c: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """(B,) squared data-space distances of coordinate rows, without lifting."""
        return ((c - d).square() * self.weights).sum(-1)


class AutoEncoder(nn.Module):
    """Chart coordinates (B, K) -> latent (B, latent) -> (B, K), PReLU MLPs both ways.

    The reconstruction loss of eq. 6.1-6.2 is ``Basis.squared_distance`` of the round trip:
    the squared Frobenius norm in data space, computed in K numbers instead of D.
    """

    def __init__(self, rank: int, hidden: list[int], latent: int):
        super().__init__()
        self.encoder_mlp = _mlp([rank, *hidden, latent], activation="prelu")
        self.decoder_mlp = _mlp([latent, *reversed(hidden), rank], activation="prelu")

    def encode(self, c: torch.Tensor) -> torch.Tensor:
        return self.encoder_mlp(c)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder_mlp(z)

    def forward(self, c: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(c))


class Generator(nn.Module):
    """N(0, I) noise (B, noise) -> (B, out) through a PReLU MLP."""

    def __init__(self, noise: int, hidden: list[int], out: int):
        super().__init__()
        self.noise_dim = noise
        self.mlp = _mlp([noise, *hidden, out], activation="prelu")

    def forward(self, noise: torch.Tensor) -> torch.Tensor:
        return self.mlp(noise)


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
