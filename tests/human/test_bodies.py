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


def save_version_1(path, bodies):
    """Write ``bodies`` as format version 1 did: uncompressed float32 coordinates."""
    arrays = dict(
        kind=np.array(B.FORMAT_KIND),
        format_version=np.array(1),
        vertices=bodies.vertices,
        faces=bodies.faces.astype(np.int32),
        phenotypes=bodies.phenotypes,
        phenotype_labels=np.array(bodies.phenotype_labels, dtype=str),
        morphological_age=bodies.morphological_age,
        provenance=np.array('{"generator": "test", "seed": 0}'),
    )
    if bodies.bone_heads is not None:
        arrays.update(
            bone_heads=bodies.bone_heads,
            bone_labels=np.array(bodies.bone_labels, dtype=str),
            bone_parents=bodies.bone_parents,
        )
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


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


#: the stated bound on a coordinate's error: half the grid step, plus float32 rounding
BOUND = B.GRID_STEP / 2 + 1e-7


@pytest.mark.parametrize("bones", [True, False])
def test_round_trip_is_within_the_grid_bound(tmp_path, bones):
    bodies = small_set(bones=bones)
    path = tmp_path / "bodies.npz"
    B.save_bodies(path, bodies)
    back = B.load_bodies(path, faces=bodies.faces)
    assert back.vertices.dtype == np.float32 and back.vertices.shape == bodies.vertices.shape
    error = np.abs(back.vertices.astype(np.float64) - bodies.vertices)
    assert error.max() <= BOUND
    assert error.max() > B.GRID_STEP / 4  # the grid is 0.1 mm: these values are not on it
    assert np.array_equal(back.faces, bodies.faces) and back.faces.dtype == np.int64
    assert np.array_equal(back.phenotypes, bodies.phenotypes)
    assert back.phenotype_labels == ("height", "weight")
    assert np.array_equal(back.morphological_age, bodies.morphological_age)
    assert back.provenance == {"generator": "test", "seed": 0}
    if bones:
        assert back.bone_heads.dtype == np.float32
        assert np.abs(back.bone_heads.astype(np.float64) - bodies.bone_heads).max() <= BOUND
        assert back.bone_labels == ("root", "tip") and back.bone_parents.tolist() == [-1, 0]
    else:
        assert back.bone_heads is None and back.bone_labels == ()
    assert [p.name for p in tmp_path.iterdir()] == ["bodies.npz"]


def test_values_on_the_grid_round_trip_exactly(tmp_path):
    bodies = small_set(n=6)
    rng = np.random.default_rng(1)
    grid = rng.integers(-20000, 20000, size=bodies.vertices.shape)  # within +-2 m
    bodies.vertices = (grid * B.GRID_STEP).astype(np.float32)
    bodies.bone_heads = bodies.vertices[:, :2].copy()
    B.save_bodies(tmp_path / "a.npz", bodies)
    back = B.load_bodies(tmp_path / "a.npz")
    assert np.array_equal(back.vertices, bodies.vertices)
    assert np.array_equal(back.bone_heads, bodies.bone_heads)
    # what a body file reads is on the grid: writing it again changes nothing
    B.save_bodies(tmp_path / "b.npz", back)
    assert np.array_equal(B.load_bodies(tmp_path / "b.npz").vertices, back.vertices)


def test_file_is_compressed_to_small_integer_codes(tmp_path):
    bodies = small_set(n=400)
    B.save_bodies(tmp_path / "bodies.npz", bodies)
    with np.load(tmp_path / "bodies.npz") as data:
        assert int(data["format_version"]) == B.FORMAT_VERSION == 2
        assert "vertices" not in data.files and data["vertices_codes"].dtype == np.int16
        assert data["vertices_codes"].shape == (400, 3, 8)
        assert float(data["grid_step"]) == B.GRID_STEP
    save_version_1(tmp_path / "old.npz", bodies)
    size, old_size = ((tmp_path / name).stat().st_size for name in ("bodies.npz", "old.npz"))
    assert size < 0.6 * old_size, (size, old_size)  # random offsets: about int16's half


def test_far_coordinates_take_wider_codes_or_are_refused(tmp_path):
    bodies = small_set(n=3)
    bodies.vertices[0] += 10.0  # 100,000 steps from the mean: beyond int16
    B.save_bodies(tmp_path / "wide.npz", bodies)
    with np.load(tmp_path / "wide.npz") as data:
        assert data["vertices_codes"].dtype == np.int32
    back = B.load_bodies(tmp_path / "wide.npz")
    assert np.abs(back.vertices.astype(np.float64) - bodies.vertices).max() <= 1e-6 + BOUND
    bodies.vertices[1, 0, 0] = 2e5
    one_line_error(lambda: B.save_bodies(tmp_path / "far.npz", bodies), "within ±100000 m")
    assert not (tmp_path / "far.npz").exists()


@pytest.mark.parametrize("bones", [True, False])
def test_version_1_files_still_read_exactly(tmp_path, bones):
    bodies = small_set(bones=bones)
    path = tmp_path / "old.npz"
    save_version_1(path, bodies)
    back = B.load_bodies(path, faces=bodies.faces)
    assert back.vertices.dtype == np.float32 and np.array_equal(back.vertices, bodies.vertices)
    assert np.array_equal(back.phenotypes, bodies.phenotypes)
    if bones:
        assert np.array_equal(back.bone_heads, bodies.bone_heads)
    else:
        assert back.bone_heads is None


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"vertices": None}, "lacks vertices"),
        ({"bone_heads": None}, "lacks bone_heads"),
        ({"vertices": np.zeros((4, 8, 3), np.int32)}, "vertices has dtype int32"),
        ({"vertices": np.full((4, 8, 3), np.nan, np.float32)}, "vertices hold NaN"),
    ],
)
def test_bad_version_1_files_are_rejected_in_one_line(tmp_path, changes, needle):
    path = tmp_path / "old.npz"
    save_version_1(path, small_set())
    rewrite(path, **changes)
    one_line_error(lambda: B.load_bodies(path), str(path), needle)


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
        ({"vertices_codes": None}, "lacks vertices_codes"),
        ({"grid_step": None}, "lacks grid_step"),
        ({"provenance": None, "faces": None}, "lacks faces, provenance"),
        ({"bone_labels": None}, "lacks bone_labels"),
        ({"bone_heads_origin": None}, "lacks bone_heads_origin"),
        (
            {"format_version": np.array(3)},
            "format version 3; this shapemetric reads versions 1 and 2",
        ),
        ({"format_version": np.array("two")}, "format version -1"),
        ({"kind": np.array("something else")}, "not 'shapemetric.bodies'"),
        ({"kind": None}, "no 'kind' entry"),
        ({"grid_step": np.array(np.nan)}, "grid_step must be one positive number"),
        ({"grid_step": np.array(0.0)}, "grid_step must be one positive number"),
        ({"grid_step": np.array([1e-4, 1e-4])}, "grid_step must be one positive number"),
        ({"phenotypes": np.full((4, 2), np.inf, np.float32)}, "phenotypes hold NaN or inf"),
        ({"vertices_codes": np.zeros((4, 3, 8), np.float32)}, "vertices_codes has dtype float32"),
        ({"vertices_origin": np.zeros((8, 2), np.int32)}, "vertices_origin must be (K, 3)"),
        ({"vertices_codes": np.zeros((4, 8, 3), np.int16)}, "vertices_codes must be (n, 3, 8)"),
        ({"bone_heads_codes": np.zeros((3, 3, 2), np.int16)}, "bone_heads must be (4, 2, 3)"),
        ({"faces": np.zeros((12, 3), np.float32)}, "faces has dtype float32"),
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

    monkeypatch.setattr(np, "savez_compressed", failing_savez)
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
    back = B.load_bodies(tmp_path / "a.npz", faces=a.faces)
    assert np.abs(back.vertices.astype(np.float64) - a.vertices).max() <= BOUND


def test_missing_anny_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "anny", None)  # import anny now raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'shapemetric\[human\]'"):
        B.sample_bodies(2)


def test_cli_reports_the_file_size(tmp_path, monkeypatch, capsys):
    import json

    from shapemetric.cli import main

    monkeypatch.setattr(B, "sample_bodies", lambda n, seed=0, progress=False: small_set(n, seed))
    out = tmp_path / "bodies.npz"
    args = ["human", "bodies", "--n", "5", "--seed", "2", "-o", str(out)]
    assert main([*args, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["bytes"] == out.stat().st_size > 0 and summary["bodies"] == 5
    assert summary["grid_step_m"] == B.GRID_STEP
    assert len(B.load_bodies(out)) == 5
    assert main(args) == 0
    err = capsys.readouterr().err
    assert f"{out}: {out.stat().st_size / 1e6:.3g} MB, coordinates within 0.05 mm" in err, err
