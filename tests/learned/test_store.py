"""The learned metric of chapter 4: model mathematics, training, storage and inference."""

import json
from pathlib import Path

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.learned.data import PointPool, faust_split, gaze_split
from shapemetric.learned.features import FeatureSettings, raw_features, scale_steps
from shapemetric.mesh.interpolate import gaussian_interpolate
from shapemetric.mesh.io import load_shape
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import validate_shape
from shapemetric.mesh.visibility import view_directions
from tests.shapes import make_bumpy_sphere, random_rotation

torch = pytest.importorskip("torch")

from shapemetric.learned import model as m  # noqa: E402
from shapemetric.learned.store import (  # noqa: E402
    SIGMA,
    LearnedMetric,
    NetworkSettings,
    build_network,
    draw_vector,
    load_model,
)
from shapemetric.learned.training import Trainer, TrainSettings, train  # noqa: E402

BUNNY = Path(__file__).resolve().parents[2] / "src" / "shapemetric" / "data" / "bunny.ply"
TINY_FEATURES = FeatureSettings(shells=4, bands=4, outer_radius=0.5, grid=40)
TINY_NETWORK = NetworkSettings(hidden=12, layers=2)


def _symmetric_nonnegative(n, seed):
    g = torch.Generator().manual_seed(seed)
    a = torch.rand(n, n, generator=g, dtype=torch.float64)
    return a + a.T


def _tiny_net(seed=0, **kw):
    torch.manual_seed(seed)
    network = NetworkSettings(**{**TINY_NETWORK.to_json(), **kw})
    return build_network(TINY_FEATURES, network).double()


def _steps(n=30, seed=0):
    g = torch.Generator().manual_seed(seed)
    raw = torch.rand(n, TINY_FEATURES.step_width, generator=g, dtype=torch.float64)
    return scale_steps(raw, TINY_FEATURES)


# -- eigenvector reparameterisation (eq. 4.7) ---------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reparameterised_saliency_equals_the_principal_eigenvector(seed):
    M = _symmetric_nonnegative(40, seed)
    phi = m.reparameterised_saliency(M)
    _, vectors = torch.linalg.eigh(M)
    top = vectors[:, -1]
    top = top * torch.sign(top @ phi)
    assert torch.allclose(phi, top, atol=1e-6)
    assert (phi >= 0).all()  # Perron-Frobenius


def test_eq_4_7_passes_gradcheck_with_the_power_vector_as_an_input():
    M = _symmetric_nonnegative(6, 3).requires_grad_()
    v = m.principal_vector(M.detach()).requires_grad_()
    assert torch.autograd.gradcheck(m.reparameterised_saliency, (M, v))


def test_eq_4_7_gradient_is_the_projected_one_at_the_eigenvector():
    # d phi = (I - v v') dM v / lambda: the approximation eq. 4.7 makes (module notes)
    M = _symmetric_nonnegative(8, 4)
    v = m.principal_vector(M)
    lam = v @ M @ v
    direction = _symmetric_nonnegative(8, 5)
    Mg = M.clone().requires_grad_()
    jvp = torch.autograd.functional.jvp(lambda X: m.reparameterised_saliency(X, v), Mg, direction)[
        1
    ]
    expected = (torch.eye(8, dtype=M.dtype) - torch.outer(v, v)) @ direction @ v / lam
    assert torch.allclose(jvp, expected, atol=1e-10)


# -- the metric ----------------------------------------------------------------------------


def test_soft_threshold_gives_exact_zeros():
    M = torch.tensor([[0.0, 0.2, 0.7], [0.2, 0.0, 0.4], [0.7, 0.4, 0.0]])
    out = m.soft_threshold(M, torch.tensor(0.3))
    assert out[0, 1].item() == 0.0 and out[1, 0].item() == 0.0
    assert torch.allclose(out[0, 2], torch.tensor(0.4))
    assert (out == 0).sum() == 5  # the diagonal and the two small entries


def test_squared_distances_equal_the_obvious_computation():
    f = torch.randn(25, 7, dtype=torch.float64)
    slow = ((f[:, None, :] - f[None, :, :]) ** 2).sum(-1)
    assert torch.allclose(m.squared_distances(f), slow, atol=1e-10)


@pytest.mark.parametrize("scale", m.METRIC_SCALES)
@pytest.mark.parametrize("embedding", ["rnn", "mlp-single"])
def test_inference_metric_equals_the_training_one(embedding, scale):
    # without autograd the pooled metric is built in place; it must equal the autograd path
    torch.manual_seed(3)
    net = m.MetricNet(d_in=6, steps=4, hidden=8, embedding=embedding, scale=scale).double()
    net.threshold.data.fill_(0.1 if scale == "largest" else 1.0)
    steps = torch.randn(4, 40, 6, dtype=torch.float64)
    training = net(steps)
    assert training.requires_grad
    with torch.no_grad():
        inference = net(steps)
    assert torch.allclose(inference, training.detach(), atol=1e-12)
    assert (inference == 0).any() and inference.max() > 0
    # and in float32, at the width the library runs at, to rounding; exactly symmetric
    features = torch.randn(5, 300, 16)
    fast = m.pooled_distances_in_place(features, scale)
    assert torch.allclose(fast, m.pooled_distances(features, scale), atol=1e-6 * fast.max())
    assert torch.equal(fast, fast.T) and torch.all(fast.diagonal() == 0)


def test_mean_scale_is_the_mean_pair_and_does_not_grow_with_the_points():
    g = torch.Generator().manual_seed(4)
    features = torch.randn(3, 4000, 8, dtype=torch.float64, generator=g)
    pooled = m.pooled_distances(features, "mean")
    n = pooled.shape[0]
    assert float(pooled.sum()) / (n * (n - 1)) == pytest.approx(1.0, abs=1e-12)
    # scaling the embeddings changes neither scale's metric
    assert torch.allclose(m.pooled_distances(3 * features, "mean"), pooled, atol=1e-12)
    big = m.pooled_distances(features, "largest")
    assert torch.allclose(m.pooled_distances(3 * features, "largest"), big, atol=1e-12)
    # one threshold cuts the same share of pairs in a 500-point draw of the same points as
    # in all 4,000 when the scale is the mean, not when it is the largest entry
    draw = torch.randperm(n, generator=g)[:500]
    for scale, threshold in (("mean", 1.0), ("largest", 0.3)):
        small = m.pooled_distances(features[:, draw], scale)
        whole = m.pooled_distances(features, scale)
        share = [float((x > threshold).sum()) / (len(x) * (len(x) - 1)) for x in (small, whole)]
        if scale == "mean":
            assert share[0] == pytest.approx(share[1], abs=0.02)
        else:
            assert share[0] > share[1] + 0.05


def test_a_large_draw_scaled_as_a_training_draw_thresholds_like_one():
    g = torch.Generator().manual_seed(6)
    features = torch.randn(3, 2000, 8, generator=g)
    pooled = m.pooled_distances_in_place(features)
    # one block of every point is the whole matrix; its largest entry is 1 after the division
    assert float(m.block_scale(pooled, 2000)) == pytest.approx(1.0)
    # a 200-point block's largest entry is smaller, near that of independent 200-point draws
    scale = float(m.block_scale(pooled, 200))
    rng = np.random.default_rng(1)
    draws = [torch.from_numpy(rng.choice(2000, 200, replace=False)) for _ in range(40)]
    independent = np.mean([float(pooled[d][:, d].max()) for d in draws])
    assert scale < 0.9 and scale == pytest.approx(independent, rel=0.1)
    # so the threshold cuts the large draw scaled as a 200-point draw as it cuts those draws
    torch.manual_seed(0)
    net = m.MetricNet(d_in=6, steps=4, hidden=8)
    net.threshold.data.fill_(0.3)
    steps = torch.randn(4, 2000, 6, generator=g)
    with torch.no_grad():
        plain, scaled = net(steps), net(steps, scale_as=200)
        small = [net(steps[:, d]) for d in draws[:10]]
    zeros = [float((x == 0).float().mean()) for x in (plain, scaled)]
    small_zeros = np.mean([float((x == 0).float().mean()) for x in small])
    assert abs(zeros[1] - small_zeros) < 0.5 * abs(zeros[0] - small_zeros)
    with torch.no_grad():
        pooled = net.pooled_metric(steps)
        expected = (pooled / m.block_scale(pooled, 200)).clamp(max=1.0) - 0.3
    assert torch.equal(scaled, expected.relu())
    with torch.no_grad():  # no-ops: a draw no larger than scale_as, and the mean scale
        assert torch.equal(net(steps[:, :150], scale_as=200), net(steps[:, :150]))
        mean_net = m.MetricNet(d_in=6, steps=4, hidden=8, scale="mean")
        assert torch.equal(mean_net(steps, scale_as=200), mean_net(steps))


def test_draw_vector_in_float32_is_the_principal_eigenvector():
    rng = np.random.default_rng(5)
    x = rng.random((300, 300))
    metric = np.maximum(x + x.T - 1.2, 0.0)  # symmetric, non-negative, sparse like a draw's
    values, vectors = np.linalg.eigh(metric)
    expected = vectors[:, -1] * np.sign(vectors[:, -1].sum())
    got = draw_vector(metric.astype(np.float32))
    assert np.linalg.norm(got) == pytest.approx(1.0)
    assert np.abs(got - expected).max() < 1e-5


def test_standardise_is_per_feature_over_points():
    x = torch.randn(50, 4, dtype=torch.float64) * 3 + 5
    x[:, 3] = 2.0  # a constant (e.g. zero-padded) feature stays 0
    y = m.standardise(x)
    assert torch.allclose(y.mean(0), torch.zeros(4, dtype=y.dtype), atol=1e-10)
    assert torch.allclose(y[:, :3].std(0, unbiased=False), torch.ones(3, dtype=y.dtype), atol=1e-5)
    assert torch.equal(y[:, 3], torch.zeros(50, dtype=y.dtype))


@pytest.mark.parametrize("embedding", m.EMBEDDINGS)
def test_metric_is_a_metric_matrix_and_permutation_equivariant(embedding):
    net = _tiny_net(embedding=embedding)
    steps = _steps()
    M = net(steps).detach()
    assert torch.allclose(M, M.T) and (M >= 0).all() and M.max() <= 1.0 + 1e-12
    assert torch.equal(torch.diagonal(M), torch.zeros(len(M), dtype=M.dtype))
    perm = torch.randperm(30, generator=torch.Generator().manual_seed(1))
    Mp = net(steps[:, perm]).detach()
    assert torch.allclose(Mp, M[perm][:, perm], atol=1e-10)


def test_scale_steps_keep_inner_shells_only():
    raw = np.arange(2 * TINY_FEATURES.step_width, dtype=np.float32).reshape(2, -1) + 1
    steps = scale_steps(raw, TINY_FEATURES)
    assert steps.shape == (4, 2, 16)
    assert np.all(steps[0, :, 4:] == 0) and np.all(steps[0, :, :4] == raw[:, :4])
    assert np.array_equal(steps[-1], raw)


# -- the losses ----------------------------------------------------------------------------


def test_each_loss_term_is_zero_for_identical_inputs():
    M = m.soft_threshold(_symmetric_nonnegative(20, 0) / 2.0, torch.tensor(0.1))
    phi = m.reparameterised_saliency(M)
    assert abs(m.saliency_fitting(phi, 3.0 * phi).item()) < 1e-12
    assert abs(m.saliency_consistency(phi, phi).item()) < 1e-12
    assert abs(m.metric_consistency(M, M).item()) < 1e-12
    assert abs(m.metric_consistency(M, 5.0 * M).item()) < 1e-12  # scale-free
    other = _symmetric_nonnegative(20, 1)
    assert m.metric_consistency(M, other).item() > 1e-3
    assert m.saliency_fitting(phi, torch.rand(20, dtype=torch.float64)).item() > 1e-3


def test_fitting_gradient_lowers_the_loss():
    net = _tiny_net()
    steps = _steps(40)
    target = torch.zeros(40, dtype=torch.float64)
    target[:5] = 1.0
    optimiser = torch.optim.SGD(net.parameters(), lr=0.05, momentum=0.9)
    losses = []
    for _ in range(30):
        optimiser.zero_grad()
        loss = m.saliency_fitting(m.reparameterised_saliency(net(steps)), target)
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]


# -- features on shapes, invariance --------------------------------------------------------


def _sphere():
    vertices, faces, _ = make_bumpy_sphere(3)
    return validate_shape(vertices, faces)


def test_learned_saliency_is_rotation_invariant_without_orientation_channels():
    shape = _sphere()
    learned = LearnedMetric(TINY_FEATURES, TINY_NETWORK, _tiny_net().float())
    rotation = random_rotation(3)
    rotated = validate_shape(shape.vertices @ rotation.T, shape.faces)
    first = learned.saliency(shape, points=150, seed=0)
    second = learned.saliency(rotated, points=150, seed=0)
    a, b = first.values, second.values
    assert len(first.ids) == len(second.ids) > 1
    for k in range(len(first.ids)):
        np.testing.assert_array_equal(first.ids[k], second.ids[k])
        np.testing.assert_allclose(first.point_values[k], second.point_values[k], atol=0.02)
    # between 150 points most vertices take their nearest point's value, and a vertex halfway
    # between two may go either way under rounding: compare the maps as a whole
    assert np.corrcoef(a, b)[0, 1] > 0.98
    assert np.abs(a - b).mean() < 0.01


@pytest.mark.parametrize("scaled", [True, False])
def test_saliency_scales_draws_larger_than_the_training_ones_as_recorded(scaled):
    from shapemetric.metric.truncated_power import principal_eigenpair

    shape = _sphere()
    config = {"training": {"points": 40}, "inference": {"scale_as_training": scaled}}
    learned = LearnedMetric(TINY_FEATURES, TINY_NETWORK, _tiny_net().float(), config)
    learned.net.threshold.data.fill_(0.2)
    assert learned.scale_as_training is scaled and learned.training_points == 40
    result = learned.saliency(shape, points=150, seed=1, sweeps=1)
    raw = raw_features(shape, result.ids[0], TINY_FEATURES)
    as_training, plain = learned.metric_of(raw, scale_as=40), learned.metric_of(raw)
    assert not np.array_equal(as_training, plain)
    expected = principal_eigenpair(as_training if scaled else plain).vector
    np.testing.assert_allclose(result.point_values[0], np.clip(expected, 0, None), atol=1e-5)


def test_saliency_draws_average_the_single_draw_maps_computed_one_by_one():
    from shapemetric.metric.truncated_power import principal_eigenpair

    shape = _sphere()
    n = len(shape.vertices)
    learned = LearnedMetric(TINY_FEATURES, TINY_NETWORK, _tiny_net().float())
    result = learned.saliency(shape, points=90, seed=3, sweeps=2, layout="cover")
    assert result.layout == "cover"
    per_sweep = -(-n // 90)
    assert len(result.ids) == 2 * per_sweep
    normalised = normalising_frame(shape).apply(shape.vertices)
    expected = np.zeros(n)
    # the network runs in float32, and the inputs of one draw computed alone may round
    # differently in the last bits from those of all draws at once (seen: 3e-7 on a loaded
    # machine); a wrong draw or vector would be off by about 1e-2
    float32_close = 1e-5
    for k, ids in enumerate(result.ids):
        assert len(ids) == 90 and np.all(np.diff(ids) > 0)
        vector = np.clip(principal_eigenpair(learned.metric_at(shape, ids)).vector, 0.0, None)
        np.testing.assert_allclose(result.point_values[k], vector, atol=float32_close)
        carried = gaussian_interpolate(normalised[ids], vector, normalised, SIGMA)
        expected += carried / carried.max()
    np.testing.assert_allclose(result.values, expected / expected.max(), atol=float32_close)
    assert result.sweeps == 2
    for sweep in range(2):
        draws = result.ids[sweep * per_sweep : (sweep + 1) * per_sweep]
        counts = np.bincount(np.concatenate(draws), minlength=n)
        # every vertex is drawn once a sweep, and only the last draw's fill-up twice
        assert counts.min() == 1 and counts.max() == 2
        assert (counts == 2).sum() == per_sweep * 90 - n
        assert set(np.flatnonzero(counts == 2)) <= set(draws[-1])
    assert len({tuple(ids) for ids in result.ids}) == len(result.ids)  # the draws differ
    again = learned.saliency(shape, points=90, seed=3, sweeps=2, layout="cover")
    np.testing.assert_array_equal(result.values, again.values)
    other = learned.saliency(shape, points=90, seed=4, sweeps=2, layout="cover")
    assert not np.array_equal(result.ids[0], other.ids[0])
    # the first sweep of two is the sweep of one
    single = learned.saliency(shape, points=90, seed=3, sweeps=1, layout="cover")
    assert len(single.ids) == per_sweep and single.sweeps == 1
    for a, b in zip(single.ids, result.ids[:per_sweep], strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(InvalidInputError, match="sweeps"):
        learned.saliency(shape, points=90, sweeps=0)
    with pytest.raises(InvalidInputError, match="points"):
        learned.saliency(shape, points=3)
    # a draw of every vertex is the same draw each time: one is computed
    whole = learned.saliency(shape, points=n, sweeps=3)
    assert len(whole.ids) == 1 and len(whole.ids[0]) == n and whole.sweeps == 1


@pytest.mark.parametrize("extra", [0, 1, 45])
def test_draws_cover_the_used_vertices_at_any_count(extra):
    """n an exact multiple of points (no fill-up), n = points + 1, and vertices no face uses
    (never drawn)."""
    shape = _sphere()
    n = len(shape.vertices)
    learned = LearnedMetric(TINY_FEATURES, TINY_NETWORK, _tiny_net().float())
    points = n // 2 - extra if extra != 1 else n - 1
    vertices = np.vstack([shape.vertices, [[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]]])  # unused
    loose = validate_shape(vertices, shape.faces)
    draws = learned.draws(loose, points, sweeps=1, seed=0, layout="cover")
    assert len(draws) == -(-n // points) and all(len(d) == points for d in draws)
    counts = np.bincount(np.concatenate(draws), minlength=n + 2)
    assert counts[n:].sum() == 0 and counts[:n].min() == 1
    assert counts.sum() - n == len(draws) * points - n


def test_height_channel_follows_the_up_axis():
    shape = _sphere()
    ids = np.arange(0, len(shape.vertices), 7)
    settings = FeatureSettings(shells=2, bands=2, grid=32, extra=("height", "normal"))
    raw = raw_features(shape, ids, settings)
    height = raw[:, 4]
    y = shape.vertices[ids, 1]
    assert np.allclose(
        height, (y - shape.vertices[:, 1].min()) / np.ptp(shape.vertices[:, 1]), atol=1e-6
    )
    normals = raw[:, 5:8]
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
    radial = shape.vertices[ids] / np.linalg.norm(shape.vertices[ids], axis=1, keepdims=True)
    assert np.mean(np.sum(normals * radial, axis=1)) > 0.8  # outward on a bumpy sphere


def test_visibility_follows_the_input_axes_and_openness_turns_with_the_shape():
    shape = _sphere()
    ids = np.arange(0, len(shape.vertices), 5)
    settings = FeatureSettings(shells=2, bands=2, grid=64, extra=("visibility", "openness"))
    assert settings.step_width == 4 + 14 + 1
    raw = raw_features(shape, ids, settings)
    assert raw.shape == (len(ids), settings.step_width)
    seen = raw[:, 4:18]
    assert set(np.unique(seen)) <= {0.0, 1.0}
    # on a (bumpy) sphere a point sees out along the input directions it faces
    radial = shape.vertices[ids] / np.linalg.norm(shape.vertices[ids], axis=1, keepdims=True)
    facing = radial @ view_directions().T
    assert seen[facing > 0.8].mean() > 0.9
    assert seen[facing < -0.2].mean() < 0.05


def test_openness_is_rotation_invariant_and_visibility_is_not():
    bunny = load_shape(BUNNY)
    turned = validate_shape(bunny.vertices @ random_rotation(5).T, bunny.faces)
    ids = np.arange(0, len(bunny.vertices), 3)
    settings = FeatureSettings(shells=2, bands=2, grid=96, extra=("visibility", "openness"))
    raw, raw_turned = (raw_features(s, ids, settings) for s in (bunny, turned))
    openness = raw[:, 18]
    assert openness.std() > 0.05  # it varies over the bunny: ears, belly, between the feet
    # counted in the normalising frame, openness follows each vertex through the rotation
    # (to rounding; counted along the input axes it would differ by about 0.017 on average);
    # visibility is counted along the input axes, so it does not
    assert np.abs(openness - raw_turned[:, 18]).mean() < 0.002
    assert np.abs(raw[:, 4:18] - raw_turned[:, 4:18]).mean() > 0.1


def test_unknown_channel_is_refused():
    with pytest.raises(InvalidInputError, match="unknown input channel"):
        FeatureSettings(extra=("colour",))


# -- splits, training, storage -------------------------------------------------------------


def test_splits_are_fixed_by_name_and_disjoint():
    names = [f"s{i:02d}" for i in range(42)]
    train_names, validation = gaze_split(list(reversed(names)))
    assert validation == names[2::5] and not set(train_names) & set(validation)
    faust = [f"tr_reg_{i:03d}" for i in range(100)]
    a, b = faust_split(faust)
    assert a == faust[:70] and b == faust[70:]


def _pools(shape, n_pools, seed, target=True):
    pools = []
    for k in range(n_pools):
        rng = np.random.default_rng([seed, k])
        ids = np.sort(rng.choice(len(shape.vertices), 80, replace=False))
        raw = raw_features(shape, ids, TINY_FEATURES)
        raw = raw * rng.uniform(0.9, 1.1, size=raw.shape).astype(np.float32)
        values = shape.vertices[ids, 1] - shape.vertices[:, 1].min() if target else None
        pools.append(PointPool(f"p{k}", ids, raw, values))
    return pools


def _trainer(pools, steps=6, network=TINY_NETWORK, **kw):
    settings = TrainSettings(
        steps=steps, points=40, validate_every=3, checkpoint_every=3, threads=1, **kw
    )
    return Trainer(TINY_FEATURES, network, settings, pools[:2], pools[2:], pools)


@pytest.mark.parametrize("scale", m.METRIC_SCALES)
def test_training_writes_a_model_that_loads_to_identical_outputs(tmp_path, scale):
    shape = _sphere()
    pools = _pools(shape, 3, 0)
    network = NetworkSettings(**{**TINY_NETWORK.to_json(), "scale": scale})
    learned = train(_trainer(pools, network=network), tmp_path / "model", {"fingerprint": "f"})
    config = json.loads((tmp_path / "model" / "config.json").read_text())
    assert config["version"] == 1 and config["training"]["steps"] == 6
    assert config["network"]["scale"] == scale and learned.net.scale == scale
    loaded = load_model(tmp_path / "model")
    a = learned.saliency(shape, points=120).values
    b = loaded.saliency(shape, points=120).values
    assert np.array_equal(a, b)
    rows = (tmp_path / "model" / "losses.csv").read_text().splitlines()
    assert len(rows) == 7


def test_resumed_training_equals_one_long_run(tmp_path):
    shape = _sphere()
    pools = _pools(shape, 3, 1)
    long = train(_trainer(pools, steps=6), tmp_path / "long", {"fingerprint": "f"})
    interrupted = _trainer(pools, steps=6)
    step = interrupted.train_step

    def crash_after_three():
        if interrupted.step == 3:
            raise KeyboardInterrupt
        return step()

    interrupted.train_step = crash_after_three
    with pytest.raises(KeyboardInterrupt):
        train(interrupted, tmp_path / "short", {"fingerprint": "f"})
    resumed = train(_trainer(pools, steps=6), tmp_path / "short", {"fingerprint": "f"}, resume=True)
    for (name, a), (_, b) in zip(
        long.net.state_dict().items(), resumed.net.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name


def test_same_seed_same_model_and_refusals(tmp_path):
    shape = _sphere()
    pools = _pools(shape, 3, 2)
    a = train(_trainer(pools), tmp_path / "a", {"fingerprint": "f"})
    b = train(_trainer(pools), tmp_path / "b", {"fingerprint": "f"})
    pairs = zip(a.net.parameters(), b.net.parameters(), strict=True)
    assert all(torch.equal(x, y) for x, y in pairs)
    with pytest.raises(InvalidInputError, match="not empty"):
        train(_trainer(pools), tmp_path / "a", {"fingerprint": "f"})
    with pytest.raises(InvalidInputError, match="different training settings or data"):
        train(_trainer(pools, beta=0.5), tmp_path / "a", {"fingerprint": "f"}, resume=True)
    config = json.loads((tmp_path / "a" / "config.json").read_text())
    config["version"] = 99
    (tmp_path / "a" / "config.json").write_text(json.dumps(config))
    with pytest.raises(InvalidInputError, match="version 99"):
        load_model(tmp_path / "a")
    with pytest.raises(InvalidInputError, match="not a learned-metric model"):
        load_model(tmp_path)
    config["version"] = 1
    config["network"]["scale"] = "median"
    (tmp_path / "a" / "config.json").write_text(json.dumps(config))
    with pytest.raises(InvalidInputError, match="scale should be one of"):
        load_model(tmp_path / "a")


def test_model_records_its_channel_constants_and_interpolation_width(tmp_path):
    from shapemetric.learned import features as feature_module
    from shapemetric.learned.store import INFERENCE_LAYOUT, INFERENCE_POINTS, INFERENCE_SWEEPS
    from shapemetric.saliency.methods import saliency_map

    settings = FeatureSettings(shells=4, bands=4, outer_radius=0.5, grid=40, extra=("openness",))
    learned = LearnedMetric(settings, TINY_NETWORK, build_network(settings, TINY_NETWORK))
    learned.save(tmp_path / "m")
    config = json.loads((tmp_path / "m" / "config.json").read_text())
    assert config["channels"]["openness_directions"] == feature_module.OPENNESS_DIRECTIONS
    assert config["inference"] == {
        "layout": INFERENCE_LAYOUT,
        "up": "y",
        "points": INFERENCE_POINTS,
        "sweeps": INFERENCE_SWEEPS,
        "interpolation_width": SIGMA,
        "scale_as_training": True,
    }
    # a recorded width is the one used: wider carries more smoothly, so the maps differ
    config["inference"]["interpolation_width"] = 20 * SIGMA
    (tmp_path / "m" / "config.json").write_text(json.dumps(config))
    wide = load_model(tmp_path / "m")
    assert wide.interpolation_width == 20 * SIGMA
    shape = _sphere()
    narrow_map = learned.saliency(shape, points=60).values
    wide_map = wide.saliency(shape, points=60).values
    assert not np.allclose(narrow_map, wide_map)
    # a recorded number of sweeps and points is the one used: spread, one draw a sweep
    config["inference"].update(sweeps=3, points=50)
    (tmp_path / "m" / "config.json").write_text(json.dumps(config))
    recorded = load_model(tmp_path / "m").saliency(shape)
    assert len(recorded.ids) == 3 and all(len(ids) == 50 for ids in recorded.ids)
    # a model that records points and sweeps but no layout (saved before the spread draws)
    # keeps its draws that cover every vertex
    del config["inference"]["layout"]
    config["inference"].update(sweeps=2)
    (tmp_path / "m" / "config.json").write_text(json.dumps(config))
    assert load_model(tmp_path / "m").layout == "cover"
    recorded = load_model(tmp_path / "m").saliency(shape)
    draws = 2 * -(-len(shape.vertices) // 50)
    assert len(recorded.ids) == draws and all(len(ids) == 50 for ids in recorded.ids)
    details = saliency_map(shape, "learned", model=load_model(tmp_path / "m")).details
    assert (details["n_samples"], details["draws"], details["sweeps"]) == (50, draws, 2)
    # a model saved before the inference settings and channel constants were recorded loads
    # with the library's defaults
    # (and, before the metric's scale was, divided its metric by the largest entry)
    old = {k: v for k, v in config.items() if k not in ("inference", "channels")}
    old["network"] = {k: v for k, v in config["network"].items() if k != "scale"}
    (tmp_path / "m" / "config.json").write_text(json.dumps(old))
    before = load_model(tmp_path / "m")
    assert before.interpolation_width == SIGMA and before.net.scale == "largest"
    assert before.scale_as_training is True
    assert (before.draw_points, before.inference_sweeps) == (INFERENCE_POINTS, INFERENCE_SWEEPS)
    assert before.layout == INFERENCE_LAYOUT and before.shape_up == "y"
    # so does one that recorded random draws, whose width went with them
    legacy = {**old, "inference": {"points": 50, "draws": 4, "interpolation_width": 0.3}}
    (tmp_path / "m" / "config.json").write_text(json.dumps(legacy))
    random_draws = load_model(tmp_path / "m")
    assert random_draws.interpolation_width == SIGMA
    assert (random_draws.draw_points, random_draws.inference_sweeps) == (
        INFERENCE_POINTS,
        INFERENCE_SWEEPS,
    )
    # inputs computed with other constants are refused, not silently reused
    config["channels"]["openness_directions"] += 1
    (tmp_path / "m" / "config.json").write_text(json.dumps(config))
    with pytest.raises(InvalidInputError, match="retrain it"):
        load_model(tmp_path / "m")


def test_pool_cache_key_follows_the_channel_constants(monkeypatch):
    from shapemetric.learned import data as data_module
    from shapemetric.learned import features as feature_module

    settings = FeatureSettings(extra=("openness",))
    key = data_module._cache_key("vr-gaze", ".", settings, 500, 0, None)
    monkeypatch.setattr(feature_module, "OPENNESS_DIRECTIONS", 32)
    assert data_module._cache_key("vr-gaze", ".", settings, 500, 0, None) != key


# -- saliency-induced embeddings (eq. 4.2) ---------------------------------------------------


def test_learned_embedding_is_orthonormal_and_orthogonal_to_constants():
    from shapemetric.learned.embedding import learned_embedding
    from shapemetric.matching.embedding import mesh_embedding

    shape = _sphere()
    learned = LearnedMetric(TINY_FEATURES, TINY_NETWORK, _tiny_net().float())
    e = learned_embedding(shape, learned, theta=0.1, m=12)
    B = e.mass[:, None] * e.basis
    assert np.allclose(e.basis.T @ B, np.eye(12), atol=1e-8)
    assert np.allclose(B.sum(axis=0), 0.0, atol=1e-8)
    spectral = mesh_embedding(shape.vertices, shape.faces, m=12)
    assert not np.allclose(np.abs(e.basis), np.abs(spectral.basis), atol=1e-3)
    zero = learned_embedding(shape, learned, theta=0.0, m=12)
    assert np.allclose(zero.eigenvalues, spectral.eigenvalues)
    # a metric computed once serves several theta and gives the same embedding
    metric = learned.metric_at(shape, np.arange(len(shape.vertices)))
    again = learned_embedding(shape, learned, theta=0.1, m=12, metric=metric)
    np.testing.assert_array_equal(again.basis, e.basis)
    with pytest.raises(InvalidInputError, match="metric should be"):
        learned_embedding(shape, learned, theta=0.1, m=12, metric=metric[:5, :5])


@pytest.mark.parametrize("theta", [0.001, 0.01])
def test_the_reduced_learned_embedding_spans_the_exact_one(theta):
    """The metric on 800 of 2,562 vertices, blended through the reduced basis, gives the low
    eigenfunctions of the metric on every vertex, at the theta that matching uses."""
    import trimesh

    from shapemetric.learned.embedding import learned_embedding, reduced_learned_embedding

    coarse = _sphere()
    fine = validate_shape(
        *trimesh.remesh.subdivide(coarse.vertices * [1.3, 1.0, 0.8], coarse.faces)
    )
    learned = LearnedMetric(TINY_FEATURES, TINY_NETWORK, _tiny_net().float())
    exact = learned_embedding(fine, learned, theta=theta, m=10)
    reduced = reduced_learned_embedding(fine, learned, theta=theta, m=10, samples=800)
    B = reduced.mass[:, None] * reduced.basis
    assert np.allclose(reduced.basis.T @ B, np.eye(10), atol=1e-8)
    assert np.allclose(B.sum(axis=0), 0.0, atol=1e-8)
    overlap = exact.basis.T @ (exact.mass[:, None] * reduced.basis)
    assert np.linalg.svd(overlap[:6, :8], compute_uv=False).min() > 0.99
    np.testing.assert_allclose(reduced.eigenvalues[:6], exact.eigenvalues[:6], rtol=0.05)
    # with as many samples as vertices it is the exact embedding
    whole = reduced_learned_embedding(fine, learned, theta=theta, m=10, samples=len(fine.vertices))
    np.testing.assert_array_equal(whole.basis, exact.basis)


def test_balanced_salient_affinity_matches_the_cotangent_total():
    import scipy.sparse as sp

    from shapemetric.learned.embedding import balanced_salient_affinity

    M = np.array([[0.0, 0.5, 1.0], [0.5, 0.0, 0.2], [1.0, 0.2, 0.0]])
    C = sp.csr_matrix(np.array([[0.0, 2.0, 0.0], [2.0, 0.0, 1.0], [0.0, 1.0, 0.0]]))
    S = balanced_salient_affinity(M, C)
    assert np.isclose(S.sum(), C.sum()) and np.all(np.diag(S) == 0)
    assert np.isclose(S[0, 1] / S[1, 2], 0.5 / 0.8)  # proportional to 1 - M


# -- spread draws: bounded inference ----------------------------------------------------------


def test_spread_vertices_are_distinct_spread_and_seeded():
    from shapemetric.learned.store import spread_vertices

    shape = load_shape(BUNNY)
    points = normalising_frame(shape).apply(shape.vertices)
    candidates = np.arange(len(points))
    chosen = spread_vertices(points, candidates, 300, (0, 0))
    assert len(chosen) == 300 and np.all(np.diff(chosen) > 0)
    np.testing.assert_array_equal(chosen, spread_vertices(points, candidates, 300, (0, 0)))
    assert not np.array_equal(chosen, spread_vertices(points, candidates, 300, (0, 1)))
    # spread: the farthest vertex from the drawn ones is nearer than from random ones
    from scipy.spatial import cKDTree

    random = np.sort(np.random.default_rng(0).choice(candidates, 300, replace=False))
    reach = [cKDTree(points[ids]).query(points)[0].max() for ids in (chosen, random)]
    assert reach[0] < reach[1]


def test_spread_draws_approximate_the_exact_map_of_a_small_shape():
    """The bundled model on the bundled bunny: 2 spread draws of half its vertices against one
    draw of all of them (the exact map); draws of a sixth are farther from it."""
    from shapemetric import models
    from shapemetric.measures.maps import lcc

    learned = load_model(models.bundled("learned-metric"))
    shape = load_shape(BUNNY)
    n = len(shape.vertices)
    exact = learned.saliency(shape, points=n)
    assert len(exact.ids) == 1 and len(exact.ids[0]) == n
    approximate = learned.saliency(shape, points=n // 2, sweeps=2, layout="spread")
    assert approximate.layout == "spread" and len(approximate.ids) == 2
    assert all(len(ids) == n // 2 for ids in approximate.ids)
    close = lcc(approximate.values, exact.values)
    assert close > 0.8
    coarse = learned.saliency(shape, points=n // 6, sweeps=2, layout="spread")
    assert lcc(coarse.values, exact.values) < close


def test_training_records_the_training_shapes_up_axis(tmp_path):
    from shapemetric.learned.recipe import Recipe

    assert Recipe().up == "y" and Recipe(up="+Z").up == "z"
    with pytest.raises(InvalidInputError, match="up axis should be one of"):
        Recipe(up="auto")
    shape = _sphere()
    pools = _pools(shape, 3, 0)
    settings = TrainSettings(steps=1, points=40, validate_every=1, checkpoint_every=1, threads=1)
    trainer = Trainer(TINY_FEATURES, TINY_NETWORK, settings, pools[:2], pools[2:], pools, "-z")
    train(trainer, tmp_path / "m", {"fingerprint": "f"})
    loaded = load_model(tmp_path / "m")
    assert loaded.shape_up == "-z" and loaded.model_up == "y"
    # a z-down shape is read as the model's y-up training shapes were
    turned = loaded.turned(shape)[0]
    np.testing.assert_array_equal(turned.vertices[:, 1], -shape.vertices[:, 2])
