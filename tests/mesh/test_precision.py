"""Output PLYs keep float64 positions when float32 would change them."""

from __future__ import annotations

import json

import numpy as np
import plyfile

from shapemetric.data import BUNNY
from shapemetric.mesh import load_shape
from shapemetric.mesh.io import position_dtype
from tests.cli.test_saliency import FAST, run


def test_position_dtype_is_float32_only_when_exact():
    assert position_dtype(np.array([[0.5, 1.25, 3.0]])) == np.float32
    assert position_dtype(np.array([[1e7 + 0.1, 0.0, 0.0]])) == np.float64


def test_a_survey_offset_bunny_comes_back_exact(tmp_path):
    bunny = load_shape(BUNNY)
    vertices = bunny.vertices + np.array([1e7, -2e7, 3e6])
    vertex = np.empty(len(vertices), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    for i, axis in enumerate("xyz"):
        vertex[axis] = vertices[:, i]
    face = np.empty(len(bunny.faces), dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = bunny.faces
    source = tmp_path / "survey.ply"
    plyfile.PlyData(
        [plyfile.PlyElement.describe(vertex, "vertex"), plyfile.PlyElement.describe(face, "face")]
    ).write(str(source))
    out = tmp_path / "out.ply"
    result = run("saliency", source, "-o", out, *FAST, "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["warnings"] == []
    back = plyfile.PlyData.read(str(out))["vertex"]
    assert back["x"].dtype == np.float64
    np.testing.assert_array_equal(np.stack([back[a] for a in "xyz"], axis=1), vertices)
    small = tmp_path / "small.ply"
    assert run("saliency", BUNNY, "-o", small, *FAST, "--quiet").returncode == 0
    assert plyfile.PlyData.read(str(small))["vertex"]["x"].dtype == np.float32


def test_the_stray_triangle_bunny_warns_and_keeps_its_map(tmp_path):
    bunny = load_shape(BUNNY)
    n = len(bunny.vertices)
    lines = ["OFF", f"{n + 3} {len(bunny.faces) + 1} 0"]
    lines += [" ".join(f"{c:.9g}" for c in p) for p in bunny.vertices]
    lines += ["1000000 0 0", "1000000.01 0 0", "1000000 0.01 0"]
    lines += [f"3 {a} {b} {c}" for a, b, c in bunny.faces] + [f"3 {n} {n + 1} {n + 2}"]
    messy = tmp_path / "messy.off"
    messy.write_text("\n".join(lines) + "\n")
    result = run("saliency", messy, "--values", tmp_path / "v.npy", *FAST, "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["stray_fragments"] == 1
    assert "shapemetric: warning:" in result.stderr and "stray fragment" in result.stderr
    values = np.load(tmp_path / "v.npy")
    assert values[:n].std() > 0.05  # a real map, not a constant one
