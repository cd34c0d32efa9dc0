"""``shapemetric viewpoint``: the picture and the cameras, --json, many inputs, and bad input
(one line, exit 2, nothing written)."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest
from PIL import Image

from shapemetric.data import BUNNY
from tests.cli.test_contract import cli, one_line

pytest.importorskip("pyvista")


@pytest.fixture(scope="module")
def bunny_values(tmp_path_factory):
    """A map on the bunny that is high on its upper half (+y), as a values file."""
    from shapemetric.mesh import load_shape

    vertices = load_shape(BUNNY).vertices
    path = tmp_path_factory.mktemp("values") / "map.npy"
    height = vertices[:, 1]
    np.save(path, ((height - height.min()) / np.ptp(height)).astype(np.float32) ** 4)
    return path


def test_a_values_file_gives_the_picture_and_the_cameras(capsys, tmp_path, bunny_values):
    out = tmp_path / "view.png"
    code, stdout, err = cli(
        capsys, "viewpoint", BUNNY, "-o", out, "--saliency", bunny_values, "--n", 2, "--json"
    )
    assert code == 0, err
    summary = json.loads(stdout)
    cameras = tmp_path / "view.json"
    assert summary["outputs"] == {"render": str(out), "cameras": str(cameras)}
    document = json.loads(cameras.read_text())
    assert document["saliency"] == str(bunny_values) and document["n_views"] == 2
    assert [v["rank"] for v in document["views"]] == [1, 2]
    best = document["views"][0]
    assert {"direction", "up", "position", "focal_point", "score"} <= set(best)
    # a map high on top is best seen from above
    assert best["direction"][1] > 0.5
    assert best["score"] >= document["views"][1]["score"]
    picture = np.asarray(Image.open(out).convert("RGB"))
    assert picture.shape[1] == 2 * 480 and picture.shape[0] > 480  # two panels and a bar
    assert (picture < 200).any(axis=2).mean() > 0.05  # not blank


def test_a_method_computes_the_map_and_json_alone_writes_nothing(capsys, tmp_path):
    code, stdout, err = cli(capsys, "viewpoint", BUNNY, "--saliency", "mc", "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["saliency"] == "mc" and summary["outputs"] == {}
    assert len(summary["views"]) == 1
    assert list(tmp_path.iterdir()) == []


def test_the_same_command_gives_the_same_cameras(capsys, tmp_path, bunny_values):
    runs = []
    for name in ("a", "b"):
        code, _, err = cli(
            capsys, "viewpoint", BUNNY, "-o", tmp_path / f"{name}.png", "--saliency", bunny_values
        )
        assert code == 0, err
        runs.append(json.loads((tmp_path / f"{name}.json").read_text())["views"])
    assert runs[0] == runs[1]


def test_a_folder_of_meshes_gives_a_picture_and_cameras_each(capsys, tmp_path):
    folder = tmp_path / "meshes"
    (folder / "sub").mkdir(parents=True)
    shutil.copy(BUNNY, folder / "bunny.ply")
    shutil.copy(BUNNY, folder / "sub" / "again.ply")
    (folder / "broken.off").write_text("OFF\n3 1 0\n")
    out = tmp_path / "out"
    code, stdout, err = cli(
        capsys, "viewpoint", folder, "-o", out, "--saliency", "mc", "--workers", 1, "--json"
    )
    assert code == 2, err  # the broken one
    assert json.loads(stdout)["done"] == 2
    for name in ("bunny", "sub/again"):
        assert (out / f"{name}.png").is_file()
        assert json.loads((out / f"{name}.json").read_text())["n_views"] == 1
    with open(out / "results.csv", newline="") as handle:
        rows = {row["input"]: row for row in csv.DictReader(handle)}
    assert rows["broken.off"]["status"] == "failed"
    assert float(rows["bunny.ply"]["best_score"]) > 0


# ------------------------------------------------------------------ bad input


def _nothing_written(folder):
    assert [p.name for p in folder.iterdir() if p.suffix in (".png", ".json")] == []


def test_values_of_the_wrong_length_are_one_line(capsys, tmp_path):
    short = tmp_path / "short.npy"
    np.save(short, np.ones(10))
    code, _, err = cli(capsys, "viewpoint", BUNNY, "-o", tmp_path / "v.png", "--saliency", short)
    one_line(code, err, f"--saliency {short}: 10 values but the mesh has 1839 vertices")
    _nothing_written(tmp_path)


def test_a_point_cloud_is_one_line(capsys, tmp_path):
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, np.random.default_rng(0).normal(size=(200, 3)))
    code, _, err = cli(capsys, "viewpoint", cloud, "-o", tmp_path / "v.png")
    one_line(code, err, f"{cloud}: a point cloud", "triangle mesh")
    _nothing_written(tmp_path)


@pytest.mark.parametrize(
    "option, needle",
    [
        (["--n", "0"], "--n: must be positive"),
        (["--n", "30"], "--n should be at most 26"),
        (["--separation", "200"], "--separation should be in [0, 180)"),
        (["--saliency", "nope"], "--saliency nope: neither a method"),
        (["--saliency", "missing.npy"], "--saliency missing.npy: no such file"),
        (["--resolution", "8"], "--resolution should be a whole number in [16, 4096]"),
        (["--saliency", "ms", "--model", "m"], "--model is used by --saliency learned only"),
    ],
)
def test_bad_options_are_one_line_and_write_nothing(capsys, tmp_path, option, needle):
    code, _, err = cli(capsys, "viewpoint", BUNNY, "-o", tmp_path / "v.png", *option)
    one_line(code, err, needle)
    _nothing_written(tmp_path)


def test_nothing_to_write_is_one_line(capsys):
    code, _, err = cli(capsys, "viewpoint", BUNNY)
    one_line(code, err, "nothing to write", "-o VIEW.png", "--json")
