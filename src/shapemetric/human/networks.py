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
import torch.nn.functional as F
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


# -- joint positions of pose features, differentiable (the joint-position discriminator) -----
def _elementary(axis: str, angle: torch.Tensor) -> torch.Tensor:
    """(...,) angles -> (..., 3, 3) rotations about the x, y or z axis."""
    c, s = torch.cos(angle), torch.sin(angle)
    one, zero = torch.ones_like(angle), torch.zeros_like(angle)
    rows = {
        "X": ((one, zero, zero), (zero, c, -s), (zero, s, c)),
        "Y": ((c, zero, s), (zero, one, zero), (-s, zero, c)),
        "Z": ((c, -s, zero), (s, c, zero), (zero, zero, one)),
    }[axis]
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)


def feature_rotations(features: torch.Tensor, representation: str, orders=()) -> torch.Tensor:
    """(B, M*d) pose features -> (B, M, 3, 3) rotations, as `poses.decode` does in numpy:
    expmap by the matrix exponential, rot6d by Gram-Schmidt, euler as intrinsic rotations in
    each joint's order (``orders``, M of them)."""
    if representation == "expmap":
        v = features.reshape(len(features), -1, 3)
        zero = torch.zeros_like(v[..., 0])
        hat = torch.stack(
            [
                torch.stack([zero, -v[..., 2], v[..., 1]], -1),
                torch.stack([v[..., 2], zero, -v[..., 0]], -1),
                torch.stack([-v[..., 1], v[..., 0], zero], -1),
            ],
            dim=-2,
        )
        return torch.linalg.matrix_exp(hat)
    if representation == "rot6d":
        f = features.reshape(len(features), -1, 6)
        b1 = F.normalize(f[..., :3], dim=-1, eps=1e-12)
        b2 = f[..., 3:] - (b1 * f[..., 3:]).sum(-1, keepdim=True) * b1
        b2 = F.normalize(b2, dim=-1, eps=1e-12)
        return torch.stack([b1, b2, torch.cross(b1, b2, dim=-1)], dim=-1)
    if representation == "euler":
        a = features.reshape(len(features), -1, 3)
        out = []
        for j, order in enumerate(orders):
            r = _elementary(order[0], a[:, j, 0])
            r = r @ _elementary(order[1], a[:, j, 1]) @ _elementary(order[2], a[:, j, 2])
            out.append(r)
        return torch.stack(out, dim=1)
    raise ValueError(f"unknown pose representation {representation!r}")


class JointPositions(nn.Module):
    """Pose features (B, M*d) -> (B, J*3) joint positions on a skeleton, root at the origin,
    divided by ``scale`` (the real poses' spread, set by the trainer): forward kinematics in
    the column-vector convention of `kinematics.global_transforms`, differentiable.

    ``moving`` (M,) are the joints the features hold; the others keep the identity.
    """

    def __init__(self, parents, moving, representation: str, orders=()):
        super().__init__()
        self.parents = [int(p) for p in parents]
        self.moving = [int(j) for j in moving]
        self.representation = representation
        self.orders = tuple(orders)
        self.register_buffer("offsets", torch.zeros(len(self.parents), 3))
        self.register_buffer("scale", torch.ones(()))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        local = feature_rotations(features, self.representation, self.orders)
        eye = torch.eye(3, dtype=features.dtype, device=features.device)
        rotations = [eye.expand(len(features), 3, 3)] * len(self.parents)
        for i, j in enumerate(self.moving):
            rotations[j] = local[:, i]
        glob = [rotations[0]]
        position = [torch.zeros(len(features), 3, dtype=features.dtype, device=features.device)]
        for j in range(1, len(self.parents)):
            p = self.parents[j]
            glob.append(glob[p] @ rotations[j])
            position.append(position[p] + glob[p] @ self.offsets[j])
        return torch.stack(position, dim=1).reshape(len(features), -1) / self.scale
