"""The realism measures of pose priors: known answers on small synthetic pose sets, and the
protocol's structure and reference rows on the shared CMU data."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("sklearn")

from shapemetric.human import evaluation as E  # noqa: E402

EXPMAP = Path(__file__).resolve().parents[2].parent / "shared/data/human/cmu_expmap"


@pytest.fixture(scope="module")
def data():
    if not EXPMAP.is_dir():
        pytest.skip("the shared CMU data is not here")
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


#: joints the synthetic poses move
MOVING = ("LeftUpLeg", "RightUpLeg", "LeftArm", "RightArm", "LeftForeArm", "Spine")


def _pose_set(n: int, seed: int):
    """n poses on CMU's skeleton: the `MOVING` joints turned by small random rotations."""
    from scipy.spatial.transform import Rotation

    from shapemetric.human.poses import PoseSet, cmu_expmap_skeleton, moving_joints

    skeleton = cmu_expmap_skeleton()
    rotations = np.tile(np.eye(3), (n, skeleton.n_joints, 1, 1))
    rng = np.random.default_rng(seed)
    for name in MOVING:
        turn = Rotation.from_rotvec(rng.normal(0, 0.3, (n, 3))).as_matrix()
        rotations[:, skeleton.names.index(name)] = turn
    mask = moving_joints(skeleton, rotations)
    return PoseSet(rotations, skeleton, mask, np.zeros(n, dtype=int), {"clips": []})


class _Pool:
    """A 'prior' drawing its poses from a pool of poses (without repeats, seeded: a pose
    drawn twice would sit on both sides of the classifier's folds and be recognised)."""

    def __init__(self, pool):
        self.pool, self.skeleton, self.joint_mask = pool.rotations, pool.skeleton, pool.joint_mask

    def sample_poses(self, n, seed=0, temperature=1.0, limits=True):
        return self.pool[np.random.default_rng(seed).permutation(len(self.pool))[:n]]


def test_poses_like_the_real_ones_are_indistinguishable_and_shifted_ones_are_not():
    """Other poses of the held-out poses' distribution: a classifier cannot tell them from the
    held-out poses (C2ST near 0.5) and their Fréchet distance is that of sampling alone; the
    same poses with one hip bent by a further 40 degrees (about twice the poses' spread) are
    mostly told apart and lie far off. Drawn from the held-out poses themselves, each pose's
    nearest held-out pose is itself (d_NN 0) and the sets are as diverse as the held-out
    poses."""
    from scipy.spatial.transform import Rotation

    train, heldout, alike = _pose_set(400, 0), _pose_set(400, 1), _pose_set(400, 2)
    like = E.evaluate_realism(_Pool(alike), train, heldout, sets=4, size=200, repeats=2)
    hip = alike.skeleton.names.index("LeftUpLeg")
    bend = Rotation.from_euler("x", -40, degrees=True).as_matrix()
    alike.rotations[:, hip] = bend @ alike.rotations[:, hip]
    off = E.evaluate_realism(_Pool(alike), train, heldout, sets=4, size=200, repeats=2)
    assert like["c2st"]["heldout"]["mean"] == pytest.approx(0.5, abs=0.1)
    assert like["c2st"]["train"]["mean"] == pytest.approx(0.5, abs=0.1)
    assert off["c2st"]["heldout"]["mean"] > 0.8
    assert off["sets"]["fid"]["mean"] > 10 * like["sets"]["fid"]["mean"]
    same = E.evaluate_realism(_Pool(heldout), train, heldout, sets=2, size=200, repeats=0)
    assert same["c2st"] is None
    assert same["sets"]["dnn_heldout"]["mean"] == 0.0
    assert same["sets"]["fid"]["mean"] < like["sets"]["fid"]["mean"]
    assert same["sets"]["apd"]["mean"] == pytest.approx(
        E.average_pairwise_distance(E.joint_positions(heldout.rotations, heldout)), rel=0.05
    )


def test_evaluate_poses_adds_the_realism_measures_when_asked():
    train, heldout = _pose_set(300, 0), _pose_set(300, 1)
    prior = _Pool(heldout)
    plain = E.evaluate_poses(prior, train, heldout, 200, seed=3)
    assert "realism" not in plain and "realism" not in plain["reference"]
    full = E.evaluate_poses(prior, train, heldout, 200, seed=3, sets=3, set_size=100)
    assert full["realism"]["sets"]["sets"] == 3 and full["realism"]["sets"]["size"] == 100
    assert full["realism"] == E.evaluate_realism(prior, train, heldout, 3, 100, seed=3)
    assert full["reference"]["realism"] == E.real_realism(train, heldout, 3, 100, seed=3)
    table = E.markdown_table({"pool": {"poses": full}})
    assert "| model | C2ST vs held-out |" in table and "3 sets of 100 poses" in table
