"""``shapemetric match --json``: timings, the orientation verdict and notes on one line."""

import json

import numpy as np
import trimesh

from shapemetric.cli import main
from tests.shapes import make_bumpy_sphere


def test_match_json_reports_timings_orientation_and_pieces(tmp_path, capsys):
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    vertices = vertices * [1.3, 1.0, 0.8]
    trimesh.Trimesh(vertices * 20.0, faces, process=False).export(tmp_path / "a.ply")
    extra = np.r_[vertices, vertices[:3] + 5.0]  # a stray triangle beside the shape
    trimesh.Trimesh(extra, np.r_[faces, [[642, 643, 644]]], process=False).export(
        tmp_path / "b.ply"
    )
    args = ["match", str(tmp_path / "a.ply"), str(tmp_path / "b.ply"), "-o"]
    assert main([*args, str(tmp_path / "map.txt"), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert captured.err == ""  # --json: no progress, no notes on stderr
    assert summary["orientation"] == "kept" and summary["orientation_agreement"] > 0.9
    assert not summary["reduced_basis"]
    assert {"embedding", "hypotheses", "orientation", "refinement", "total"} <= set(
        summary["timings"]
    )
    assert "largest" in summary["notes"][0]
    found = np.loadtxt(tmp_path / "map.txt", dtype=int)
    assert (found[:642] == np.arange(642)).mean() > 0.99
    assert main([*args, str(tmp_path / "again.txt")]) == 0
    assert "2 separate pieces" in capsys.readouterr().err


def test_match_with_a_model_reports_timings_and_the_orientation_too(tmp_path, capsys):
    import pytest

    pytest.importorskip("torch")
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    vertices = vertices * [1.3, 1.0, 0.8]
    rng = np.random.default_rng(0)
    order = rng.permutation(len(vertices))
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "a.ply")
    trimesh.Trimesh(vertices[order], np.argsort(order)[faces], process=False).export(
        tmp_path / "b.ply"
    )
    args = ["match", str(tmp_path / "a.ply"), str(tmp_path / "b.ply"), "-o"]
    assert main([*args, str(tmp_path / "map.txt"), "--model", "default", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["learned_beside"] and summary["orientation"] == "kept"
    assert summary["orientation_agreement"] > 0.9 and not summary["reduced_basis"]
    assert {"embedding", "hypotheses", "joint", "total"} <= set(summary["timings"])
    found = np.loadtxt(tmp_path / "map.txt", dtype=int)
    assert (found == order).mean() > 0.95  # target vertex i is source vertex order[i]
