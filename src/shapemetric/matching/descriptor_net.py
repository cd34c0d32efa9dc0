"""Learned point descriptors for matching: a small diffusion network on the wave kernel signature.

The wave kernel signature (Aubry et al. 2011) is intrinsic and sees a body's front and back
alike at the sizes where the matcher picks a map's basin (``docs/decisions/oriented-maps.md``).
This network reads it and returns descriptors that tell them apart, in the manner of
DiffusionNet (Sharp et al. 2022) without its gradient features: a linear layer, ``blocks``
residual blocks, a linear layer. Each block diffuses its channels on the surface for a learned
time per channel, in the shape's own eigenbasis at unit area (the constant function and the
matcher's eigenfunctions: no new eigensolve), and mixes each point's channels with their
diffused values by a two-layer perceptron:

    x <- x + W2 relu(W1 [x, D_t x] + b1) + b2,
    D_t x = mean(x) + Phi (exp(-lambda t) * (Phi^T M x)).

Everything it sees is intrinsic, so a shape's mirror image gets the same descriptors and the
matcher's orientation test still decides left from right. It was trained
(``learned.descriptor_training``, ``shapemetric learn descriptors``) with each point of one
shape asking for its own point, or its mirror image, among all points of another, so
descriptors of a point and its mirror image may agree. Inference is NumPy only: the network's
weights are an ``.npz`` file, and torch is needed only to train one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.matching.embedding import Embedding

#: the weight file's format version
FORMAT = 1
#: the wave kernel signature's energies the network reads
INPUT_ENERGIES = 100
#: offset of the raw diffusion-time parameters: time = softplus(raw - TIME_OFFSET), so that a
#: zero parameter diffuses for a short time (about 0.0025 of the unit-area shape's area)
TIME_OFFSET = 6.0


def descriptor_inputs(embedding: Embedding) -> tuple[Embedding, np.ndarray]:
    """(the embedding at unit area, its (n, INPUT_ENERGIES) wave kernel signature): what the
    network reads of a shape, in training and in matching alike."""
    from shapemetric.matching.correspond import _unit_area, wave_kernel_signature

    unit = _unit_area(embedding)
    return unit, wave_kernel_signature(unit, INPUT_ENERGIES)


def diffusion_times(raw: np.ndarray) -> np.ndarray:
    """(w,) diffusion times at unit area from the raw parameters: softplus(raw - TIME_OFFSET)."""
    shifted = np.asarray(raw, dtype=np.float64) - TIME_OFFSET
    return np.logaddexp(0.0, shifted)


def diffuse(x: np.ndarray, unit: Embedding, times: np.ndarray) -> np.ndarray:
    """Each column of ``x`` (n, w) diffused for its time ``times`` (w,) in ``unit``'s
    eigenbasis at unit area (the constant function kept as it is)."""
    mean = (unit.mass @ x) / unit.mass.sum()
    coefficients = unit.basis.T @ (unit.mass[:, None] * x)
    decay = np.exp(-np.outer(unit.eigenvalues, times))
    return mean[None, :] + unit.basis @ (decay * coefficients)


@dataclass(frozen=True)
class DescriptorNet:
    """The network's weights (float64). ``first``, ``last``: (weight (out, in), bias (out,));
    ``blocks``: per block (raw times (w,), W1 (w, 2w), b1 (w,), W2 (w, w), b2 (w,))."""

    first: tuple[np.ndarray, np.ndarray]
    blocks: tuple[tuple[np.ndarray, ...], ...]
    last: tuple[np.ndarray, np.ndarray]

    @property
    def width(self) -> int:
        return self.first[0].shape[0]

    @property
    def dimension(self) -> int:
        """Descriptors per point."""
        return self.last[0].shape[0]

    def __call__(self, unit: Embedding, signature: np.ndarray) -> np.ndarray:
        """(n, dimension) unit-length descriptors of a shape; ``unit``: its embedding at unit
        area, ``signature``: its (n, INPUT_ENERGIES) wave kernel signature."""
        signature = np.asarray(signature, dtype=np.float64)
        if signature.shape != (unit.n, self.first[0].shape[1]):
            raise InvalidInputError(
                f"the descriptor network reads ({unit.n}, {self.first[0].shape[1]}) "
                f"signatures, got {signature.shape}"
            )
        x = signature @ self.first[0].T + self.first[1]
        for raw, w1, b1, w2, b2 in self.blocks:
            both = np.concatenate([x, diffuse(x, unit, diffusion_times(raw))], axis=1)
            x = x + np.maximum(both @ w1.T + b1, 0.0) @ w2.T + b2
        out = x @ self.last[0].T + self.last[1]
        norms = np.linalg.norm(out, axis=1, keepdims=True)
        return out / np.where(norms > 0, norms, 1.0)

    def arrays(self) -> dict[str, np.ndarray]:
        """The weights as named float32 arrays, as ``save`` writes them (a network trained in
        float32 reads back exactly)."""
        named = {"first_w": self.first[0], "first_b": self.first[1]}
        for i, block in enumerate(self.blocks):
            for key, value in zip(("t", "w1", "b1", "w2", "b2"), block, strict=True):
                named[f"block{i}_{key}"] = value
        named.update(last_w=self.last[0], last_b=self.last[1])
        return {"format": np.array(FORMAT), **{k: v.astype(np.float32) for k, v in named.items()}}

    def save(self, path: str | Path) -> None:
        np.savez(path, **self.arrays())


def load_descriptor_net(path: str | Path) -> DescriptorNet:
    """A network saved by ``DescriptorNet.save``; one clear error for anything else."""
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such descriptor network")
    try:
        with np.load(path) as stored:
            named = {key: np.asarray(stored[key], dtype=np.float64) for key in stored.files}
    except (OSError, ValueError) as error:
        raise InvalidInputError(f"{path}: not a descriptor network ({error})") from None
    if named.get("format") is None or int(named["format"]) != FORMAT:
        raise InvalidInputError(f"{path}: not a descriptor network of format {FORMAT}")
    count = 0
    while f"block{count}_t" in named:
        count += 1
    try:
        net = DescriptorNet(
            (named["first_w"], named["first_b"]),
            tuple(
                tuple(named[f"block{i}_{key}"] for key in ("t", "w1", "b1", "w2", "b2"))
                for i in range(count)
            ),
            (named["last_w"], named["last_b"]),
        )
    except KeyError as missing:
        raise InvalidInputError(f"{path}: the descriptor network lacks {missing}") from None
    w = net.width
    for raw, w1, b1, w2, b2 in net.blocks:
        if (raw.shape, w1.shape, b1.shape, w2.shape, b2.shape) != (
            (w,),
            (w, 2 * w),
            (w,),
            (w, w),
            (w,),
        ):
            raise InvalidInputError(f"{path}: the descriptor network's blocks do not fit")
    return net


def paired_scale(network: DescriptorNet) -> float:
    """The factor the network's unit-length descriptors take beside the wave kernel
    signature, whose columns have unit norm at unit area: sqrt(dimension), which gives each of
    the network's columns about unit norm too (the functional map weighs columns by norm)."""
    return float(np.sqrt(network.dimension))


#: the bundled network's file inside its model folder
NETWORK_FILE = "network.npz"


def bundled_descriptor_net() -> DescriptorNet:
    """The network that ships with the package (``models``' matching default), read and
    checked once a process."""
    from shapemetric import models

    folder = models.default("matching")
    return models.cached(folder / NETWORK_FILE, load_descriptor_net)
