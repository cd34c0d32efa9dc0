"""The command line, run as a user runs it: a real process, real files."""

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import plyfile
import pytest

from shapemetric.data import BUNNY

FAST = ["--samples", "800", "--grid", "64"]

TETRA_FACES = "3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n"
BAD_INPUTS = {
    "empty.ply": (b"", "empty"),
    "junk.obj": (b"hello, not a mesh\n", "no geometry"),
    "junk.ply": (b"\x00\x01garbage" * 20, "not a readable mesh"),
    "truncated.ply": (BUNNY.read_bytes()[:30000], "not a readable mesh"),
    "nan.off": (f"OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\nnan 0 1\n{TETRA_FACES}".encode(), "NaN or inf"),
    "inf.off": (f"OFF\n4 4 0\n0 0 0\n1 0 0\n0 inf 0\n0 0 1\n{TETRA_FACES}".encode(), "NaN or inf"),
    "range.off": (b"OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 9\n", "outside the range"),
    "flat.off": (f"OFF\n4 4 0\n1 1 1\n1 1 1\n1 1 1\n1 1 1\n{TETRA_FACES}".encode(), "zero total"),
    "three.off": (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "at least 4 points"),
}


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "shapemetric", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("name", sorted(BAD_INPUTS))
def test_bad_input_gives_one_line_exit_2_and_no_output(tmp_path, name):
    content, message = BAD_INPUTS[name]
    source = tmp_path / name
    source.write_bytes(content)
    before = digest(source)
    out = tmp_path / "out"
    out.mkdir()
    result = run("saliency", source, "-o", out / "s.ply", "--values", out / "s.npy", *FAST)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert message in lines[0] and "Traceback" not in result.stderr
    assert list(out.iterdir()) == []  # nothing written, not even a temporary file
    assert digest(source) == before


@pytest.mark.parametrize(
    "args, message",
    [
        (["missing.ply", "-o", "x.ply"], "no such file"),
        ([BUNNY, "-o", "x.obj"], "should end in .ply"),
        ([BUNNY, "--values", "x.txt"], "should end in .npy"),
        ([BUNNY, "-o", "no/such/folder/x.ply"], "does not exist"),
        ([BUNNY], "nothing to write"),
        ([BUNNY, "--json", "--sparsity", "2"], "sparsity"),
        ([BUNNY, "--json", "--scales", "a,b"], "comma-separated"),
        ([BUNNY, "--json", "--samples", "many"], "invalid int"),
        ([BUNNY, "--json", "--seed", "-1"], "seed"),
        ([BUNNY, "--json", "--sigma", "inf"], "sigma"),
    ],
)
def test_bad_arguments_give_one_line_exit_2(tmp_path, args, message):
    result = run("saliency", *args, cwd=tmp_path)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert message in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_output_that_is_a_folder_is_refused(tmp_path):
    (tmp_path / "out.ply").mkdir()
    result = run("saliency", BUNNY, "-o", tmp_path / "out.ply", *FAST)
    assert result.returncode == 2 and "not a file" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "points, method, message",
    [
        (np.zeros((10, 3)), "ours", "coincide"),
        (np.linspace(0, 1, 60)[:, None] * np.ones((1, 3)), "si", "Laplacian"),
    ],
)
def test_degenerate_point_clouds_are_refused(tmp_path, points, method, message):
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, points)
    result = run("saliency", cloud, "--json", "--method", method, *FAST)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_features_of_a_tiny_cloud(tmp_path):
    cloud = tmp_path / "five.npy"
    np.save(cloud, np.random.default_rng(0).normal(size=(5, 3)))
    values = tmp_path / "v.npy"
    np.save(values, np.arange(5.0))
    result = run("features", cloud, "-o", tmp_path / "p.json", "--from-values", values, "--quiet")
    assert result.returncode == 0, result.stderr
    bad = run(
        "features", cloud, "-o", tmp_path / "q.json", "--from-values", values, "--separation", "nan"
    )
    assert bad.returncode == 2 and "separation" in bad.stderr


def test_output_may_not_overwrite_the_input(tmp_path):
    source = tmp_path / "bunny.ply"
    source.write_bytes(BUNNY.read_bytes())
    result = run("saliency", source, "-o", source, *FAST)
    assert result.returncode == 2 and "overwrite the input" in result.stderr
    assert source.read_bytes() == BUNNY.read_bytes()


@pytest.fixture(scope="module")
def bunny_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bunny")
    source = folder / "bunny.ply"
    source.write_bytes(BUNNY.read_bytes())
    before = digest(source)
    result = run(
        "saliency",
        source,
        "-o",
        folder / "out.ply",
        "--values",
        folder / "out.npy",
        "--json",
        "--seed",
        "3",
        *FAST,
    )
    assert result.returncode == 0, result.stderr
    assert digest(source) == before
    return folder, json.loads(result.stdout)


def test_json_summary(bunny_run):
    _, summary = bunny_run
    assert summary["n_vertices"] == 1839 and summary["n_samples"] == 800
    assert 0.0 < summary["gini"] < 1.0 and summary["iterations"] >= 1
    timings = summary["timings"]
    assert set(timings) == {"descriptors", "saliency", "interpolation", "total"}
    stages = timings["descriptors"] + timings["saliency"] + timings["interpolation"]
    assert timings["total"] == pytest.approx(stages, rel=0.05)


def test_ply_has_quality_and_colours_in_input_order(bunny_run):
    folder, _ = bunny_run
    data = plyfile.PlyData.read(str(folder / "out.ply"))
    vertex = data["vertex"]
    names = [p.name for p in vertex.properties]
    assert names == ["x", "y", "z", "quality", "red", "green", "blue", "alpha"]
    source = plyfile.PlyData.read(str(BUNNY))["vertex"]
    np.testing.assert_array_equal(vertex["x"], source["x"])
    values = np.load(folder / "out.npy")
    assert values.dtype == np.float32 and values.shape == (1839,)
    np.testing.assert_array_equal(vertex["quality"], values)
    # colour follows the value: the most salient vertex is the brightest
    brightness = vertex["red"].astype(int) + vertex["green"] + vertex["blue"]
    assert brightness[np.argmax(values)] > brightness[np.argmin(values)]
    assert len(data["face"]) == 3674


def test_same_seed_same_files(bunny_run, tmp_path):
    folder, _ = bunny_run
    result = run("saliency", BUNNY, "--values", tmp_path / "again.npy", "--seed", "3", *FAST)
    assert result.returncode == 0, result.stderr
    np.testing.assert_array_equal(np.load(tmp_path / "again.npy"), np.load(folder / "out.npy"))


def test_point_cloud_and_quiet_mode(tmp_path):
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, plyfile.PlyData.read(str(BUNNY))["vertex"].data[["x", "y", "z"]].tolist())
    result = run("saliency", cloud, "-o", tmp_path / "cloud.ply", "--quiet", *FAST)
    assert result.returncode == 0, result.stderr
    assert result.stdout == "" and result.stderr == ""
    assert "face" not in [e.name for e in plyfile.PlyData.read(str(tmp_path / "cloud.ply"))]


def test_degenerate_faces_are_dropped_and_counted(tmp_path):
    data = plyfile.PlyData.read(str(BUNNY))
    faces = np.vstack([data["face"]["vertex_indices"].tolist(), [[0, 0, 1], [5, 6, 6]]])
    source = tmp_path / "degenerate.off"
    v = np.stack([data["vertex"][a] for a in "xyz"], axis=1)
    lines = ["OFF", f"{len(v)} {len(faces)} 0"] + [" ".join(map(str, p)) for p in v]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    source.write_text("\n".join(lines) + "\n")
    result = run("saliency", source, "--json", *FAST)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["dropped_faces"] == 2


@pytest.mark.skipif(os.environ.get("SHAPEMETRIC_SKIP_RENDER") == "1", reason="rendering off")
def test_render_option_writes_a_picture(tmp_path):
    result = run("saliency", BUNNY, "--render", tmp_path / "bunny.png", "--quiet", *FAST)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""  # VTK's warnings stay off the terminal
    assert (tmp_path / "bunny.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_samples_left_unset_keep_each_methods_default():
    import argparse

    from shapemetric.cli._options import saliency_parameters
    from shapemetric.saliency import SaliencyParameters

    options = dict(
        scales="0.02,0.04,0.06,0.08,0.1",
        seed=0,
        sparsity=0.2,
        sigma=0.02,
        grid=None,
        continuation=0.0,
    )
    unset = saliency_parameters(argparse.Namespace(samples=None, **options))
    assert unset == SaliencyParameters() and unset.n_samples == 5000
    assert saliency_parameters(argparse.Namespace(samples=900, **options)).n_samples == 900


def test_rank_colour_scale_colours_the_ply_by_rank(bunny_run, tmp_path):
    from shapemetric.viz.colormap import saliency_colors

    folder, _ = bunny_run
    result = run(
        "saliency",
        BUNNY,
        "-o",
        tmp_path / "rank.ply",
        "--colour-scale",
        "rank",
        "--seed",
        "3",
        *FAST,
    )
    assert result.returncode == 0, result.stderr
    vertex = plyfile.PlyData.read(str(tmp_path / "rank.ply"))["vertex"]
    values = np.load(folder / "out.npy")  # same seed: the same map
    np.testing.assert_array_equal(vertex["quality"], values)  # the values are unchanged
    rgb = np.stack([vertex[c] for c in ("red", "green", "blue")], axis=1)
    # the colours were ranked in float64, the file holds float32: values that round to the
    # same float32 may rank apart, so a few colours differ by a step
    expected = saliency_colors(values, scale="rank")[:, :3].astype(int)
    assert np.abs(rgb.astype(int) - expected).max() <= 3
    linear = plyfile.PlyData.read(str(folder / "out.ply"))["vertex"]
    assert not np.array_equal(rgb[:, 0], linear["red"])
    bad = run("saliency", BUNNY, "-o", tmp_path / "bad.ply", "--colour-scale", "log", *FAST)
    assert bad.returncode == 2 and "colour-scale" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad.ply").exists()
