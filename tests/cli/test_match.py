"""``shapemetric match``: files in, one source vertex id per target vertex out."""

import numpy as np
import trimesh

from shapemetric.cli import main
from tests.shapes import make_bumpy_sphere, make_mirror_symmetric_sphere, random_rotation


def test_match_recovers_a_rotated_reordered_copy(tmp_path, capsys):
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(vertices))  # new vertex j is old vertex perm[j]
    moved = (vertices @ random_rotation(1).T)[perm]
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "a.ply")
    trimesh.Trimesh(moved, np.argsort(perm)[faces], process=False).export(tmp_path / "b.ply")
    assert (
        main(
            [
                "match",
                str(tmp_path / "a.ply"),
                str(tmp_path / "b.ply"),
                "-o",
                str(tmp_path / "map.txt"),
            ]
        )
        == 0
    )
    correspondence = np.loadtxt(tmp_path / "map.txt", dtype=int)
    assert correspondence.shape == (len(vertices),)
    assert (correspondence == perm).mean() > 0.99


def test_match_with_the_signature_alone_recovers_the_copy_too(tmp_path, capsys):
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    rng = np.random.default_rng(4)
    perm = rng.permutation(len(vertices))
    moved = (vertices @ random_rotation(2).T)[perm]
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "a.ply")
    trimesh.Trimesh(moved, np.argsort(perm)[faces], process=False).export(tmp_path / "b.ply")
    args = ["match", str(tmp_path / "a.ply"), str(tmp_path / "b.ply"), "-o"]
    assert main([*args, str(tmp_path / "wks.txt"), "--descriptors", "wks"]) == 0
    assert (np.loadtxt(tmp_path / "wks.txt", dtype=int) == perm).mean() > 0.99


def test_learn_descriptors_refuses_a_missing_data_set_in_one_line(tmp_path, capsys):
    code = main(
        [
            "learn",
            "descriptors",
            "--dataset",
            "faust",
            str(tmp_path / "no"),
            "-o",
            str(tmp_path / "n"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "no such folder" in err, err
    assert not (tmp_path / "n").exists()


def test_match_keeps_orientation_unless_told_intrinsic(tmp_path, capsys):
    """A symmetric shape and its mirror image: by default, vertex i of the image maps to the
    source vertex at the same place (mirror[i]); --intrinsic still writes a full map."""
    vertices, faces, mirror = make_mirror_symmetric_sphere()
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "a.ply")
    image = trimesh.Trimesh(vertices * [-1.0, 1.0, 1.0], faces[:, ::-1], process=False)
    image.export(tmp_path / "b.ply")
    args = ["match", str(tmp_path / "a.ply"), str(tmp_path / "b.ply"), "-o"]
    assert main([*args, str(tmp_path / "map.txt")]) == 0
    assert (np.loadtxt(tmp_path / "map.txt", dtype=int) == mirror).mean() > 0.99
    assert main([*args, str(tmp_path / "intrinsic.txt"), "--intrinsic"]) == 0
    assert np.loadtxt(tmp_path / "intrinsic.txt", dtype=int).shape == (len(vertices),)


def test_match_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    vertices, faces, _ = make_bumpy_sphere(subdivisions=2)
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "a.ply")
    np.save(tmp_path / "cloud.npy", vertices)
    for args in (
        ["match", str(tmp_path / "a.ply"), str(tmp_path / "cloud.npy")],
        ["match", str(tmp_path / "a.ply"), str(tmp_path / "missing.ply")],
    ):
        code = main([*args, "-o", str(tmp_path / "map.txt")])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, err
        assert not (tmp_path / "map.txt").exists()


def test_evaluate_matching_on_a_small_faust_layout(tmp_path, capsys):
    """Two copies of one mesh, vertices reordered: the protocol's errors are all zero."""
    import json

    vertices, faces, _ = make_bumpy_sphere(subdivisions=2)
    folder = tmp_path / "FAUST" / "vtx_5k"
    (folder / "corres").mkdir(parents=True)
    perm = np.random.default_rng(0).permutation(len(vertices))
    trimesh.Trimesh(vertices, faces, process=False).export(folder / "tr_reg_000.off")
    trimesh.Trimesh(vertices[perm], np.argsort(perm)[faces], process=False).export(
        folder / "tr_reg_001.off"
    )
    points = np.arange(len(vertices))
    np.savetxt(folder / "corres" / "tr_reg_000.vts", points + 1, fmt="%d")
    np.savetxt(folder / "corres" / "tr_reg_001.vts", np.argsort(perm) + 1, fmt="%d")
    (tmp_path / "FAUST" / "test_pairs.txt").write_text("tr_reg_000 tr_reg_001\n")
    code = main(
        [
            "evaluate",
            "matching",
            "--dataset",
            "faust",
            str(tmp_path / "FAUST"),
            "--out",
            str(tmp_path / "out"),
            "--quiet",
        ]
    )
    assert code == 0, capsys.readouterr().err
    results = json.loads((tmp_path / "out" / "matching.json").read_text())
    assert results["methods"]["spectral, m = 120"]["summary"]["mean_error"] == 0.0
    assert (tmp_path / "out" / "matching.md").exists() and (
        tmp_path / "out" / "matching.png"
    ).exists()
    assert (
        main(
            [
                "evaluate",
                "matching",
                "--dataset",
                "scape",
                str(tmp_path / "FAUST"),
                "--out",
                str(tmp_path / "o2"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "o2").exists()
