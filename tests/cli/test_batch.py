"""Many inputs through the command line: a folder with good and broken meshes, a rerun that
skips, features over a glob, match over a pairs file."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np

from shapemetric.data import BUNNY
from tests.cli.test_saliency import FAST, run


def _rows(path):
    with open(path, newline="") as handle:
        return {row["input"]: row for row in csv.DictReader(handle)}


def _scans(tmp_path):
    folder = tmp_path / "scans"
    (folder / "sub").mkdir(parents=True)
    shutil.copy(BUNNY, folder / "bunny.ply")
    shutil.copy(BUNNY, folder / "sub" / "again.ply")
    (folder / "sub" / "empty.ply").write_bytes(b"")
    (folder / "junk.obj").write_text("hello, not a mesh\n")
    return folder


def test_a_folder_writes_every_good_output_lists_the_broken_and_exits_2(tmp_path):
    folder = _scans(tmp_path)
    out = tmp_path / "out"
    first = run("saliency", folder, "-o", out, *FAST, "--workers", "1", "--json")
    assert first.returncode == 2, first.stderr
    summary = json.loads(first.stdout)
    assert (summary["done"], summary["failed"], summary["skipped"]) == (2, 2, 0)
    assert "failed: junk.obj" in first.stderr and "failed: sub/empty.ply" in first.stderr
    assert "Traceback" not in first.stderr
    rows = _rows(out / "results.csv")
    assert rows["sub/empty.ply"]["status"] == "failed" and "empty" in rows["sub/empty.ply"]["error"]
    assert rows["bunny.ply"]["status"] == "done" and rows["bunny.ply"]["n_vertices"] == "1839"
    assert float(rows["bunny.ply"]["gini"]) > 0.3
    for name in ("bunny", "sub/again"):
        values = np.load(out / f"{name}.npy")
        assert values.shape == (1839,) and (out / f"{name}.ply").is_file()
    np.testing.assert_array_equal(np.load(out / "bunny.npy"), np.load(out / "sub/again.npy"))
    stamp = (out / "bunny.npy").stat().st_mtime_ns

    again = run("saliency", folder, "-o", out, *FAST, "--workers", "1", "--json")
    assert again.returncode == 2
    assert json.loads(again.stdout)["skipped"] == 2
    assert (out / "bunny.npy").stat().st_mtime_ns == stamp  # not recomputed
    assert _rows(out / "results.csv")["bunny.ply"]["status"] == "skipped"

    forced = run("saliency", folder, "-o", out, *FAST, "--workers", "1", "--force", "--json")
    assert json.loads(forced.stdout)["done"] == 2
    assert (out / "bunny.npy").stat().st_mtime_ns != stamp


def test_other_settings_redo_and_a_foreign_folder_is_refused(tmp_path):
    folder = tmp_path / "scans"
    folder.mkdir()
    shutil.copy(BUNNY, folder / "bunny.ply")
    out = tmp_path / "out"
    assert run("saliency", folder, "-o", out, *FAST, "--workers", "1", "--quiet").returncode == 0
    other = run("saliency", folder, "-o", out, *FAST, "--seed", "3", "--workers", "1", "--json")
    assert json.loads(other.stdout)["done"] == 1
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep")
    refused = run("saliency", folder, "-o", foreign, *FAST)
    assert refused.returncode == 2 and "not empty" in refused.stderr
    inside = run("saliency", folder, "-o", folder / "out", *FAST)
    assert inside.returncode == 2 and "inside the input folder" in inside.stderr
    listing = tmp_path / "list.txt"
    listing.write_text("scans/bunny.ply\nscans/missing.ply\n")
    missing = run("saliency", listing, "-o", tmp_path / "o2", *FAST)
    assert missing.returncode == 2 and "missing.ply" in missing.stderr
    assert not (tmp_path / "o2").exists()


def test_features_over_a_glob_and_two_local_workers(tmp_path):
    folder = tmp_path / "scans"
    folder.mkdir()
    shutil.copy(BUNNY, folder / "a.ply")
    shutil.copy(BUNNY, folder / "b.ply")
    out = tmp_path / "out"
    result = run("features", f"{folder}/*.ply", "-o", out, *FAST, "--workers", "2", "--quiet")
    assert result.returncode == 0, result.stderr
    a, b = (json.loads((out / f"{n}.json").read_text()) for n in "ab")
    assert a["points"] == b["points"] and a["n_points"] > 0
    assert _rows(out / "results.csv")["a.ply"]["n_points"] == str(a["n_points"])


def test_match_over_a_pairs_file(tmp_path):
    shutil.copy(BUNNY, tmp_path / "a.ply")
    shutil.copy(BUNNY, tmp_path / "b.ply")
    (tmp_path / "broken.ply").write_text("nope")
    pairs = tmp_path / "pairs.txt"
    pairs.write_text("a.ply b.ply\na.ply broken.ply\n")
    out = tmp_path / "maps"
    result = run("match", "--pairs", pairs, "-o", out, "--m", "10", "--workers", "1", "--json")
    assert result.returncode == 2, result.stderr
    rows = _rows(out / "results.csv")
    assert rows["a.ply -> b.ply"]["status"] == "done"
    assert rows["a.ply -> broken.ply"]["status"] == "failed"
    correspondence = np.loadtxt(out / "a--b.txt", dtype=int)
    assert correspondence.shape == (1839,)
    assert np.mean(correspondence == np.arange(1839)) > 0.9  # a shape matched to itself
