"""The realism measures of pose priors on the shared CMU data: the protocol's structure and
its reference rows."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("sklearn")

from shapemetric.human import evaluation as E  # noqa: E402

EXPMAP = Path(__file__).resolve().parents[2].parent / "shared/data/human/cmu_expmap"
pytestmark = pytest.mark.skipif(not EXPMAP.is_dir(), reason="the shared CMU data is not here")


@pytest.fixture(scope="module")
def data():
    import shapemetric.models
    from shapemetric.human.poses import load_poses, split_poses
    from shapemetric.human.prior import read_prior

    poses = load_poses(EXPMAP / "cmu_expmap_38clips.npz", fps=4)
    prior = read_prior(shapemetric.models.default("human"))[0]
    return prior, split_poses(poses, "train"), split_poses(poses, "test")


def test_realism_of_a_prior_and_of_real_poses(data):
    prior, train, heldout = data
    ours = E.evaluate_realism(prior, train, heldout, sets=3, size=120, repeats=2)
    assert ours["sets"]["sets"] == 3 and ours["sets"]["size"] == 120
    assert ours["c2st"]["heldout"]["n"] == 2
    for key in ("fid", "apd", "dnn_heldout", "dnn_train"):
        assert ours["sets"][key]["mean"] > 0 and ours["sets"][key]["std"] >= 0
    again = E.evaluate_realism(prior, train, heldout, sets=3, size=120, repeats=2)
    assert again == ours  # seeded
    real = E.real_realism(train, heldout, sets=3, size=120, repeats=2)
    # two disjoint sets of training poses: a classifier cannot tell them apart
    assert real["c2st"]["train"]["mean"] == pytest.approx(0.5, abs=0.12)
    assert real["sets"]["dnn_train_of"] == "the held-out poses"
    table = E.realism_table({"ours": ours}, real)
    assert "| ours |" in table and "| real |" in table and "3 sets of 120 poses" in table


def test_the_temperature_is_the_one_as_diverse_as_the_training_poses(data):
    prior, train, _ = data
    choice = E.choose_temperature(prior, train, temperatures=(0.8, 1.0, 1.3), samples=400)
    apds = [row["apd"] for row in choice["candidates"]]
    assert apds == sorted(apds)  # warmer, more diverse
    nearest = np.argmin([abs(a - choice["train_apd"]) for a in apds])
    assert choice["temperature"] == (0.8, 1.0, 1.3)[nearest]
