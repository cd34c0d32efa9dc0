"""Readers of the human-data sets: round trips of files written here, and bad files rejected."""

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.io import savemat

from shapemetric.datasets import (
    read_dutagaci,
    read_model,
    read_pid,
    read_point_ids,
    read_schelling,
    read_val,
    read_vr_gaze,
)
from shapemetric.errors import InvalidInputError

SHARED_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
VR_GAZE = SHARED_DATA / "saliency" / "vr_gaze"


@pytest.fixture(scope="module")
def ball():
    mesh = trimesh.creation.icosphere(subdivisions=1)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def write_off(path: Path, vertices, faces) -> None:
    lines = ["OFF", f"{len(vertices)} {len(faces)} 0"]
    lines += [" ".join(f"{x:.9g}" for x in v) for v in vertices]
    lines += ["3 " + " ".join(str(i) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")


# --- VR gaze ---------------------------------------------------------------------------------


def write_gaze(path: Path, points, **override) -> dict:
    n = len(points)
    rng = np.random.default_rng(0)
    arrays = {
        "xyz": points.astype(np.float32),
        "normal": (2 * np.pi * points).astype(np.float32),
        "fixation_time": rng.exponential(size=n).astype(np.float32),
        "salient_binary": (np.arange(n) % 7 == 0).astype(np.uint8),
    }
    arrays.update(override)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return arrays


def test_vr_gaze_round_trip_and_faces_follow_a_permuted_mesh(tmp_path, ball):
    vertices, faces = ball
    order = np.random.default_rng(1).permutation(len(vertices))
    # gaze points are the mesh vertices in another order: gaze[i] = vertices[order[i]]
    written = write_gaze(tmp_path / "gaze_train_ball.npz", vertices[order])
    np.savez(
        tmp_path / "mesh_ball.npz",
        vertices=vertices.astype(np.float32),
        faces=faces.astype(np.int32),
    )
    write_gaze(tmp_path / "gaze_test_apple.npz", vertices[:10])
    np.savez(tmp_path / "mesh_lonely.npz", vertices=vertices, faces=faces)  # ignored
    shapes = read_vr_gaze(tmp_path)
    assert [(s.name, s.split) for s in shapes] == [("apple", "test"), ("ball", "train")]
    apple, ball = shapes
    assert apple.faces is None and apple.alignment_error is None and apple.snapped_vertices == 0
    assert ball.points.dtype == np.float64 and ball.points.shape == (len(vertices), 3)
    assert np.array_equal(ball.points, written["xyz"].astype(np.float64))
    assert np.array_equal(ball.normals, written["normal"].astype(np.float64))
    assert np.array_equal(ball.fixation_time, written["fixation_time"].astype(np.float64))
    assert ball.salient.dtype == bool and np.array_equal(
        ball.salient, written["salient_binary"] == 1
    )
    assert ball.faces.dtype == np.int64 and ball.faces.shape == faces.shape
    # the re-indexed faces are the same triangles in space
    expected = np.sort(vertices.astype(np.float32)[faces].astype(np.float64), axis=1)
    assert np.allclose(np.sort(ball.points[ball.faces], axis=1), expected)
    assert ball.snapped_vertices == 0 and ball.alignment_error == 0.0


def test_vr_gaze_mesh_vertices_without_a_gaze_point_are_snapped(tmp_path, ball):
    vertices, faces = ball
    # drop vertex 0 from the gaze points: the mesh has one vertex no gaze point sits on
    write_gaze(tmp_path / "gaze_train_ball.npz", vertices[1:])
    np.savez(tmp_path / "mesh_ball.npz", vertices=vertices, faces=faces)
    (ball,) = read_vr_gaze(tmp_path)
    assert ball.snapped_vertices == 1
    nearest = np.linalg.norm(vertices[1:] - vertices[0], axis=1).min()
    assert ball.alignment_error == pytest.approx(nearest, rel=1e-6)
    assert ball.faces.max() < len(ball.points)
    assert len(ball.faces) < len(faces)  # the faces that collapsed are gone
    f = ball.faces
    assert np.all((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    assert len(np.unique(np.sort(f, axis=1), axis=0)) == len(f)


@pytest.mark.parametrize(
    "override, message",
    [
        ({"fixation_time": np.ones(5, np.float32)}, "fixation_time should have shape"),
        ({"normal": None}, "missing array(s) normal"),
        ({"salient_binary": np.full(12, 2, np.uint8)}, "only 0 and 1"),
        ({"fixation_time": -np.ones(12, np.float32)}, "negative"),
        ({"xyz": np.full((12, 3), np.nan, np.float32)}, "NaN"),
    ],
)
def test_vr_gaze_rejects_bad_arrays_naming_the_file(tmp_path, override, message):
    write_gaze(
        tmp_path / "gaze_train_x.npz", np.random.default_rng(2).normal(size=(12, 3)), **override
    )
    with pytest.raises(InvalidInputError, match="gaze_train_x.npz") as info:
        read_vr_gaze(tmp_path)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_vr_gaze_rejects_bad_meshes(tmp_path, ball):
    vertices, faces = ball
    write_gaze(tmp_path / "gaze_train_ball.npz", vertices)
    np.savez(tmp_path / "mesh_ball.npz", vertices=vertices, faces=faces + len(vertices))
    with pytest.raises(InvalidInputError, match=r"mesh_ball.npz: face indices"):
        read_vr_gaze(tmp_path)


def test_vr_gaze_rejects_a_missing_or_empty_folder(tmp_path):
    with pytest.raises(InvalidInputError, match="no such folder"):
        read_vr_gaze(tmp_path / "absent")
    (tmp_path / "gaze_notes.txt").write_text("not a gaze file")
    with pytest.raises(InvalidInputError, match="no gaze_<split>_<name>.npz files"):
        read_vr_gaze(tmp_path)
    (tmp_path / "gaze_train_bad.npz").write_text("not an npz")
    with pytest.raises(InvalidInputError, match="not a readable .npz"):
        read_vr_gaze(tmp_path)


@pytest.mark.skipif(not VR_GAZE.is_dir(), reason=f"shared data set not present at {VR_GAZE}")
def test_vr_gaze_shared_data_set():
    shapes = read_vr_gaze(VR_GAZE)
    assert len(shapes) == 42
    assert [s.name for s in shapes] == sorted(s.name for s in shapes)
    with_faces = [s for s in shapes if s.faces is not None]
    assert len(with_faces) == 19
    for s in shapes:
        assert s.points.shape == (20000, 3) and s.points.dtype == np.float64
        assert s.normals.shape == (20000, 3) and s.normals.dtype == np.float64
        assert s.fixation_time.shape == (20000,) and s.fixation_time.dtype == np.float64
        assert s.salient.shape == (20000,) and s.salient.dtype == bool
        assert 0 < s.salient.sum() < 0.06 * 20000 and s.fixation_time.min() >= 0
    for s in with_faces:
        assert s.faces.dtype == np.int64 and s.faces.shape[1] == 3
        assert s.faces.min() >= 0 and s.faces.max() < 20000
    exact = {s.name for s in with_faces if s.snapped_vertices == 0}
    assert len(exact) == 17 and {"alien2", "car"}.isdisjoint(exact)
    assert all(s.alignment_error == 0.0 for s in with_faces if s.name in exact)


# --- Schelling -------------------------------------------------------------------------------


def test_schelling_round_trip(tmp_path, ball):
    vertices, faces = ball
    n = len(vertices)
    values = np.linspace(0, 1, n) ** 2
    write_off(tmp_path / "12.off", vertices, faces)
    (tmp_path / "12.val").write_text("".join(f"{v:g}\n" for v in values))
    (tmp_path / "12_alice.pid").write_text("0\n5\n11\n")
    (tmp_path / "12").mkdir()
    (tmp_path / "12" / "bob.pid").write_text("3\n3\n")
    sub = tmp_path / "meshes"
    sub.mkdir()
    write_off(sub / "120.off", vertices, faces)  # no values, one user by prefix
    (tmp_path / "120-carol.pid").write_text("")
    shapes = read_schelling(tmp_path)
    assert [s.name for s in shapes] == ["12", "120"]
    twelve, other = shapes
    assert np.allclose(twelve.vertices, vertices) and np.array_equal(twelve.faces, faces)
    assert np.allclose(twelve.values, values, rtol=1e-5, atol=1e-6)
    assert twelve.users == ("12_alice", "bob")
    assert [p.tolist() for p in twelve.user_points] == [[0, 5, 11], [3, 3]]
    assert other.values is None and other.users == ("120-carol",)
    assert other.user_points[0].dtype == np.int64 and other.user_points[0].size == 0


def test_read_val_and_pid(tmp_path):
    (tmp_path / "a.val").write_text("0.5 1e-3\n2\n")
    assert read_val(tmp_path / "a.val", 3).tolist() == [0.5, 0.001, 2.0]
    (tmp_path / "a.pid").write_text("1\n2\n3\n")
    assert read_pid(tmp_path / "a.pid", 3, index_base=1).tolist() == [0, 1, 2]
    assert read_pid(tmp_path / "a.pid", 4).tolist() == [1, 2, 3]


@pytest.mark.parametrize(
    "name, text, reader, message",
    [
        ("a.val", "1\n2\n", lambda p: read_val(p, 3), "2 values but the mesh has 3 vertices"),
        ("a.val", "1\n2\n3\n4\n", lambda p: read_val(p, 3), "4 values"),
        ("a.val", "1\nx\n3\n", lambda p: read_val(p, 3), "'x' is not a number"),
        ("a.val", "1\nnan\n3\n", lambda p: read_val(p, 3), "NaN or inf"),
        ("a.pid", "0\n3\n", lambda p: read_pid(p, 3), "vertex id 3 is out of range"),
        ("a.pid", "-1\n", lambda p: read_pid(p, 3), "vertex id -1 is out of range"),
        ("a.pid", "0\n1.5\n", lambda p: read_pid(p, 3), "'1.5' is not an integer"),
        ("a.pid", "0\n", lambda p: read_pid(p, 3, index_base=1), "vertex id 0 is out of range"),
    ],
)
def test_schelling_files_are_validated(tmp_path, name, text, reader, message):
    (tmp_path / name).write_text(text)
    with pytest.raises(InvalidInputError, match=name) as info:
        reader(tmp_path / name)
    assert message in str(info.value)


def test_schelling_rejects_missing_and_unpaired_files(tmp_path, ball):
    vertices, faces = ball
    with pytest.raises(InvalidInputError, match="no such file"):
        read_val(tmp_path / "absent.val", 3)
    with pytest.raises(InvalidInputError, match="no such folder"):
        read_schelling(tmp_path / "absent")
    with pytest.raises(InvalidInputError, match="no .off meshes"):
        read_schelling(tmp_path)
    write_off(tmp_path / "7.off", vertices, faces)
    (tmp_path / "8.val").write_text("1\n")
    with pytest.raises(InvalidInputError, match=r"8.val: no mesh 8.off"):
        read_schelling(tmp_path)
    (tmp_path / "8.val").unlink()
    (tmp_path / "77.pid").write_text("1\n")  # '7' does not own '77'
    with pytest.raises(InvalidInputError, match=r"77.pid: no mesh to pair it with"):
        read_schelling(tmp_path)
    (tmp_path / "77.pid").unlink()
    (tmp_path / "7.val").write_text("1\n2\n")
    with pytest.raises(InvalidInputError, match=r"7.val: 2 values but the mesh has 42"):
        read_schelling(tmp_path)


# --- Dutagaci et al. -------------------------------------------------------------------------


def test_dutagaci_round_trip(tmp_path, ball):
    vertices, faces = ball
    models, points = tmp_path / "MODEL_DATASET", tmp_path / "points"
    models.mkdir()
    savemat(models / "cow.mat", {"V": vertices, "F": (faces + 1).astype(float)})
    write_off(models / "teddy.off", vertices, faces)
    (points / "cow").mkdir(parents=True)
    savemat(points / "cow" / "subject01.mat", {"IP_vertex_indices": np.array([[1, 7, 42]])})
    (points / "cow" / "subject02.txt").write_text("0\n41\n")
    (points / "cow" / "notes.md").write_text("ignored")
    cow, teddy = read_dutagaci(models, points)
    assert cow.name == "cow" and np.allclose(cow.vertices, vertices)
    assert np.array_equal(cow.faces, faces)
    assert cow.subjects == ("subject01", "subject02")
    assert [p.tolist() for p in cow.subject_points] == [[0, 6, 41], [0, 41]]
    assert teddy.subject_points == () and np.array_equal(teddy.faces, faces)
    assert [m.name for m in read_dutagaci(models)] == ["cow", "teddy"]


def test_read_point_ids_of_a_detector_output(tmp_path):
    savemat(tmp_path / "ours.mat", {"IP_vertex_indices": np.array([3.0, 1.0, 2.0])})
    assert read_point_ids(tmp_path / "ours.mat", 3).tolist() == [2, 0, 1]
    savemat(tmp_path / "two.mat", {"a": np.array([1]), "b": np.array([2])})
    assert read_point_ids(tmp_path / "two.mat", 3, key="b").tolist() == [1]
    with pytest.raises(InvalidInputError, match="say which with key="):
        read_point_ids(tmp_path / "two.mat", 3)
    assert read_point_ids(tmp_path / "two.mat", 3, index_base=0, key="a").tolist() == [1]


@pytest.mark.parametrize(
    "data, message",
    [
        ({"IP_vertex_indices": np.array([0, 1])}, "vertex id 0 is out of range"),
        ({"IP_vertex_indices": np.array([1, 4])}, "vertex id 4 is out of range"),
        ({"IP_vertex_indices": np.array([1.5])}, "should be integers"),
        ({"IP_vertex_indices": np.ones((2, 2))}, "should be a vector"),
    ],
)
def test_dutagaci_point_files_are_validated(tmp_path, data, message):
    savemat(tmp_path / "p.mat", data)
    with pytest.raises(InvalidInputError, match="p.mat") as info:
        read_point_ids(tmp_path / "p.mat", 3)
    assert message in str(info.value)


def test_dutagaci_models_are_validated(tmp_path, ball):
    vertices, faces = ball
    savemat(tmp_path / "zero_based.mat", {"V": vertices, "F": faces})
    with pytest.raises(InvalidInputError, match=r"zero_based.mat: F should hold 1-based"):
        read_model(tmp_path / "zero_based.mat")
    savemat(tmp_path / "no_faces.mat", {"V": vertices})
    with pytest.raises(InvalidInputError, match=r"no_faces.mat: missing variable\(s\) F"):
        read_model(tmp_path / "no_faces.mat")
    (tmp_path / "junk.mat").write_text("not matlab")
    with pytest.raises(InvalidInputError, match="junk.mat: not a readable .mat"):
        read_model(tmp_path / "junk.mat")
    with pytest.raises(InvalidInputError, match="no such file"):
        read_model(tmp_path / "absent.mat")


def test_dutagaci_rejects_missing_folders_and_orphan_points(tmp_path, ball):
    vertices, faces = ball
    with pytest.raises(InvalidInputError, match="no such folder"):
        read_dutagaci(tmp_path / "absent")
    with pytest.raises(InvalidInputError, match="no model files"):
        read_dutagaci(tmp_path)
    savemat(tmp_path / "cow.mat", {"V": vertices, "F": faces + 1})
    (tmp_path / "points" / "horse").mkdir(parents=True)
    with pytest.raises(InvalidInputError, match=r"horse: no model 'horse'"):
        read_dutagaci(tmp_path, tmp_path / "points")
    with pytest.raises(InvalidInputError, match="no such folder"):
        read_dutagaci(tmp_path, tmp_path / "nowhere")
