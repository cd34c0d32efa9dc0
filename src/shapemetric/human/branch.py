"""One prior branch (shape or pose): its networks, data normalisation and one training cycle.

A branch is either ``latent`` (thesis §6.2: auto-encoder, then a GAN in its latent space)
or ``geometry`` (the baseline of Fig. 6.4: the GAN works on the data vectors themselves,
with a max-pooled point discriminator for bodies and an MLP discriminator for poses).
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F
from torch import nn

from .networks import (
    AutoEncoder,
    Basis,
    Discriminator,
    Generator,
    JointPositions,
    PointDiscriminator,
)

KINDS = ("shape", "pose")
METHODS = ("latent", "geometry")


@dataclasses.dataclass
class BranchConfig:
    """Sizes and training settings of one branch; stored in a model's ``config.json``."""

    kind: str  # "shape" (bodies, D = 3 V) or "pose" (rotation features of the moving joints)
    method: str  # "latent" (ours) or "geometry" (baseline)
    dim: int  # D, the length of one data vector
    rank: int = 64  # K, width of the PCA-initialised outer linear map
    hidden: tuple[int, ...] = (256, 256)
    latent: int = 16  # auto-encoder latent size (latent method)
    noise: int = 16  # generator input size
    generator_hidden: tuple[int, ...] = (256, 256)
    discriminator_hidden: tuple[int, ...] = (256, 256)
    # the geometry-space body discriminator: per-point widths and the random vertices it sees
    # each step (sized so a baseline step costs about 0.07 s on a 2-core CPU)
    point_hidden: tuple[int, ...] = (16, 32, 64)
    points_per_step: int = 512
    batch: int = 64
    learning_rate: float = 1e-4
    # pose branches (latent method): a second discriminator on the joint positions of decoded
    # samples, its generator loss weighted by joint_weight (0: none), on this skeleton
    joint_weight: float = 0.0
    parents: tuple[int, ...] = ()  # the skeleton's joint tree
    moving: tuple[int, ...] = ()  # the joints the features hold, in order
    representation: str = ""  # the features' rotation representation
    orders: tuple[str, ...] = ()  # Euler orders of the moving joints (euler features)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"branch kind must be one of {KINDS}, not {self.kind!r}")
        if self.method not in METHODS:
            raise ValueError(f"branch method must be one of {METHODS}, not {self.method!r}")
        for name in ("hidden", "generator_hidden", "discriminator_hidden", "point_hidden"):
            setattr(self, name, tuple(int(w) for w in getattr(self, name)))
        self.parents = tuple(int(p) for p in self.parents)
        self.moving = tuple(int(j) for j in self.moving)
        self.orders = tuple(str(o) for o in self.orders)
        if self.joint_weight and (self.kind != "pose" or self.method != "latent"):
            raise ValueError("a joint-position discriminator is for latent pose branches")
        if self.joint_weight and not (self.parents and self.moving and self.representation):
            raise ValueError("a joint-position discriminator needs the skeleton and features")
        self.rank = min(self.rank, self.dim)


class Branch(nn.Module):
    """Networks of one branch plus the normalisation ``(x - offset) / scale`` of its data."""

    def __init__(self, config: BranchConfig):
        super().__init__()
        self.config = config
        c = config
        self.register_buffer("offset", torch.zeros(c.dim))
        self.register_buffer("scale", torch.ones(c.dim))
        self.basis = Basis(c.dim, c.rank)
        if c.method == "latent":
            self.autoencoder = AutoEncoder(c.rank, list(c.hidden), c.latent)
            self.generator = Generator(c.noise, list(c.generator_hidden), c.latent)
            self.discriminator = Discriminator(c.latent, list(c.discriminator_hidden))
            if c.joint_weight:
                self.joints = JointPositions(c.parents, c.moving, c.representation, c.orders)
                self.joint_discriminator = Discriminator(
                    3 * len(c.parents), list(c.discriminator_hidden)
                )
        else:
            self.autoencoder = None
            self.generator = Generator(c.noise, list(c.generator_hidden), c.rank)
            if c.kind == "shape":
                self.discriminator = PointDiscriminator(
                    list(c.point_hidden), list(c.discriminator_hidden)
                )
            else:
                self.discriminator = Discriminator(c.dim, list(c.discriminator_hidden))

    # -- data space ------------------------------------------------------------------------
    @torch.no_grad()
    def fit_normalisation(self, data: torch.Tensor) -> float:
        """Set the normalisation and fit the PCA chart; returns the variance fraction kept.

        Bodies are centred on their mean centroid and divided by one scalar (so they stay
        bodies, as the point discriminator needs); pose features are standardised per value.
        """
        if self.config.kind == "shape":
            points = data.reshape(len(data), -1, 3)
            centroid = points.mean(dim=(0, 1))
            self.offset.copy_(centroid.repeat(points.shape[1]))
            self.scale.fill_(float((points - centroid).square().sum(-1).mean().sqrt()))
        else:
            self.offset.copy_(data.mean(0))
            self.scale.copy_(data.std(0).clamp(min=1e-3))
        return self.basis.initialise(self.normalise(data))

    def normalise(self, data: torch.Tensor) -> torch.Tensor:
        return (data - self.offset) / self.scale

    def denormalise(self, data: torch.Tensor) -> torch.Tensor:
        return data * self.scale + self.offset

    # -- sampling --------------------------------------------------------------------------
    def coordinates(self, data: torch.Tensor) -> torch.Tensor:
        """(B, D) data vectors -> (B, K) chart coordinates."""
        return self.basis.down(self.normalise(data))

    def sample_coordinates(self, noise: torch.Tensor) -> torch.Tensor:
        """(B, noise) standard normal draws -> (B, K) chart coordinates of samples."""
        out = self.generator(noise)
        return self.autoencoder.decode(out) if self.autoencoder is not None else out

    def sample(self, noise: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
        """(B, noise) standard normal draws -> (B, D) data vectors in data units.

        Lifting and de-normalising are folded into one matrix product written straight
        into ``out`` (B, D) when given: decoding costs one (B, K) x (K, D) product.
        """
        weight = self.basis.up * self.scale
        bias = self.offset + self.scale * self.basis.mean
        return torch.addmm(bias, self.sample_coordinates(noise), weight, out=out)

    def joint_positions(self, latent: torch.Tensor) -> torch.Tensor:
        """(B, latent) codes -> (B, J*3) scaled joint positions of their decoded poses."""
        return self.joints(self.denormalise(self.basis.lift(self.autoencoder.decode(latent))))

    def reconstruct(self, data: torch.Tensor) -> torch.Tensor:
        """(B, D) -> (B, D) auto-encoder round trip in data units (latent method only)."""
        return self.denormalise(self.basis.lift(self.autoencoder(self.coordinates(data))))

    # -- the discriminator's view ----------------------------------------------------------
    def _critic_input(self, x: torch.Tensor, points: torch.Tensor | None):
        """Latent method: latent codes as they are. Geometry method: the data vectors
        (lifted from chart coordinates), as point clouds of the ``points`` vertices for
        bodies."""
        if self.config.method == "latent":
            return x
        if self.config.kind == "shape":
            columns = None
            if points is not None:
                xyz = torch.arange(3, device=points.device)
                columns = (3 * points[:, None] + xyz).ravel()
            lifted = self.basis.lift(x, columns)
            return lifted.reshape(len(x), -1, 3)
        return self.basis.lift(x)


class BranchTrainer:
    """Adam optimisers and the training cycle of §6.2.3 for one branch.

    One cycle: an auto-encoder step on a real batch (latent method), then a discriminator
    step on the updated embeddings of real data against generated samples, then a generator
    step against the updated discriminator (non-saturating loss, eq. 6.3-6.4). A pose branch
    with ``joint_weight`` also trains a discriminator on joint positions (real poses against
    decoded samples), and the generator is also scored by it, through the decoder.
    """

    def __init__(self, branch: Branch, data: torch.Tensor):
        # Adam's second moments of tiny gradients reach subnormal floats, which made CPU steps
        # 20-80 times slower (measured); flushing them to zero changes no result that matters.
        torch.set_flush_denormal(True)
        self.branch = branch
        with torch.no_grad():
            self.data = branch.coordinates(data)  # (n, K): training never touches D again
        lr = branch.config.learning_rate
        betas = (0.5, 0.999)  # the usual GAN choice; the auto-encoder uses Adam's defaults
        self.optimisers = {
            "generator": torch.optim.Adam(branch.generator.parameters(), lr=lr, betas=betas),
            "discriminator": torch.optim.Adam(
                branch.discriminator.parameters(), lr=lr, betas=betas
            ),
        }
        if branch.autoencoder is not None:
            self.optimisers["autoencoder"] = torch.optim.Adam(
                branch.autoencoder.parameters(), lr=1e-3
            )
        self.real_joints = None
        if branch.config.joint_weight:
            with torch.no_grad():
                joints = branch.joints
                joints.scale.fill_(1.0)
                real = joints(data)
                joints.scale.fill_(float(real.std()))
                self.real_joints = real / joints.scale
            self.optimisers["joint_discriminator"] = torch.optim.Adam(
                branch.joint_discriminator.parameters(), lr=lr, betas=betas
            )

    def state_dict(self) -> dict:
        return {name: opt.state_dict() for name, opt in self.optimisers.items()}

    def load_state_dict(self, state: dict) -> None:
        for name, opt in self.optimisers.items():
            opt.load_state_dict(state[name])

    def step(self, generator: torch.Generator) -> dict[str, float]:
        """One training cycle; returns its losses.

        ``reconstruction`` is the mean squared error per data value in normalised units
        (eq. 6.1-6.2 divided by D).
        """
        b, c = self.branch, self.branch.config
        device = self.data.device
        index = torch.randint(len(self.data), (min(c.batch, len(self.data)),), generator=generator)
        real = self.data[index.to(device)]
        losses: dict[str, float] = {}
        if b.autoencoder is not None:
            reconstruction = b.basis.squared_distance(b.autoencoder(real), real).mean()
            self._update("autoencoder", reconstruction)
            losses["reconstruction"] = float(reconstruction.detach()) / c.dim
            with torch.no_grad():
                real = b.autoencoder.encode(real)
        points = None
        if c.method == "geometry" and c.kind == "shape":
            vertices = c.dim // 3
            points = torch.randperm(vertices, generator=generator)[: c.points_per_step]
            points = points.to(device)
        noise = torch.randn(len(real), c.noise, generator=generator).to(device)
        with torch.no_grad():
            fake = b.generator(noise)
        real_logits = b.discriminator(b._critic_input(real, points))
        fake_logits = b.discriminator(b._critic_input(fake, points))
        d_loss = F.binary_cross_entropy_with_logits(
            real_logits, torch.ones_like(real_logits)
        ) + F.binary_cross_entropy_with_logits(fake_logits, torch.zeros_like(fake_logits))
        self._update("discriminator", d_loss)
        if self.real_joints is not None:
            with torch.no_grad():
                fake_joints = b.joint_positions(fake)
            real_logits = b.joint_discriminator(self.real_joints[index.to(device)])
            fake_logits = b.joint_discriminator(fake_joints)
            j_loss = _critic_loss(real_logits, fake_logits)
            self._update("joint_discriminator", j_loss)
            losses["joint_discriminator"] = float(j_loss.detach())
        noise = torch.randn(len(real), c.noise, generator=generator).to(device)
        out = b.generator(noise)
        fake_logits = b.discriminator(b._critic_input(out, points))
        g_loss = F.binary_cross_entropy_with_logits(fake_logits, torch.ones_like(fake_logits))
        if self.real_joints is not None:
            joint_logits = b.joint_discriminator(b.joint_positions(out))
            g_loss = g_loss + c.joint_weight * F.binary_cross_entropy_with_logits(
                joint_logits, torch.ones_like(joint_logits)
            )
        self._update("generator", g_loss)
        losses["discriminator"] = float(d_loss.detach())
        losses["generator"] = float(g_loss.detach())
        return losses

    def _update(self, name: str, loss: torch.Tensor) -> None:
        optimiser = self.optimisers[name]
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()


def _critic_loss(real_logits: torch.Tensor, fake_logits: torch.Tensor) -> torch.Tensor:
    return F.binary_cross_entropy_with_logits(
        real_logits, torch.ones_like(real_logits)
    ) + F.binary_cross_entropy_with_logits(fake_logits, torch.zeros_like(fake_logits))
