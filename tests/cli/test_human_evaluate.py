"""`shapemetric human evaluate`: the realism measures of the pose-prior literature (C2ST, and
FID, APD and d_NN over sets) in its JSON and its table."""

import json

import numpy as np
import pytest

from shapemetric.cli import main

pytest.importorskip("torch")
pytest.importorskip("sklearn")


def _cli(capsys, *args):
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def own_poses(tmp_path_factory):
    """Training and held-out clips of poses the bundled prior itself samples (4 a second):
    real data that the prior's samples are drawn from, by construction."""
    from shapemetric.human import load_prior, write_bvh
    from shapemetric.human.bvh import motion_from_rotations

    prior = load_prior()
    folder = tmp_path_factory.mktemp("own")
    for split, seed in (("train", 100), ("test", 101)):
        (folder / split).mkdir()
        rotations = prior.sample_poses(240, seed=seed)
        motion = motion_from_rotations(prior.skeleton, rotations, None, frame_time=0.25)
        write_bvh(folder / split / "clip.bvh", motion)
    return folder


def test_the_realism_measures_are_in_the_json_and_the_table(capsys, tmp_path, own_poses):
    """The prior against poses it samples itself: a classifier cannot tell its samples from
    them (C2ST near 0.5), and its Fréchet distance is of the size of the real row's, whose
    'generated' sets are other poses of that very distribution."""
    args = ["human", "evaluate", "--poses", own_poses, "--samples", 240, "--out", tmp_path / "o"]
    code, out, _ = _cli(capsys, *args, "--sets", 3, "--set-size", 100, "--json")
    assert code == 0
    poses = json.loads(out)["results"]["human-priors"]["poses"]
    realism, real = poses["realism"], poses["reference"]["realism"]
    assert realism["sets"]["sets"] == 3 and realism["sets"]["size"] == 100
    for key in ("fid", "apd", "dnn_heldout", "dnn_train"):
        assert set(realism["sets"][key]) == {"mean", "std"} and realism["sets"][key]["mean"] > 0
    assert realism["c2st"]["heldout"]["n"] == 3
    assert realism["c2st"]["heldout"]["mean"] == pytest.approx(0.5, abs=0.12)
    assert real["c2st"]["heldout"]["mean"] == pytest.approx(0.5, abs=0.12)
    assert realism["sets"]["fid"]["mean"] < 2 * real["sets"]["fid"]["mean"]
    written = json.loads((tmp_path / "o" / "human_priors.json").read_text())
    assert written["human-priors"]["poses"]["realism"] == realism
    table = (tmp_path / "o" / "human_priors.md").read_text()
    assert "| model | C2ST vs held-out | C2ST vs training | FID | APD |" in table
    assert "| human-priors |" in table and "| real |" in table
    assert "3 sets of 100 poses" in table
    code, printed, _ = _cli(capsys, *args, "--sets", 3, "--set-size", 100, "--force")
    assert code == 0 and printed == table


def test_sets_0_leaves_the_realism_measures_out(capsys, tmp_path, own_poses):
    args = ["human", "evaluate", "--poses", own_poses, "--samples", 120, "--out", tmp_path / "o"]
    code, out, _ = _cli(capsys, *args, "--sets", 0, "--json")
    assert code == 0
    poses = json.loads(out)["results"]["human-priors"]["poses"]
    assert "realism" not in poses and "realism" not in poses["reference"]
    assert np.isfinite(poses["fid"])


def test_the_parser_defaults_are_the_protocol():
    from shapemetric.cli import human as cli_human
    from shapemetric.human import evaluation

    assert cli_human.REALISM_SETS == evaluation.REALISM_SETS
    assert cli_human.REALISM_SET_SIZE == evaluation.REALISM_SET_SIZE
