"""The matching term of the training loss (``learned.model.matching_loss``) and its wiring."""

import csv

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError

torch = pytest.importorskip("torch")

from shapemetric.learned import model as m  # noqa: E402
from shapemetric.learned.training import Trainer, TrainSettings, train  # noqa: E402
from tests.learned.test_store import TINY_FEATURES, TINY_NETWORK, _pools, _sphere  # noqa: E402

K = 80


def _points(seed=0, k=K):
    """k points on a bent strip in 3D, distinct and with no symmetry."""
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(0, 3, k), rng.uniform(0, 1, k)
    return np.stack([u, v, 0.3 * np.sin(1.7 * u) + 0.1 * u * v], axis=1)


def _metric(points):
    """A geometric metric in [0, 1): 1 - exp(-d^2 / s^2), S = 1 - M a Gaussian affinity of
    full rank (squared distances alone would leave S of rank 5, its other eigenvectors
    arbitrary)."""
    d = ((points[:, None] - points[None]) ** 2).sum(-1)
    return torch.from_numpy(1.0 - np.exp(-d / 0.3))


def _ground(points):
    return torch.from_numpy(np.sqrt(((points[:, None] - points[None]) ** 2).sum(-1)))


def test_zero_for_the_same_shape_with_the_identity_map():
    points = _points()
    metric = _metric(points)
    for distances in (None, _ground(points)):
        sharp = m.matching_loss(metric, metric, distances, temperature=1e-4)
        assert 0.0 <= float(sharp) < 1e-12
    # at the training temperature the identity is still far below a wrong correspondence
    same = float(m.matching_loss(metric, metric, _ground(points)))
    order = np.random.default_rng(1).permutation(K)
    shuffled = float(m.matching_loss(metric, metric[order][:, order], _ground(points)))
    assert same < 0.2 * shuffled


def test_positive_and_larger_as_the_correspondence_gets_worse():
    points = _points()
    ground = _ground(points)
    rng = np.random.default_rng(2)
    bent = points + 0.01 * rng.normal(size=points.shape)  # the same points, slightly moved
    losses = [float(m.matching_loss(_metric(points), _metric(bent), ground))]
    for swapped in (8, 40, K):  # ground truth wrong on more and more points
        order = np.arange(K)
        chosen = rng.choice(K, swapped, replace=False)
        order[chosen] = rng.permutation(chosen)
        wrong = bent[order]
        losses.append(float(m.matching_loss(_metric(points), _metric(wrong), ground)))
    assert losses[0] > 0
    assert all(a < b for a, b in zip(losses, losses[1:], strict=False)), losses
    # a shuffled map scores about the mean ground distance, the blind guess
    assert losses[-1] > 0.6 * float(ground.mean())


def test_unchanged_by_eigenvector_signs_and_rotations():
    points = _points()
    a = m.affinity_basis(_metric(points))
    b = m.affinity_basis(_metric(points + 0.02 * np.random.default_rng(3).normal(size=(K, 3))))
    ground = _ground(points)
    reference = m.correspondence_loss(a, b, ground)
    signs = torch.from_numpy(np.random.default_rng(4).choice([-1.0, 1.0], a.shape[1]))
    q = torch.from_numpy(np.linalg.qr(np.random.default_rng(5).normal(size=(20, 20)))[0])
    for x, y in ((a * signs, b), (a, -b), (a @ q, b), (a, b @ q.T)):
        assert torch.allclose(m.correspondence_loss(x, y, ground), reference, atol=1e-10)


def test_one_permutation_of_both_sides_changes_nothing():
    points = _points()
    other = points + 0.02 * np.random.default_rng(6).normal(size=(K, 3))
    ground = _ground(points)
    order = torch.from_numpy(np.random.default_rng(7).permutation(K))
    a, b = _metric(points), _metric(other)
    before = m.matching_loss(a, b, ground)
    after = m.matching_loss(a[order][:, order], b[order][:, order], ground[order][:, order])
    assert torch.allclose(before, after, atol=1e-9)


def test_the_basis_is_the_normalised_affinity_eigenvectors():
    metric = _metric(_points())
    basis = m.affinity_basis(metric, 5)
    s = (1.0 - metric).fill_diagonal_(0.0)
    r = s.sum(1).rsqrt()
    w = r[:, None] * s * r[None, :]
    values, vectors = torch.linalg.eigh(w)
    assert torch.allclose(basis.T @ basis, torch.eye(5, dtype=basis.dtype), atol=1e-8)
    # the same columns up to sign: |<basis_i, v_i>| = 1 for the 5 largest eigenvalues
    overlap = (basis * vectors[:, -5:].flip(-1)).sum(0).abs()
    assert torch.allclose(overlap, torch.ones(5, dtype=overlap.dtype), atol=1e-8)
    assert values[-1] == pytest.approx(1.0)  # D^1/2 1, the normalised affinity's top


def test_a_nearly_constant_metric_matches_worse_than_a_geometric_one():
    points = _points()
    ground = _ground(points)
    rng = np.random.default_rng(8)
    flat = [torch.from_numpy(1e-6 * np.abs(rng.normal(size=(K, K)))) for _ in range(2)]
    flat = [0.5 * (f + f.T) for f in flat]
    geometric = m.matching_loss(_metric(points), _metric(points + 0.01), ground)
    constant = m.matching_loss(flat[0], flat[1], ground)
    assert float(constant) > 3 * float(geometric)


def test_the_order_of_b_changes_nothing_but_a_constant_metric_is_a_blind_guess():
    points = _points()
    ground = _ground(points)
    other = _metric(points + 0.02 * np.random.default_rng(9).normal(size=(K, 3)))
    order = torch.from_numpy(np.random.default_rng(10).permutation(K))
    plain = m.matching_loss(_metric(points), other, ground)
    assert torch.allclose(m.matching_loss(_metric(points), other, ground, order=order), plain)
    # a constant metric: equal eigenvalues, whose arbitrary eigenvectors are the same on two
    # identical matrices; computed in another order they tell no point from another
    zero = torch.zeros(K, K, dtype=torch.float64)
    blind = float(m.matching_loss(zero, zero, ground, order=order))
    assert blind > 0.6 * float(ground.sum() / (K * (K - 1)))  # the mean ground distance
    assert blind > 10 * float(plain)


def test_gradients_reach_the_network_and_a_step_down_lowers_the_loss():
    torch.manual_seed(0)
    net = m.MetricNet(d_in=6, steps=3, hidden=12, layers=2)
    steps_a = torch.randn(3, 60, 6)
    steps_b = steps_a + 0.3 * torch.randn(3, 60, 6)
    loss = m.matching_loss(net(steps_a), net(steps_b), q=8)
    loss.backward()
    grads = [p.grad for p in net.embed.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0
    with torch.no_grad():
        for p in net.embed.parameters():
            p -= 1e-3 * p.grad / max(float(p.grad.norm()), 1e-12)
        after = m.matching_loss(net(steps_a), net(steps_b), q=8)
    assert float(after) < loss.item()


def test_bad_basis_sizes_are_refused():
    metric = _metric(_points(k=10))
    with pytest.raises(ValueError, match="q should be"):
        m.affinity_basis(metric, 10)
    with pytest.raises(ValueError, match="bases should both"):
        m.correspondence_loss(torch.zeros(10, 3), torch.zeros(9, 3))


def _trainer(pools, delta, distances=None, steps=4):
    settings = TrainSettings(
        steps=steps, points=40, validate_every=2, checkpoint_every=2, threads=1, delta=delta
    )
    return Trainer(
        TINY_FEATURES, TINY_NETWORK, settings, pools[:2], pools[2:], pools, distances=distances
    )


def test_a_training_run_with_delta_logs_the_matching_column(tmp_path):
    shape = _sphere()
    pools = _pools(shape, 3, 0)
    p = pools[0].vertices
    ground = np.linalg.norm(shape.vertices[p][:, None] - shape.vertices[p][None], axis=-1)
    train(_trainer(pools, 1.0, ground), tmp_path / "on", {"fingerprint": "f"})
    train(_trainer(pools, 0.0), tmp_path / "off", {"fingerprint": "f"})
    for name, positive in (("on", True), ("off", False)):
        with open(tmp_path / name / "losses.csv") as handle:
            rows = list(csv.DictReader(handle))
        assert len(rows) == 4
        values = [float(r["matching"]) for r in rows]
        assert all(v > 0 for v in values) if positive else all(v == 0 for v in values)
    # the loss is the weighted sum of its terms
    with open(tmp_path / "on" / "losses.csv") as handle:
        row = next(csv.DictReader(handle))
    s = TrainSettings()
    total = (
        s.alpha * float(row["fitting"])
        + s.beta * float(row["consistency"])
        + s.gamma * float(row["metric_consistency"])
        + float(row["matching"])
    )
    assert float(row["loss"]) == pytest.approx(total, rel=1e-5)


def test_delta_settings_are_checked():
    with pytest.raises(InvalidInputError, match="delta >= 0"):
        TrainSettings(delta=-0.1)
    assert TrainSettings(alpha=0, beta=0, gamma=0, delta=1.0).uses_matching
    pools = _pools(_sphere(), 3, 0)
    with pytest.raises(InvalidInputError, match="pool distances"):
        _trainer(pools, 1.0, np.zeros((5, 5)))
