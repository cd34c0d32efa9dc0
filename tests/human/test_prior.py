"""Human priors end to end on small data: train, resume, save/load, sample, files, CLI."""

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from shapemetric.cli import main  # noqa: E402
from shapemetric.errors import InvalidInputError  # noqa: E402
from shapemetric.human.bodies import save_bodies  # noqa: E402
from shapemetric.human.bvh import read_bvh, write_bvh  # noqa: E402
from shapemetric.human.poses import load_poses  # noqa: E402
from shapemetric.human.prior import read_prior  # noqa: E402
from shapemetric.human.training import TrainSettings, train  # noqa: E402
from tests.human.test_bodies import small_set  # noqa: E402
from tests.human.test_poses import toy_motion  # noqa: E402

SMALL = dict(checkpoint_every=10, log_every=5, shape_latent=3, pose_latent=3)


@pytest.fixture()
def data(tmp_path):
    bodies = small_set(n=40, seed=3)
    save_bodies(tmp_path / "bodies.npz", bodies)
    write_bvh(tmp_path / "clip.bvh", toy_motion(600))  # 5 s at 120 fps -> 20 poses at 4 fps
    poses = load_poses(tmp_path / "clip.bvh")
    return bodies, poses


def test_training_writes_a_model_that_loads_and_samples_identically(tmp_path, data):
    bodies, poses = data
    prior = train(tmp_path / "m", bodies, poses, TrainSettings(steps=20, **SMALL), progress=False)
    loaded, _ = read_prior(tmp_path / "m")
    assert np.array_equal(prior.sample_bodies(7, seed=5), loaded.sample_bodies(7, seed=5))
    assert np.array_equal(prior.sample_poses(7, seed=5), loaded.sample_poses(7, seed=5))
    # a seed fixes the output; another seed changes it
    assert np.array_equal(loaded.sample_bodies(3, seed=1), loaded.sample_bodies(3, seed=1))
    assert not np.array_equal(loaded.sample_bodies(3, seed=1), loaded.sample_bodies(3, seed=2))
    # batch size does not change the draws
    assert np.allclose(
        loaded.sample_bodies(9, seed=4, batch=2), loaded.sample_bodies(9, seed=4), atol=1e-6
    )
    bodies_out = loaded.sample_bodies(4)
    assert bodies_out.shape == (4, 8, 3) and np.isfinite(bodies_out).all()
    rotations = loaded.sample_poses(4)
    assert np.allclose(
        np.einsum("...ji,...jk->...ik", rotations, rotations), np.eye(3), atol=1e-5
    )  # proper rotations
    assert np.allclose(np.linalg.det(rotations), 1.0, atol=1e-5)
    assert np.allclose(rotations[:, ~poses.joint_mask], np.eye(3))  # root and fixed joints
    config = json.loads((tmp_path / "m" / "config.json").read_text())
    assert config["info"]["steps"] == 20
    assert config["info"]["provenance"]["bodies"]["count"] == 40
    rows = (tmp_path / "m" / "losses.csv").read_text().splitlines()
    assert len(rows) == 1 + 4  # header + steps 5, 10, 15, 20


def test_resuming_gives_the_same_model_as_one_run(tmp_path, data):
    bodies, poses = data
    train(tmp_path / "once", bodies, poses, TrainSettings(steps=20, **SMALL), progress=False)
    train(tmp_path / "twice", bodies, poses, TrainSettings(steps=10, **SMALL), progress=False)
    train(
        tmp_path / "twice",
        bodies,
        poses,
        TrainSettings(steps=20, **SMALL),
        progress=False,
        resume=True,
    )
    once, _ = read_prior(tmp_path / "once")
    twice, _ = read_prior(tmp_path / "twice")
    assert np.allclose(once.sample_bodies(5), twice.sample_bodies(5), atol=1e-6)
    assert np.allclose(once.sample_poses(5), twice.sample_poses(5), atol=1e-6)
    assert (tmp_path / "once" / "losses.csv").read_text() == (
        tmp_path / "twice" / "losses.csv"
    ).read_text()


def test_resume_refuses_other_data_and_fresh_runs_refuse_an_existing_model(tmp_path, data):
    bodies, poses = data
    train(tmp_path / "m", bodies, None, TrainSettings(steps=10, **SMALL), progress=False)
    with pytest.raises(InvalidInputError, match="differ"):
        train(
            tmp_path / "m",
            small_set(n=40, seed=9),
            None,
            TrainSettings(steps=20, **SMALL),
            progress=False,
            resume=True,
        )
    with pytest.raises(InvalidInputError, match="already holds a model"):
        train(tmp_path / "m", bodies, None, TrainSettings(steps=20, **SMALL), progress=False)


def test_a_model_of_another_format_version_is_refused(tmp_path, data):
    bodies, _ = data
    train(tmp_path / "m", bodies, None, TrainSettings(steps=5, **SMALL), progress=False)
    config_path = tmp_path / "m" / "config.json"
    config = json.loads(config_path.read_text())
    config["version"] = 99
    config_path.write_text(json.dumps(config))
    with pytest.raises(InvalidInputError, match="version 99"):
        read_prior(tmp_path / "m")


def _cli(capsys, *args):
    try:
        code = main([str(a) for a in args])
    except SystemExit as exit_:  # argparse's usage errors
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cli_train_sample_evaluate(tmp_path, data, capsys):
    clip = tmp_path / "clip.bvh"
    code, out, err = _cli(
        capsys,
        "human",
        "train",
        "--bodies",
        tmp_path / "bodies.npz",
        "--poses",
        clip,
        "--pose-split",
        "all",
        "--out",
        tmp_path / "m",
        "--steps",
        10,
        "--quiet",
    )
    assert code == 0, err
    code, out, err = _cli(
        capsys,
        "human",
        "sample",
        "--model",
        tmp_path / "m",
        "--n",
        3,
        "-o",
        tmp_path / "s",
        "--format",
        "obj",
    )
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "s" / "bodies").iterdir()) == [
        "body_00000.obj",
        "body_00001.obj",
        "body_00002.obj",
    ]
    written = read_bvh(tmp_path / "s" / "poses.bvh")
    assert written.n_frames == 3
    prior, _ = read_prior(tmp_path / "m")
    # the BVH holds exactly the sampled rotations, on the training skeleton
    assert np.allclose(written.local_rotations(), prior.sample_poses(3, seed=0), atol=1e-6)
    assert written.skeleton.same_hierarchy(load_poses(clip).skeleton)
    samples = np.load(tmp_path / "s" / "samples.npz")
    from shapemetric.human.export import floor_offset

    sampled = prior.sample_bodies(3, seed=0)  # as written: each on the floor
    assert np.allclose(samples["body_vertices"], [b + floor_offset(b) for b in sampled], atol=1e-6)
    code, out, err = _cli(
        capsys,
        "human",
        "evaluate",
        "--model",
        tmp_path / "m",
        "--bodies",
        tmp_path / "bodies.npz",
        "--heldout-bodies",
        tmp_path / "bodies.npz",
        "--poses",
        clip,
        "--heldout-poses",
        clip,
        "--samples",
        30,
        "--out",
        tmp_path / "e",
    )
    assert code == 0, err
    result = json.loads((tmp_path / "e" / "human_priors.json").read_text())["m"]
    assert result["bodies"]["samples"] == 30 and "precision" in result["poses"]
    # held-out = training data here: its distance to the training set is exactly 0
    assert result["bodies"]["train_to_heldout"]["mean"] == pytest.approx(0, abs=1e-6)


@pytest.mark.parametrize("case", ["zero", "exists", "version", "topology", "truncated"])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, data, capsys, case):
    bodies, _ = data
    train(tmp_path / "m", bodies, None, TrainSettings(steps=5, **SMALL), progress=False)
    if case == "zero":
        args = ["human", "sample", "--model", tmp_path / "m", "--n", 0, "-o", tmp_path / "s"]
    elif case == "exists":
        (tmp_path / "s").mkdir()
        (tmp_path / "s" / "keep.txt").write_text("mine")
        args = ["human", "sample", "--model", tmp_path / "m", "--n", 2, "-o", tmp_path / "s"]
    elif case == "version":
        config = json.loads((tmp_path / "m" / "config.json").read_text())
        config["version"] = 0
        (tmp_path / "m" / "config.json").write_text(json.dumps(config))
        args = ["human", "sample", "--model", tmp_path / "m", "--n", 2, "-o", tmp_path / "s"]
    elif case == "topology":
        other = small_set(n=5)
        other.faces = other.faces[:, ::-1].copy()
        save_bodies(tmp_path / "other.npz", other)
        args = [
            "human",
            "evaluate",
            "--model",
            tmp_path / "m",
            "--bodies",
            tmp_path / "other.npz",
            "--heldout-bodies",
            tmp_path / "other.npz",
            "--out",
            tmp_path / "e",
        ]
    else:
        text = (tmp_path / "clip.bvh").read_text()
        (tmp_path / "cut.bvh").write_text(text[: len(text) // 2])
        args = [
            "human",
            "train",
            "--poses",
            tmp_path / "cut.bvh",
            "--pose-split",
            "all",
            "--out",
            tmp_path / "m2",
            "--steps",
            5,
        ]
    code, out, err = _cli(capsys, *args)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert not (tmp_path / "m2").exists()
    assert not (tmp_path / "e").exists() or not any((tmp_path / "e").iterdir())
    if case == "exists":
        assert [p.name for p in (tmp_path / "s").iterdir()] == ["keep.txt"]
    elif case != "topology":
        assert not (tmp_path / "s").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_pose_only_model_has_no_body_prior(tmp_path, data):
    _, poses = data
    prior = train(tmp_path / "m", None, poses, TrainSettings(steps=5, **SMALL), progress=False)
    with pytest.raises(InvalidInputError, match="no body prior"):
        prior.sample_bodies(2)
    assert not Path(tmp_path / "m" / "topology.npz").exists()


def test_sampled_poses_stay_inside_the_joint_limits_the_model_keeps(tmp_path, data):
    from shapemetric.human.poses import angles_within, joint_angle_ranges

    bodies, poses = data
    prior = train(tmp_path / "m", None, poses, TrainSettings(steps=10, **SMALL), progress=False)
    loaded, _ = read_prior(tmp_path / "m")
    ranges = joint_angle_ranges(poses)
    np.testing.assert_array_equal(loaded.limits.low, ranges.low)
    np.testing.assert_array_equal(loaded.limits.high, ranges.high)
    limited = loaded.sample_poses(200, seed=1)
    raw = loaded.sample_poses(200, seed=1, limits=False)
    assert angles_within(ranges, limited) == 1.0
    wild = np.random.default_rng(0).uniform(-3, 3, size=(200, poses.joint_mask.sum() * 3))
    assert angles_within(ranges, loaded.rotations_from_features(wild, limits=False)) < 0.9
    assert angles_within(ranges, loaded.rotations_from_features(wild)) == 1.0
    assert np.array_equal(prior.sample_poses(5, seed=2), loaded.sample_poses(5, seed=2))
    # a model saved without limits (older models) samples as before, unclamped
    np.savez(tmp_path / "m" / "skeleton.npz", joint_mask=poses.joint_mask)
    old, _ = read_prior(tmp_path / "m")
    assert old.limits is None
    assert np.allclose(old.sample_poses(200, seed=1), raw)
    assert np.allclose(
        old.rotations_from_features(wild), loaded.rotations_from_features(wild, False)
    )


def test_a_temperature_scales_the_draws_and_one_changes_nothing():
    import shapemetric.models

    prior = read_prior(shapemetric.models.default("human"))[0]
    plain = prior.sample_pose_features(500, seed=3)
    np.testing.assert_array_equal(prior.sample_pose_features(500, seed=3, temperature=1.0), plain)

    def spread(t):
        f = prior.sample_pose_features(500, seed=3, temperature=t)
        return np.linalg.norm(f - f.mean(0), axis=1).mean()

    assert spread(0.5) < spread(1.0) < spread(1.5)
    cold = prior.sample_pose_features(5, seed=3, temperature=1e-9)  # every draw at the mean
    assert np.allclose(cold, cold[0], atol=1e-4)
    with pytest.raises(InvalidInputError, match="temperature"):
        prior.sample_poses(3, temperature=0)
