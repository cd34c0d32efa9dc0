"""Training is a function of its seed, settings and data: two short runs with one seed give
the same weights bit for bit, another seed other weights, and the model folder records what
reruns it (docs/decisions/reproducible-training.md)."""

import json

import numpy as np
import pytest

from shapemetric.learned.data import PointPool
from shapemetric.learned.features import FeatureSettings, raw_features
from shapemetric.mesh.validate import validate_shape
from tests.shapes import make_bumpy_sphere

torch = pytest.importorskip("torch")

from shapemetric.learned.store import NetworkSettings, build_network  # noqa: E402
from shapemetric.learned.training import (  # noqa: E402
    Trainer,
    TrainSettings,
    file_digests,
    train,
)

FEATURES = FeatureSettings(shells=4, bands=4, outer_radius=0.5, grid=40)
NETWORK = NetworkSettings(hidden=12, layers=2)


@pytest.fixture(scope="module")
def pools():
    """Four pools of 80 points of a bumpy sphere, each its inputs jittered by its own seed."""
    vertices, faces, _ = make_bumpy_sphere(3)
    shape = validate_shape(vertices, faces)
    out = []
    for k in range(4):
        rng = np.random.default_rng([5, k])
        ids = np.sort(rng.choice(len(shape.vertices), 80, replace=False))
        raw = raw_features(shape, ids, FEATURES)
        raw = raw * rng.uniform(0.9, 1.1, size=raw.shape).astype(np.float32)
        out.append(PointPool(f"p{k}", ids, raw, shape.vertices[ids, 1] + 1.0))
    return out


def _run(pools, folder, seed, threads=1):
    """A short training of every loss term, matching's included (delta > 0)."""
    settings = TrainSettings(
        steps=4,
        points=40,
        seed=seed,
        delta=0.1,
        validate_every=2,
        checkpoint_every=2,
        threads=threads,
    )
    trainer = Trainer(FEATURES, NETWORK, settings, pools[:2], pools[2:3], pools)
    return train(trainer, folder, {"fingerprint": "f"}, command="shapemetric learn train")


def _same(a, b) -> bool:
    a, b = a.net.state_dict(), b.net.state_dict()
    assert a.keys() == b.keys()
    return all(torch.equal(a[k], b[k]) for k in a)


def test_one_seed_gives_the_same_weights_bit_for_bit_and_another_seed_others(pools, tmp_path):
    before = torch.random.get_rng_state()
    first = _run(pools, tmp_path / "a", seed=3)
    assert torch.equal(torch.random.get_rng_state(), before)  # no global random state used
    torch.manual_seed(99)  # and none read: another global state changes nothing
    np.random.seed(99)
    again = _run(pools, tmp_path / "b", seed=3)
    other = _run(pools, tmp_path / "c", seed=4)
    assert _same(first, again)
    assert (tmp_path / "a" / "model.pt").read_bytes() == (tmp_path / "b" / "model.pt").read_bytes()
    assert not _same(first, other)
    assert not torch.are_deterministic_algorithms_enabled()  # restored after training


def test_the_model_records_command_seed_threads_and_versions(pools, tmp_path):
    _run(pools, tmp_path / "m", seed=2, threads=3)
    record = json.loads((tmp_path / "m" / "config.json").read_text())["reproduce"]
    assert record["commands"] == ["shapemetric learn train"]
    assert record["seed"] == 2 and record["threads"] == 3
    assert record["deterministic_algorithms"] is True
    assert set(record["versions"]) == {"shapemetric", "torch", "numpy"}


def test_initial_weights_come_from_the_seed_alone():
    torch.manual_seed(1)
    a = build_network(FEATURES, NETWORK, seed=7).state_dict()
    torch.manual_seed(2)
    b = build_network(FEATURES, NETWORK, seed=7).state_dict()
    c = build_network(FEATURES, NETWORK, seed=8).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_file_digests_name_every_file_and_follow_its_bytes(tmp_path):
    (tmp_path / "a.npz").write_bytes(b"one")
    (tmp_path / "b.npz").write_bytes(b"two")
    files = {"set/b.npz": tmp_path / "b.npz", "set/a.npz": tmp_path / "a.npz"}
    first = file_digests(files)
    assert list(first["files"]) == ["set/a.npz", "set/b.npz"]
    assert first == file_digests(dict(reversed(files.items())))
    (tmp_path / "b.npz").write_bytes(b"three")
    second = file_digests(files)
    assert second["files"]["set/a.npz"] == first["files"]["set/a.npz"]
    assert second["sha256"] != first["sha256"]


def test_pool_inputs_are_computed_on_a_fixed_blas_thread_count():
    from threadpoolctl import threadpool_info, threadpool_limits

    from shapemetric.learned import data

    with threadpool_limits(limits=2, user_api="blas"), data._pool_threads():
        counts = {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    assert counts <= {data.POOL_BLAS_THREADS}
