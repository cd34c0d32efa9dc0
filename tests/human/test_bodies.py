"""Body sets: file round trip and the checks on reading (no anny needed, except one opt-in test)."""

import os

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.human import bodies as B


def box_mesh():
    """A unit cube as 8 vertices and 12 triangles."""
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float32)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], dtype=np.int64)
    return v, f


def small_set(n=4, seed=0, bones=True):
    """``n`` randomly stretched copies of the cube, with a two-bone skeleton."""
    rng = np.random.default_rng(seed)
    v, f = box_mesh()
    scales = rng.uniform(0.5, 2.0, size=(n, 1, 3))
    vertices = v[None] * scales + rng.normal(scale=0.01, size=(n, 8, 3))
    return B.BodySet(
        vertices=vertices,
        faces=f,
        phenotypes=rng.uniform(size=(n, 2)),
        phenotype_labels=("height", "weight"),
        morphological_age=rng.uniform(18, 80, size=n),
        provenance={"generator": "test", "seed": seed},
        bone_heads=vertices[:, :2] if bones else None,
        bone_labels=("root", "tip") if bones else (),
        bone_parents=np.array([-1, 0]) if bones else None,
    )


def rewrite(path, **changes):
    """Rewrite an .npz file with some entries replaced (None removes one)."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def one_line_error(call, *needles):
    with pytest.raises(InvalidInputError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, message
    return message


@pytest.mark.parametrize("bones", [True, False])
def test_round_trip_is_identical(tmp_path, bones):
    bodies = small_set(bones=bones)
    path = tmp_path / "bodies.npz"
    B.save_bodies(path, bodies)
    back = B.load_bodies(path, faces=bodies.faces)
    assert back.vertices.dtype == np.float32 and np.array_equal(back.vertices, bodies.vertices)
    assert np.array_equal(back.faces, bodies.faces) and back.faces.dtype == np.int64
    assert np.array_equal(back.phenotypes, bodies.phenotypes)
    assert back.phenotype_labels == ("height", "weight")
    assert np.array_equal(back.morphological_age, bodies.morphological_age)
    assert back.provenance == {"generator": "test", "seed": 0}
    if bones:
        assert np.array_equal(back.bone_heads, bodies.bone_heads)
        assert back.bone_labels == ("root", "tip") and back.bone_parents.tolist() == [-1, 0]
    else:
        assert back.bone_heads is None and back.bone_labels == ()
    assert [p.name for p in tmp_path.iterdir()] == ["bodies.npz"]


def test_subset_and_mean_shape():
    bodies = small_set(n=5)
    part = bodies.subset([0, 3])
    assert len(part) == 2 and np.array_equal(part.vertices[1], bodies.vertices[3])
    assert np.array_equal(part.bone_heads[1], bodies.bone_heads[3])
    assert part.mean_shape().shape == (8, 3)
    assert np.allclose(bodies.mean_shape(), bodies.vertices.mean(0), atol=1e-6)


def test_other_topology_is_rejected(tmp_path):
    path = tmp_path / "bodies.npz"
    B.save_bodies(path, small_set())
    _, faces = box_mesh()
    one_line_error(
        lambda: B.load_bodies(path, faces=faces[:10]),
        str(path),
        "body file has 8 vertices/12 faces, the model expects 8 vertices/10 faces",
    )
    one_line_error(lambda: B.load_bodies(path, n_vertices=13718), "the model expects 13718")
    shuffled = faces[:, [1, 0, 2]]
    one_line_error(lambda: B.load_bodies(path, faces=shuffled), "faces differ")
    assert len(B.load_bodies(path, faces=faces, n_vertices=8)) == 4


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"vertices": None}, "lacks vertices"),
        ({"provenance": None, "faces": None}, "lacks faces, provenance"),
        ({"bone_labels": None}, "lacks bone_labels"),
        ({"format_version": np.array(2)}, "format version 2"),
        ({"kind": np.array("something else")}, "not 'shapemetric.bodies'"),
        ({"kind": None}, "no 'kind' entry"),
        ({"vertices": np.full((4, 8, 3), np.nan, np.float32)}, "vertices hold NaN"),
        ({"phenotypes": np.full((4, 2), np.inf, np.float32)}, "phenotypes hold NaN or inf"),
        ({"vertices": np.zeros((4, 8, 3), np.int32)}, "vertices has dtype int32"),
        ({"faces": np.zeros((12, 3), np.float32)}, "faces has dtype float32"),
        ({"vertices": np.zeros((4, 8), np.float32)}, "vertices must be"),
        ({"phenotypes": np.zeros((3, 2), np.float32)}, "phenotypes must be (4, 2)"),
        ({"faces": np.full((12, 3), 9, np.int32)}, "face indices must lie in [0, 8)"),
        ({"morphological_age": np.zeros(5, np.float32)}, "morphological_age must be (4,)"),
        ({"bone_parents": np.array([0, 0])}, "bone_parents must be -1"),
        ({"provenance": np.array("[1, 2]")}, "provenance is not a JSON object"),
    ],
)
def test_bad_files_are_rejected_in_one_line(tmp_path, changes, needle):
    path = tmp_path / "bodies.npz"
    B.save_bodies(path, small_set())
    rewrite(path, **changes)
    one_line_error(lambda: B.load_bodies(path), str(path), needle)


def test_unreadable_files_are_rejected(tmp_path):
    one_line_error(lambda: B.load_bodies(tmp_path / "none.npz"), "not found")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file at all")
    one_line_error(lambda: B.load_bodies(junk), str(junk), "not a body (.npz) file")
    truncated = tmp_path / "truncated.npz"
    B.save_bodies(truncated, small_set())
    truncated.write_bytes(truncated.read_bytes()[:300])
    one_line_error(lambda: B.load_bodies(truncated), str(truncated))


def test_failed_save_leaves_nothing_behind(tmp_path, monkeypatch):
    bodies = small_set()
    bodies.vertices[0, 0, 0] = np.nan  # broken after construction
    one_line_error(lambda: B.save_bodies(tmp_path / "bad.npz", bodies), "vertices hold NaN")
    assert list(tmp_path.iterdir()) == []

    target = tmp_path / "bodies.npz"
    target.write_bytes(b"old")

    def failing_savez(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", failing_savez)
    with pytest.raises(OSError, match="disk full"):
        B.save_bodies(target, small_set())
    assert [p.name for p in tmp_path.iterdir()] == ["bodies.npz"]
    assert target.read_bytes() == b"old"
    one_line_error(lambda: B.save_bodies(tmp_path / "no" / "b.npz", small_set()), "does not exist")


def test_constructor_checks_shapes():
    v, f = box_mesh()
    with pytest.raises(InvalidInputError, match="phenotypes must be"):
        B.BodySet(v[None], f, np.zeros((1, 3)), ("a", "b"), np.zeros(1))
    with pytest.raises(InvalidInputError, match="bone_heads must be"):
        B.BodySet(
            v[None],
            f,
            np.zeros((1, 1)),
            ("a",),
            np.zeros(1),
            bone_heads=np.zeros((1, 3, 3)),
            bone_labels=("r",),
            bone_parents=[-1],
        )


@pytest.mark.parametrize("n", [0, -3, 2.5, True])
def test_sample_count_must_be_positive(n):
    one_line_error(lambda: B.sample_bodies(n), "positive integer")


def test_bad_age_range_and_batch_are_rejected():
    one_line_error(lambda: B.sample_bodies(4, age_range=(40, 20)), "age_range")
    one_line_error(lambda: B.sample_bodies(4, batch=0), "batch size")


@pytest.mark.skipif(
    os.environ.get("SHAPEMETRIC_ANNY_TESTS") != "1",
    reason="constructs the anny body model (minutes the first time); set SHAPEMETRIC_ANNY_TESTS=1",
)
def test_anny_sampling_is_realistic_and_deterministic(tmp_path):
    model = B.anny_model()
    a = B.sample_bodies(12, seed=3, model=model, batch=5)
    b = B.sample_bodies(12, seed=3, model=model)
    c = B.sample_bodies(12, seed=4, model=model)
    assert np.array_equal(a.phenotypes, b.phenotypes)
    assert np.allclose(a.vertices, b.vertices, atol=1e-6)
    assert not np.allclose(a.vertices, c.vertices)
    height = np.ptp(a.vertices[..., B.UP_AXIS], axis=1)
    assert np.all((height > 1.35) & (height < 2.1))
    assert np.all((a.morphological_age >= 18) & (a.morphological_age <= 80))
    assert a.vertices.shape[1] == a.faces.max() + 1 and a.bone_heads.shape[1] == len(a.bone_labels)
    # the body's left is +x and it faces -y
    left = a.bone_heads[:, a.bone_labels.index("wrist.L"), 0]
    eye = a.bone_heads[:, a.bone_labels.index("eye.L"), 1]
    assert np.all(left > 0.2) and np.all(eye < a.bone_heads[:, 0, 1])
    B.save_bodies(tmp_path / "a.npz", a)
    assert np.array_equal(B.load_bodies(tmp_path / "a.npz", faces=a.faces).vertices, a.vertices)


def test_missing_anny_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "anny", None)  # import anny now raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'shapemetric\[human\]'"):
        B.sample_bodies(2)
