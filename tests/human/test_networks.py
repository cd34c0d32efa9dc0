"""The ch. 6 networks and training cycle: auto-encoder learning, spectral norms, GAN modes."""

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from shapemetric.human.branch import Branch, BranchConfig, BranchTrainer  # noqa: E402
from shapemetric.human.measures import nearest_distances, pairwise_distances  # noqa: E402
from shapemetric.human.networks import Basis, spectral_norms  # noqa: E402


def _curved_data(n=512, dim=30, seed=0):
    """Points on a 2-D curved sheet embedded in ``dim`` dimensions."""
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, 2, generator=g) * 2 - 1
    features = torch.stack(
        [u[:, 0], u[:, 1], u[:, 0] ** 2, u[:, 0] * u[:, 1], torch.sin(3 * u[:, 1])], 1
    )
    lift = torch.randn(5, dim, generator=g)
    return features @ lift


def test_basis_initialisation_is_pca_and_round_trips_in_its_span():
    data = _curved_data(dim=12)
    basis = Basis(12, 5)
    kept = basis.initialise(data)
    assert kept == pytest.approx(1.0, abs=1e-5)  # the data span 5 dimensions
    with torch.no_grad():
        coordinates = basis.down(data)
        assert torch.allclose(basis.lift(coordinates), data, atol=1e-3)
        # whitened: unit variance, uncorrelated coordinates
        cov = torch.cov(coordinates.T)
        assert torch.allclose(cov, torch.eye(5), atol=1e-3)
        # the weighted coordinate distance is the data-space squared distance
        direct = (data[:10] - data[10:20]).square().sum(-1)
        charted = basis.squared_distance(coordinates[:10], coordinates[10:20])
        assert torch.allclose(charted, direct, rtol=1e-3)
        # lifting chosen columns equals lifting everything, then selecting
        columns = torch.tensor([0, 3, 7])
        # float32: a column lifted alone may round differently from all columns at once
        lifted = basis.lift(coordinates)[:, columns]
        assert torch.allclose(basis.lift(coordinates, columns), lifted, atol=1e-5)


def test_basis_ignores_directions_without_variance():
    data = torch.cat([_curved_data(dim=12)[:, :4], torch.zeros(512, 2)], 1)
    basis = Basis(6, 6)
    assert basis.initialise(data) == pytest.approx(1.0, abs=1e-5)
    assert (basis.weights[4:] == 0).all() and torch.isfinite(basis.down(data)).all()


def test_autoencoder_reconstruction_error_falls():
    torch.manual_seed(0)
    data = _curved_data()
    branch = Branch(
        BranchConfig(
            kind="pose", method="latent", dim=30, rank=8, hidden=(64,), latent=2, noise=2, batch=64
        )
    )
    branch.fit_normalisation(data)
    trainer = BranchTrainer(branch, data)
    generator = torch.Generator().manual_seed(0)
    first = np.mean([trainer.step(generator)["reconstruction"] for _ in range(20)])
    for _ in range(300):
        trainer.step(generator)
    last = np.mean([trainer.step(generator)["reconstruction"] for _ in range(20)])
    assert last < 0.3 * first


@pytest.mark.parametrize("kind", ["shape", "pose"])
@pytest.mark.parametrize("method", ["latent", "geometry"])
def test_every_discriminator_layer_has_spectral_norm_at_most_one(kind, method):
    torch.manual_seed(1)
    dim = 3 * 40 if kind == "shape" else 30
    data = torch.randn(128, dim) * 3 + 1
    branch = Branch(
        BranchConfig(
            kind=kind,
            method=method,
            dim=dim,
            rank=8,
            hidden=(32,),
            latent=4,
            noise=4,
            generator_hidden=(32,),
            discriminator_hidden=(32, 32),
            point_hidden=(16, 32),
            points_per_step=20,
            batch=32,
            learning_rate=1e-4,
        )
    )
    branch.fit_normalisation(data)
    trainer = BranchTrainer(branch, data)
    generator = torch.Generator().manual_seed(0)
    for _ in range(60):
        trainer.step(generator)
    norms = spectral_norms(branch.discriminator)
    expected_layers = 3 if (kind, method) != ("shape", "geometry") else 5
    assert len(norms) == expected_layers
    assert max(norms) <= 1.0 + 2e-2
    assert min(norms) >= 0.9  # normalised to 1, not merely shrunk
    assert spectral_norms(branch.generator) == []  # the generator is not constrained


def test_latent_gan_recovers_all_modes_of_eight_gaussians():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    angles = torch.arange(8) * 2 * math.pi / 8
    centres = torch.stack([angles.cos(), angles.sin()], 1) * 2
    data = centres[torch.randint(8, (4000,), generator=g)] + 0.05 * torch.randn(
        4000, 2, generator=g
    )
    config = BranchConfig(
        kind="pose",
        method="geometry",
        dim=2,
        rank=2,
        noise=8,
        generator_hidden=(128, 128),
        discriminator_hidden=(128, 128),
        batch=256,
        learning_rate=5e-4,
    )
    branch = Branch(config)
    branch.fit_normalisation(data)
    trainer = BranchTrainer(branch, data)
    for _ in range(1500):
        trainer.step(g)
    with torch.no_grad():
        samples = branch.sample(torch.randn(4000, 8, generator=g))
    distance = torch.cdist(samples, centres)
    near, mode = distance.min(1)
    good = near < 0.25  # five standard deviations of a mode
    counts = torch.bincount(mode[good], minlength=8)
    assert good.float().mean() > 0.3
    assert (counts > 0.03 * len(samples)).all(), counts.tolist()


def test_distances_equal_the_obvious_computation():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(70, 9)) + 50, rng.normal(size=(40, 9)) + 50
    slow = np.linalg.norm(a[:, None] - b[None], axis=-1)
    assert np.allclose(pairwise_distances(a, b), slow, atol=1e-4)
    assert np.allclose(nearest_distances(a, b), slow.min(1), atol=1e-4)
    assert np.allclose(nearest_distances(b, b), 0, atol=1e-3)


@pytest.mark.parametrize("kind", ["expmap", "rot6d", "euler"])
def test_joint_positions_are_the_numpy_forward_kinematics_of_decoded_features(kind):
    from scipy.spatial.transform import Rotation

    from shapemetric.human.kinematics import forward_kinematics
    from shapemetric.human.networks import JointPositions
    from shapemetric.human.poses import cmu_expmap_skeleton, decode, encode, joint_orders

    skeleton = cmu_expmap_skeleton()
    mask = np.zeros(skeleton.n_joints, bool)
    mask[[1, 2, 3, 7, 8, 18, 19]] = True
    moving = np.flatnonzero(mask)
    rotations = Rotation.random(5 * len(moving), random_state=1).as_matrix()
    features = encode(rotations.reshape(5, -1, 3, 3), kind, skeleton, mask)
    orders = joint_orders(skeleton, mask)
    module = JointPositions(skeleton.parents, moving, kind, orders)
    module.offsets.copy_(torch.as_tensor(skeleton.offsets))
    module.scale.fill_(2.0)
    got = module(torch.as_tensor(features, dtype=torch.float32))
    full = np.tile(np.eye(3), (5, skeleton.n_joints, 1, 1))
    full[:, mask] = decode(features, kind, skeleton, mask)
    want = forward_kinematics(skeleton.offsets, skeleton.parents, full) / 2.0
    np.testing.assert_allclose(got.detach().numpy().reshape(want.shape), want, atol=1e-4)


def test_a_joint_discriminator_branch_trains_saves_and_loads(tmp_path):
    from shapemetric.human.bvh import write_bvh
    from shapemetric.human.poses import load_poses
    from shapemetric.human.prior import read_prior
    from shapemetric.human.training import TrainSettings, train
    from tests.human.test_poses import toy_motion

    write_bvh(tmp_path / "clip.bvh", toy_motion(600))
    poses = load_poses(tmp_path / "clip.bvh")
    settings = TrainSettings(steps=6, checkpoint_every=3, log_every=1, pose_latent=3)
    settings.pose_joint_weight = 1.0
    prior = train(tmp_path / "m", None, poses, settings, progress=False)
    assert prior.pose.config.joint_weight == 1.0
    assert prior.pose.joints.scale > 0
    rows = (tmp_path / "m" / "losses.csv").read_text().splitlines()
    assert "pose_joint_discriminator" in rows[0]
    loaded, _ = read_prior(tmp_path / "m")
    assert np.array_equal(prior.sample_poses(4, seed=1), loaded.sample_poses(4, seed=1))
    # resuming continues the same run
    first = TrainSettings(**{**vars(settings), "steps": 3})
    train(tmp_path / "r", None, poses, first, progress=False)
    train(tmp_path / "r", None, poses, settings, progress=False, resume=True)
    again, _ = read_prior(tmp_path / "r")
    assert np.allclose(again.sample_poses(4, seed=1), loaded.sample_poses(4, seed=1), atol=1e-6)
