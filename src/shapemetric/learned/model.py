"""The learned metric (thesis §4.3): multi-scale embedding, pooled metric, soft threshold,
saliency by eigenvector reparameterisation, and the loss of eq. 4.6. Needs torch.

Shapes: N points of one shape, T scale steps, d input width per step, h hidden width.

* ``standardise``: the operator Upsilon of eq. 4.4, per feature over a shape's N points.
* ``ScaleRNN``: layers of the scale-interpolation cell (eq. 4.4); ``MLPEmbedding``: the
  three baselines of Fig. 4.7.
* ``MetricNet``: (T, N, d) inputs -> (N, N) metric M = max(M_dot - theta_t, 0) (eq. 4.5), M_dot
  the element-wise max over steps of squared feature distances divided by a scale
  (``METRIC_SCALES``: its largest entry, or its mean off-diagonal entry, which does not grow
  with N), so that M lies in [0, 1] and S = 1 - M is an affinity (§4.2.3,
  docs/decisions/metric-scale.md).
* ``pooled_distances``: M_dot with autograd (training); ``pooled_distances_in_place`` the
  same without it (inference), in two (N, N) buffers.
* ``block_scale``: the largest entry a smaller draw's pooled metric would be divided by, so
  that inference on many points can be scaled as training on few was.
* ``principal_vector`` (no gradient) and ``reparameterised_saliency`` (eq. 4.7).
* ``loss_terms``: the three terms of eq. 4.6, the metric-consistency term made scale-free.
* ``affinity_basis``, ``correspondence_loss``, ``matching_loss``: a fourth term, for matching
  (§4.4): the eigenvectors of S = 1 - M on the shared points of a pair, the functional map the
  ground truth fits between them, and the expected ground distance of the soft point-to-point
  map it gives (docs/decisions/matching-loss.md).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from shapemetric.learned.recipe import EMBEDDINGS, METRIC_SCALES

#: variance floor of the standardisation (constant, e.g. zero-padded, features stay 0)
EPS = 1e-5

# EMBEDDINGS: the embeddings of Fig. 4.7 and ours. METRIC_SCALES: what the pooled metric is
# divided by before the threshold: ``largest``, its largest entry (M then lies in
# [0, 1 - theta_t]); ``mean``, its mean off-diagonal entry, an estimate of the shape's mean
# pair distance whatever the number of points, so that a threshold learned on 500 points cuts
# alike at 20,000; M is then divided by its largest entry, after the threshold.


def standardise(x: torch.Tensor) -> torch.Tensor:
    """Zero mean, unit variance per feature over the points (dim -2): (..., N, h)."""
    var, mean = torch.var_mean(x, dim=-2, unbiased=False, keepdim=True)
    return (x - mean) * torch.rsqrt(var + EPS)


def _linear(d_in: int, d_out: int, generator: torch.Generator | None) -> nn.Linear:
    """A bias-free ``nn.Linear`` given torch's default initial weights drawn from
    ``generator`` (None: torch's global generator): the draw ``nn.Linear`` makes, made here
    so that no global random state is read, and kept (the weights are then drawn again, as
    orthogonal ones) so that a seed gives the initial weights it gave before."""
    linear = nn.utils.skip_init(nn.Linear, d_in, d_out, bias=False)
    nn.init.kaiming_uniform_(linear.weight, a=math.sqrt(5), generator=generator)
    return linear


class ScaleCell(nn.Module):
    """One layer of eq. 4.4: F^tau = U[(1 - P) F^(tau-1) + P U(O)], O and P from
    U(F^(tau-1) W + F_below^tau M) through tanh and sigmoid."""

    def __init__(self, d_in: int, hidden: int, generator: torch.Generator | None = None):
        super().__init__()
        self.hidden = hidden
        self.recurrent = _linear(hidden, 2 * hidden, generator)  # W (candidate | weight)
        self.below = _linear(d_in, 2 * hidden, generator)  # M (candidate | weight)
        nn.init.orthogonal_(self.recurrent.weight, generator=generator)
        nn.init.orthogonal_(self.below.weight, generator=generator)

    def forward(self, steps: torch.Tensor) -> torch.Tensor:
        """(T, N, d_in) -> (T, N, hidden)."""
        state = steps.new_zeros(steps.shape[1], self.hidden)
        outputs = []
        below = self.below(steps)  # all steps in one product: it does not depend on the state
        for tau, x in enumerate(below):
            z = standardise((self.recurrent(state) if tau else 0.0) + x)
            candidate = torch.tanh(z[:, : self.hidden])
            weight = torch.sigmoid(z[:, self.hidden :])
            state = standardise((1.0 - weight) * state + weight * standardise(candidate))
            outputs.append(state)
        return torch.stack(outputs)


class ScaleRNN(nn.Module):
    """Stacked scale-interpolation cells; returns the top layer's features at every step."""

    def __init__(
        self,
        d_in: int,
        hidden: int = 256,
        layers: int = 3,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        widths = [d_in] + [hidden] * layers
        self.cells = nn.ModuleList(ScaleCell(a, hidden, generator) for a in widths[:-1])

    def forward(self, steps: torch.Tensor) -> torch.Tensor:
        for cell in self.cells:
            steps = cell(steps)
        return steps


def _mlp(d_in: int, hidden: int, layers: int, generator=None) -> nn.Sequential:
    parts = []
    for width in [d_in] + [hidden] * (layers - 1):
        linear = _linear(width, hidden, generator)
        nn.init.orthogonal_(linear.weight, generator=generator)
        parts += [linear, _Standardise(), nn.Tanh()]
    return nn.Sequential(*parts)


class _Standardise(nn.Module):
    def forward(self, x):
        return standardise(x)


class MLPEmbedding(nn.Module):
    """Fig. 4.7 baselines, tanh MLPs with standardisation.

    ``single``: one MLP on the last step (all scales' features together), one metric;
    ``shared``: one MLP applied to every step; ``multiple``: one MLP per step.
    """

    def __init__(
        self,
        kind: str,
        d_in: int,
        steps: int,
        hidden: int = 256,
        layers: int = 3,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        self.kind = kind
        count = steps if kind == "multiple" else 1
        self.mlps = nn.ModuleList(_mlp(d_in, hidden, layers, generator) for _ in range(count))

    def forward(self, steps: torch.Tensor) -> torch.Tensor:
        if self.kind == "single":
            return self.mlps[0](steps[-1])[None]
        if self.kind == "shared":
            return self.mlps[0](steps)
        return torch.stack([mlp(x) for mlp, x in zip(self.mlps, steps, strict=True)])


def squared_distances(features: torch.Tensor, zero_diagonal: bool = True) -> torch.Tensor:
    """(..., N, h) -> (..., N, N) squared Euclidean distances, clamped at 0; the diagonal
    (rounding error only) set to exact zeros unless ``zero_diagonal`` is False."""
    sq = (features * features).sum(dim=-1)
    gram = features @ features.transpose(-1, -2)
    d = (sq[..., :, None] + sq[..., None, :] - 2.0 * gram).clamp_min(0.0)
    if not zero_diagonal:
        return d
    eye = torch.eye(d.shape[-1], dtype=torch.bool, device=d.device)
    return d.masked_fill(eye, 0.0)


def soft_threshold(metric: torch.Tensor, threshold: torch.Tensor) -> torch.Tensor:
    """Eq. 4.5: max(M - theta_t, 0); entries at or below the threshold are exact zeros."""
    return torch.relu(metric - threshold)


class MetricNet(nn.Module):
    """Raw scale-step inputs of one shape -> its learned metric.

    Parameters
    ----------
    d_in : int, width of one step's input.
    steps : int, scale steps T.
    hidden, layers : int, the embedding's width and depth (thesis: 256 and 3).
    embedding : one of ``EMBEDDINGS``.
    threshold : bool, learn the soft threshold of eq. 4.5 (else theta_t stays 0).
    scale : one of ``METRIC_SCALES``.
    generator : torch.Generator or None, the initial weights' random draws (None: torch's
        global generator).
    """

    def __init__(
        self,
        d_in: int,
        steps: int,
        hidden: int = 256,
        layers: int = 3,
        embedding: str = "rnn",
        threshold: bool = True,
        scale: str = "largest",
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        if embedding not in EMBEDDINGS:
            raise ValueError(f"embedding should be one of {EMBEDDINGS}, is {embedding!r}")
        if scale not in METRIC_SCALES:
            raise ValueError(f"scale should be one of {METRIC_SCALES}, is {scale!r}")
        self.scale = scale
        if embedding == "rnn":
            self.embed = ScaleRNN(d_in, hidden, layers, generator)
        else:
            kind = embedding.split("-")[1]
            self.embed = MLPEmbedding(kind, d_in, steps, hidden, layers, generator)
        self.threshold = nn.Parameter(torch.zeros(()), requires_grad=threshold)

    def pooled_metric(self, steps: torch.Tensor) -> torch.Tensor:
        """M_dot: (T, N, d) -> (N, N), max over steps of squared distances, divided by the
        network's ``scale``."""
        features = self.embed(steps)
        if features.requires_grad:
            return pooled_distances(features, self.scale)
        return pooled_distances_in_place(features, self.scale)

    def forward(self, steps: torch.Tensor, scale_as: int | None = None) -> torch.Tensor:
        """(T, N, d) raw inputs -> (N, N) metric M in [0, 1], symmetric, zero diagonal.

        ``scale_as``: at inference, with the ``largest`` scale and N above it, divide the
        pooled metric as a draw of ``scale_as`` points would be (``block_scale``, clipped
        at 1) before the threshold: the scale the threshold was learned at."""
        pooled = self.pooled_metric(steps)
        if scale_as is not None and self.scale == "largest" and len(pooled) > scale_as:
            pooled.div_(block_scale(pooled, scale_as)).clamp_(max=1.0)
        if pooled.requires_grad:
            metric = soft_threshold(pooled, self.threshold)
            if self.scale == "mean":
                metric = metric / metric.max().clamp_min(1e-12)
            return metric
        metric = pooled.sub_(self.threshold.detach()).relu_()  # inference: in place
        if self.scale == "mean":
            metric.div_(metric.max().clamp_min(1e-12))
        return metric


def _scale_of(pooled: torch.Tensor, scale: str) -> torch.Tensor:
    """The divisor of a zero-diagonal (N, N) pooled metric: its largest or mean off-diagonal
    entry (``METRIC_SCALES``), at least 1e-12."""
    if scale == "largest":
        value = pooled.max()
    elif scale == "mean":
        n = pooled.shape[-1]
        value = pooled.sum() / max(n * (n - 1), 1)
    else:
        raise ValueError(f"scale should be one of {METRIC_SCALES}, is {scale!r}")
    return value.clamp_min(1e-12)


def pooled_distances(features: torch.Tensor, scale: str = "largest") -> torch.Tensor:
    """(T, N, h) embeddings -> (N, N) max over steps of squared distances, zero diagonal,
    divided by ``_scale_of`` it; differentiable (the training path)."""
    pooled = None
    for f in features:  # one step at a time keeps a single (N, N) buffer alive
        d = squared_distances(f, zero_diagonal=False)
        pooled = d if pooled is None else torch.maximum(pooled, d)
    eye = torch.eye(pooled.shape[-1], dtype=torch.bool, device=pooled.device)
    pooled = pooled.masked_fill(eye, 0.0)
    return pooled / _scale_of(pooled, scale)


@torch.no_grad()
def pooled_distances_in_place(features: torch.Tensor, scale: str = "largest") -> torch.Tensor:
    """``pooled_distances`` without autograd (the inference path), in two (N, N) buffers.

    Each step's squared distances are written into the second (the norms' sum, exactly
    symmetric, then -2 f f' added in place), folded into the first by an in-place maximum,
    and clamped at 0 once at the end (the clamp commutes with the max). Several times faster
    than a new matrix a step at N = 4,000 (``benchmarks/learned_timing.py``)."""
    pooled, step = None, None
    for f in features:
        sq = (f * f).sum(dim=-1)
        step = torch.add(sq[:, None], sq[None, :], out=step).addmm_(f, f.T, alpha=-2.0)
        if pooled is None:
            pooled, step = step, None
        else:
            torch.maximum(pooled, step, out=pooled)
    pooled.clamp_(min=0.0).fill_diagonal_(0.0)
    return pooled.div_(_scale_of(pooled, scale))


@torch.no_grad()
def block_scale(pooled: torch.Tensor, points: int, seed: int = 7) -> torch.Tensor:
    """The mean largest entry of the diagonal blocks of an (N, N) pooled metric, N >= points,
    taken over floor(N / points) disjoint sets of ``points`` indices (consecutive in a
    permutation seeded by ``seed``): the largest entry a draw of ``points`` of the N points
    would be divided by, on average. Seed 7 as when this scaling was chosen
    (docs/decisions/scale-as-training.md)."""
    n = pooled.shape[-1]
    if not 2 <= points <= n:
        raise ValueError(f"points should be in [2, {n}], is {points}")
    order = torch.from_numpy(np.random.default_rng(seed).permutation(n))
    blocks = [order[s : s + points] for s in range(0, n - points + 1, points)]
    return torch.stack([pooled[b[:, None], b].max() for b in blocks]).mean().clamp_min(1e-12)


@torch.no_grad()
def principal_vector(metric: torch.Tensor, iterations: int = 200, tol: float = 1e-7):
    """Principal eigenvector of a symmetric non-negative (N, N) matrix by the power method,
    started from the constant vector (Perron: non-negative, unit norm). No gradient."""
    n = metric.shape[-1]
    v = metric.new_full((n,), 1.0 / n**0.5)
    for _ in range(iterations):
        w = metric @ v
        norm = w.norm()
        if norm == 0:
            return v
        w = w / norm
        done = (w - v).abs().max() < tol
        v = w
        if done:
            break
    return v


def reparameterised_saliency(metric: torch.Tensor, v: torch.Tensor | None = None):
    """Eq. 4.7: phi = M v / (v' M v) with v the power method's vector, normalised to unit
    length; equals v in value, with gradients through M only."""
    if v is None:
        v = principal_vector(metric)
    phi = (metric @ v) / (v @ metric @ v).clamp_min(1e-30)
    return phi / phi.norm().clamp_min(1e-30)


def _unit(x: torch.Tensor) -> torch.Tensor:
    return x / x.norm().clamp_min(1e-30)


def saliency_fitting(phi: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 4.6b: 1 - phi' phi_bar, the target scaled to unit length."""
    return 1.0 - phi @ _unit(target)


def saliency_consistency(phi: torch.Tensor, phi_other: torch.Tensor) -> torch.Tensor:
    """Eq. 4.6c: 1 - phi(P)' phi(P') for corresponding points."""
    return 1.0 - _unit(phi) @ _unit(phi_other)


def metric_consistency(metric: torch.Tensor, metric_other: torch.Tensor) -> torch.Tensor:
    """Eq. 4.6d made scale-free: 1 - tr[M M'] / (|M|_F |M'|_F), 0 when M' is a multiple of M."""
    inner = (metric * metric_other).sum()
    return 1.0 - inner / (metric.norm() * metric_other.norm()).clamp_min(1e-30)


#: eigenvectors per shape of the matching loss (the functional map is this square)
MATCHING_BASIS = 20
#: temperature of the matching loss's soft map, in units of the mean squared row norm of the
#: embedding (1 after ``correspondence_loss``'s scaling)
MATCHING_TEMPERATURE = 0.05


def affinity_basis(metric: torch.Tensor, q: int = MATCHING_BASIS) -> torch.Tensor:
    """(k, k) metric M -> (k, q) eigenvectors of the largest eigenvalues of the normalised
    affinity W = D^-1/2 S D^-1/2, S = 1 - M off the diagonal, D its row sums.

    Reparameterised as eq. 4.7 does the principal vector: V from ``torch.linalg.eigh``
    without gradient, then the columns of (W + I) V scaled to unit length, which equal V in
    value (up to the eigensolver's rounding) with gradients through W only: no division by
    eigenvalue gaps, so that the near-equal eigenvalues of a nearly constant metric do not
    blow the gradient up. (W's eigenvalues lie in [-1, 1]; the shift keeps the top ones
    positive.) Orthonormal columns; their signs are the solver's."""
    k = metric.shape[-1]
    if not 1 <= q < k:
        raise ValueError(f"q should be in [1, {k - 1}], is {q}")
    eye = torch.eye(k, dtype=torch.bool, device=metric.device)
    affinity = (1.0 - metric).masked_fill(eye, 0.0)
    scale = affinity.sum(dim=-1).clamp_min(1e-12).rsqrt()
    w = scale[:, None] * affinity * scale[None, :]
    with torch.no_grad():
        vectors = torch.linalg.eigh(w.double())[1][:, -q:].flip(-1).to(w.dtype)
    shifted = w @ vectors + vectors
    return shifted / shifted.norm(dim=0, keepdim=True).clamp_min(1e-30)


def _soft_error(x: torch.Tensor, y: torch.Tensor, distances, temperature) -> torch.Tensor:
    """Mean over rows i of x of sum_j P_ij D_ij, P_i. = softmax_j(-|x_i - y_j|^2 / t)."""
    logits = -squared_distances_between(x, y) / temperature
    return (torch.softmax(logits, dim=-1) * distances).sum(dim=-1).mean()


def squared_distances_between(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(k, q) and (l, q) -> (k, l) squared Euclidean distances, clamped at 0."""
    d = (x * x).sum(-1)[:, None] + (y * y).sum(-1)[None, :] - 2.0 * x @ y.T
    return d.clamp_min(0.0)


def correspondence_loss(
    basis_a: torch.Tensor,
    basis_b: torch.Tensor,
    distances: torch.Tensor | None = None,
    temperature: float = MATCHING_TEMPERATURE,
) -> torch.Tensor:
    """The expected ground distance of the soft point-to-point map between two bases whose
    row i is the same point (the ground truth is the identity), both ways, averaged.

    Parameters
    ----------
    basis_a, basis_b : (k, q) orthonormal columns (``affinity_basis``), row i of both the
        same body point.
    distances : (k, k) or None
        Ground distances between the points (zero diagonal, non-negative; geodesic over
        sqrt(area) in training); None: 1 off the diagonal, the loss is then the soft
        fraction of points mapped elsewhere.
    temperature : float > 0
        Of the soft map, in units of the embedding's mean squared row norm.

    The functional map from b to a is the least-squares one for the ground truth,
    C = argmin |Phi_b C - Phi_a| = Phi_b' Phi_a; each point x_i = Phi_a[i] is softly assigned
    to the transported rows y_j = (Phi_b C)[j] (both scaled by sqrt(k / q), so that the rows'
    mean squared norm is 1) with weights P_ij = softmax_j(-|x_i - y_j|^2 / temperature), and
    the loss is mean_i sum_j P_ij D_ij; then b to a likewise. It is >= 0, and 0 exactly when
    every soft assignment falls on its own point: the same basis on both sides in the limit of
    a small temperature (at any temperature the identity is what the loss rewards). Unchanged by the
    signs (any rotation) of either basis' columns and by one permutation of the points of
    both sides (with ``distances`` permuted alike).
    """
    k, q = basis_a.shape
    if basis_b.shape != (k, q):
        raise ValueError(f"the bases should both be {(k, q)}, basis_b is {tuple(basis_b.shape)}")
    if distances is None:
        distances = 1.0 - torch.eye(k, dtype=basis_a.dtype, device=basis_a.device)
    scale = (k / q) ** 0.5
    a, b = basis_a * scale, basis_b * scale
    a_from_b = b @ (basis_b.T @ basis_a)  # Phi_b C, C = Phi_b' Phi_a
    b_from_a = a @ (basis_a.T @ basis_b)
    forward = _soft_error(a, a_from_b, distances, temperature)
    backward = _soft_error(b, b_from_a, distances.T, temperature)
    return 0.5 * (forward + backward)


def matching_loss(
    metric_a: torch.Tensor,
    metric_b: torch.Tensor,
    distances: torch.Tensor | None = None,
    q: int = MATCHING_BASIS,
    temperature: float = MATCHING_TEMPERATURE,
    order: torch.Tensor | None = None,
) -> torch.Tensor:
    """The matching term: ``correspondence_loss`` of the ``affinity_basis`` of two (k, k)
    metrics on the same k points of two shapes (row i of both the same point).

    ``order``: (k,) a permutation of the points in which shape b's basis is computed (its
    rows then put back): the loss is the same for any order unless eigenvalues are equal,
    where the solver's arbitrary basis of the equal eigenvalues' space would otherwise be
    the same on both sides whenever the two metrics are, as for a constant metric, and
    match perfectly without telling one point from another. Training passes a random
    order each step; None keeps the points' order."""
    basis_b = affinity_basis(metric_b if order is None else metric_b[order][:, order], q)
    if order is not None:
        basis_b = basis_b[torch.argsort(order)]
    return correspondence_loss(affinity_basis(metric_a, q), basis_b, distances, temperature)
