"""Training the matcher's descriptor network (``matching.descriptor_net``) on known points.

Needs torch (the ``torch`` extra). Each step takes two different training shapes at random,
runs the network on both, draws ``points_per_step`` of their shared ground-truth points and
asks each drawn point of the second shape for its own point among *all* vertices of the first,
by a softmax over cosine similarities at temperature ``temperature``; a point counts as found
when it lands on its point or on its mirror image (the network sees only intrinsic inputs and
cannot tell them apart; the matcher's orientation test does). The loss is the mean negative log
probability of that. Trained in float32, kept and run in float64. Seeded and deterministic:
the same shapes, settings and seed give the same weights, bit for bit, on one machine with one
thread count (recorded by the caller).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.matching.descriptor_net import (
    INPUT_ENERGIES,
    TIME_OFFSET,
    DescriptorNet,
    descriptor_inputs,
)
from shapemetric.matching.embedding import Embedding


@dataclass(frozen=True)
class DescriptorSettings:
    """The training recipe; every field is recorded with the model."""

    width: int = 128
    blocks: int = 4
    dimension: int = 64
    steps: int = 2000
    learning_rate: float = 1e-3
    points_per_step: int = 1500
    temperature: float = 0.07
    seed: int = 0


@dataclass(frozen=True)
class TrainingShape:
    """One shape ready to train on: its unit-area embedding, its wave kernel signature and the
    vertex of each shared ground-truth point (``points``) and of its mirror image
    (``mirror``), both (P,) int64 with the same P for every shape of a set."""

    name: str
    unit: Embedding
    signature: np.ndarray
    points: np.ndarray
    mirror: np.ndarray


def training_shape(name: str, embedding: Embedding, points, mirror) -> TrainingShape:
    """A ``TrainingShape`` from a shape's matching embedding (any scale)."""
    unit, signature = descriptor_inputs(embedding)
    points, mirror = np.asarray(points, dtype=np.int64), np.asarray(mirror, dtype=np.int64)
    if points.shape != mirror.shape or points.ndim != 1:
        raise InvalidInputError(f"{name}: its points and their mirror images do not pair")
    if points.size and (points.min() < 0 or max(points.max(), mirror.max()) >= unit.n):
        raise InvalidInputError(f"{name}: a ground-truth vertex is outside the mesh")
    return TrainingShape(name, unit, signature, points, mirror)


#: FAUST's training shapes (the test shapes 80-99 are never trained on)
FAUST_TRAINING = tuple(f"tr_reg_{i:03d}" for i in range(80))


def faust_training_shapes(directory, names=FAUST_TRAINING, progress=None) -> list[TrainingShape]:
    """``TrainingShape``s of FAUST shapes ``names`` (the BCICP re-meshing, with ``.vts`` and
    ``.sym.vts`` files), each embedded as ``matching.match_meshes`` embeds it (the largest
    piece at unit area, ``ZOOMOUT_DIMENSION`` eigenfunctions); ``progress()`` after each."""
    from shapemetric.datasets.faust import read_faust_shape
    from shapemetric.matching.embedding import ZOOMOUT_DIMENSION, mesh_embedding
    from shapemetric.matching.meshes import prepare_piece

    shapes = []
    for name in names:
        shape = read_faust_shape(directory, name)
        if shape.symmetric_points is None:
            raise InvalidInputError(f"{name}: training needs its mirror points (.sym.vts)")
        _, keep, points, faces, _, _ = prepare_piece(shape.vertices, shape.faces, name)
        if len(keep) != len(shape.vertices):
            raise InvalidInputError(f"{name}: training needs a mesh of one piece")
        embedding = mesh_embedding(points, faces, m=ZOOMOUT_DIMENSION)
        shapes.append(training_shape(name, embedding, shape.points, shape.symmetric_points))
        if progress is not None:
            progress()
    return shapes


def _torch_network(settings: DescriptorSettings):
    import torch
    from torch import nn

    class Block(nn.Module):
        def __init__(self, width: int):
            super().__init__()
            self.t = nn.Parameter(torch.zeros(width, dtype=torch.float32))
            self.mlp = nn.Sequential(
                nn.Linear(2 * width, width, dtype=torch.float32),
                nn.ReLU(),
                nn.Linear(width, width, dtype=torch.float32),
            )

        def forward(self, x, shape):
            basis, values, mass = shape
            times = nn.functional.softplus(self.t - TIME_OFFSET)
            mean = (mass @ x) / mass.sum()
            coefficients = basis.T @ (mass[:, None] * x)
            diffused = mean[None, :] + basis @ (
                torch.exp(-values[:, None] * times[None, :]) * coefficients
            )
            return x + self.mlp(torch.cat([x, diffused], 1))

    class Network(nn.Module):
        def __init__(self):
            super().__init__()
            w = settings.width
            self.first = nn.Linear(INPUT_ENERGIES, w, dtype=torch.float32)
            self.blocks = nn.ModuleList(Block(w) for _ in range(settings.blocks))
            self.last = nn.Linear(w, settings.dimension, dtype=torch.float32)

        def forward(self, signature, shape):
            x = self.first(signature)
            for block in self.blocks:
                x = block(x, shape)
            return nn.functional.normalize(self.last(x), dim=1)

    return Network()


def _as_numpy(network) -> DescriptorNet:
    def array(parameter) -> np.ndarray:
        return parameter.detach().numpy().astype(np.float64)

    def pair(layer):
        return (array(layer.weight), array(layer.bias))

    blocks = tuple(
        (array(block.t), *pair(block.mlp[0]), *pair(block.mlp[2])) for block in network.blocks
    )
    return DescriptorNet(pair(network.first), blocks, pair(network.last))


def train_descriptor_net(
    shapes: Sequence[TrainingShape],
    settings: DescriptorSettings = DescriptorSettings(),
    step: Callable[[], None] | None = None,
) -> tuple[DescriptorNet, list[float]]:
    """(network, loss of every step) trained on ``shapes`` (module notes); ``step()`` is called
    after each step."""
    import torch

    from shapemetric.learned.training import deterministic_torch

    if len(shapes) < 2:
        raise InvalidInputError("training needs at least two shapes")
    if len({len(s.points) for s in shapes}) != 1:
        raise InvalidInputError("every training shape needs the same ground-truth points")
    with deterministic_torch(torch.get_num_threads()):  # restored afterwards
        return _train(shapes, settings, step)


def _train(shapes, settings: DescriptorSettings, step) -> tuple[DescriptorNet, list[float]]:
    """``train_descriptor_net``'s loop, under deterministic torch."""
    import torch

    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    network = _torch_network(settings)
    optimiser = torch.optim.Adam(network.parameters(), lr=settings.learning_rate)
    tensors = [
        (
            torch.from_numpy(s.signature.astype(np.float32)),
            tuple(
                torch.from_numpy(a.astype(np.float32))
                for a in (s.unit.basis, s.unit.eigenvalues, s.unit.mass)
            ),
            torch.from_numpy(s.points),
            torch.from_numpy(s.mirror),
        )
        for s in shapes
    ]
    losses = []
    n_points = len(shapes[0].points)
    for _ in range(settings.steps):
        first, second = rng.choice(len(shapes), 2, replace=False)
        drawn = torch.from_numpy(rng.integers(0, n_points, settings.points_per_step))
        signature_a, shape_a, points_a, mirror_a = tensors[first]
        signature_b, shape_b, points_b, _ = tensors[second]
        features_a = network(signature_a, shape_a)
        features_b = network(signature_b, shape_b)
        logits = features_b[points_b[drawn]] @ features_a.T / settings.temperature
        log_p = torch.log_softmax(logits, dim=1)
        found = torch.stack(
            [
                log_p.gather(1, points_a[drawn, None])[:, 0],
                log_p.gather(1, mirror_a[drawn, None])[:, 0],
            ],
            dim=1,
        )
        loss = -torch.logsumexp(found, dim=1).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
        if step is not None:
            step()
    return _as_numpy(network), losses


def settings_record(settings: DescriptorSettings) -> dict:
    """The recipe as JSON-able fields, for the model's card."""
    return asdict(settings)
