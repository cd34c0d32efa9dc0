"""The matcher's learned descriptors: the NumPy network equals the torch one it was trained as
(to float32 rounding), its descriptors are intrinsic (a mirror image, a rotation, a scale
change leave them), training is reproducible and learns, and a damaged weight file is one
clear error."""

from __future__ import annotations

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.matching.correspond import _unit_area, wave_kernel_signature
from shapemetric.matching.descriptor_net import (
    INPUT_ENERGIES,
    DescriptorNet,
    diffuse,
    diffusion_times,
    load_descriptor_net,
)
from shapemetric.matching.embedding import mesh_embedding
from tests.shapes import make_bumpy_sphere, random_rotation


def _random_net(seed=0, width=8, blocks=2, dimension=5) -> DescriptorNet:
    rng = np.random.default_rng(seed)
    return DescriptorNet(
        (rng.normal(size=(width, INPUT_ENERGIES)) * 0.1, rng.normal(size=width)),
        tuple(
            (
                rng.normal(size=width) * 3,
                rng.normal(size=(width, 2 * width)) * 0.3,
                rng.normal(size=width),
                rng.normal(size=(width, width)) * 0.3,
                rng.normal(size=width),
            )
            for _ in range(blocks)
        ),
        (rng.normal(size=(dimension, width)), rng.normal(size=dimension)),
    )


@pytest.fixture(scope="module")
def shape():
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    return vertices * [1.3, 1.0, 0.8], faces


def _descriptors(net, vertices, faces):
    unit = _unit_area(mesh_embedding(vertices, faces, m=30))
    return net(unit, wave_kernel_signature(unit, INPUT_ENERGIES))


def test_diffusion_for_no_time_is_the_identity_on_the_basis_span(shape):
    vertices, faces = shape
    unit = _unit_area(mesh_embedding(vertices, faces, m=30))
    x = unit.basis[:, :3] + 2.0  # in the span of the constant and the basis
    assert np.allclose(diffuse(x, unit, np.zeros(3)), x, atol=1e-9)


def test_long_diffusion_leaves_the_mean(shape):
    vertices, faces = shape
    unit = _unit_area(mesh_embedding(vertices, faces, m=30))
    x = np.random.default_rng(1).normal(size=(unit.n, 2))
    far = diffuse(x, unit, np.full(2, 1e6))
    assert np.allclose(far, (unit.mass @ x) / unit.mass.sum(), atol=1e-9)


def test_diffusion_times_are_positive_and_increase():
    times = diffusion_times(np.array([-20.0, 0.0, 6.0, 30.0]))
    assert np.all(times > 0) and np.all(np.diff(times) > 0)
    assert times[2] == pytest.approx(np.log(2.0))


def test_descriptors_are_unit_length_and_intrinsic(shape):
    vertices, faces = shape
    net = _random_net()
    base = _descriptors(net, vertices, faces)
    assert np.allclose(np.linalg.norm(base, axis=1), 1.0)
    moved = (vertices @ random_rotation(3).T) * 2.5 + 1.0
    assert np.allclose(_descriptors(net, moved, faces), base, atol=1e-6)
    mirrored = vertices * [-1.0, 1.0, 1.0]
    assert np.allclose(_descriptors(net, mirrored, faces[:, ::-1]), base, atol=1e-6)


def test_the_saved_network_reads_back_the_same(tmp_path, shape):
    vertices, faces = shape
    net = _random_net(seed=3)
    net = DescriptorNet(  # weights a float32 training gives
        *(
            tuple(np.float32(a).astype(np.float64) for a in part)
            if i != 1
            else tuple(tuple(np.float32(a).astype(np.float64) for a in b) for b in part)
            for i, part in enumerate((net.first, net.blocks, net.last))
        )
    )
    net.save(tmp_path / "net.npz")
    back = load_descriptor_net(tmp_path / "net.npz")
    assert np.array_equal(_descriptors(back, vertices, faces), _descriptors(net, vertices, faces))


def test_a_file_that_is_not_a_network_is_one_clear_error(tmp_path):
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(InvalidInputError, match="not a descriptor network"):
        load_descriptor_net(tmp_path / "bad.npz")
    np.savez(tmp_path / "old.npz", format=np.array(0))
    with pytest.raises(InvalidInputError, match="format"):
        load_descriptor_net(tmp_path / "old.npz")
    with pytest.raises(InvalidInputError, match="no such"):
        load_descriptor_net(tmp_path / "missing.npz")


def _training_set(shape, count=3):
    from shapemetric.learned.descriptor_training import training_shape

    vertices, faces = shape
    shapes = []
    rng = np.random.default_rng(0)
    points = np.arange(len(vertices))
    mirror = np.arange(len(vertices))
    for i in range(count):
        bent = vertices * (1.0 + 0.1 * rng.normal(size=3))
        shapes.append(training_shape(f"s{i}", mesh_embedding(bent, faces, m=30), points, mirror))
    return shapes


def test_the_trained_torch_network_and_its_numpy_copy_agree(shape):
    pytest.importorskip("torch")
    import torch

    from shapemetric.learned import descriptor_training as training

    settings = training.DescriptorSettings(
        width=8, blocks=2, dimension=6, steps=3, points_per_step=50
    )
    shapes = _training_set(shape)
    net, losses = training.train_descriptor_net(shapes, settings)
    torch.manual_seed(0)
    network = training._torch_network(settings)

    def f32(a):
        return torch.from_numpy(np.asarray(a, dtype=np.float32))

    network.load_state_dict(
        {
            "first.weight": f32(net.first[0]),
            "first.bias": f32(net.first[1]),
            **{
                key: f32(value)
                for i, (t, w1, b1, w2, b2) in enumerate(net.blocks)
                for key, value in {
                    f"blocks.{i}.t": t,
                    f"blocks.{i}.mlp.0.weight": w1,
                    f"blocks.{i}.mlp.0.bias": b1,
                    f"blocks.{i}.mlp.2.weight": w2,
                    f"blocks.{i}.mlp.2.bias": b2,
                }.items()
            },
            "last.weight": f32(net.last[0]),
            "last.bias": f32(net.last[1]),
        }
    )
    s = shapes[0]
    with torch.no_grad():
        expected = network(
            f32(s.signature), tuple(f32(a) for a in (s.unit.basis, s.unit.eigenvalues, s.unit.mass))
        ).numpy()
    assert np.allclose(net(s.unit, s.signature), expected, atol=2e-5)  # float32 rounding
    assert len(losses) == 3 and all(np.isfinite(losses))


def test_training_is_reproducible_and_lowers_the_loss(shape):
    pytest.importorskip("torch")
    from shapemetric.learned import descriptor_training as training

    settings = training.DescriptorSettings(
        width=16, blocks=2, dimension=8, steps=60, points_per_step=200, learning_rate=3e-3
    )
    shapes = _training_set(shape)
    first, losses = training.train_descriptor_net(shapes, settings)
    second, again = training.train_descriptor_net(shapes, settings)
    assert losses == again
    assert all(
        np.array_equal(a, b)
        for a, b in zip(first.arrays().values(), second.arrays().values(), strict=True)
    )
    assert np.mean(losses[-10:]) < np.mean(losses[:10]) - 0.5
