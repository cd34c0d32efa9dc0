"""``shapemetric simplify`` as a user runs it: one mesh with each kind of --saliency, bad input
(one line, exit 2, nothing written), the same bytes for the same input, a folder with a rerun,
and the same results through a Dask cluster."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import plyfile
import pytest

from shapemetric.cli import main
from shapemetric.data import BUNNY
from tests.cli.test_saliency import run

N_FACES = 3674  # the bundled bunny's
N_VERTICES = 1839


def cli(capsys, *args):
    """The CLI in this process: (exit status, stdout, stderr)."""
    try:
        code = main([str(a) for a in args])
    except SystemExit as exit_:  # argparse's usage errors
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_one_mesh_keeps_the_saliency_on_its_vertices(tmp_path, capsys):
    out = tmp_path / "small.ply"
    code, stdout, err = cli(capsys, "simplify", BUNNY, "-o", out, "--faces", "0.1", "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["saliency"] == "ours" and summary["reached"]
    assert summary["input_faces"] == N_FACES and summary["target_faces"] == round(0.1 * N_FACES)
    ply = plyfile.PlyData.read(str(out))
    vertex, face = ply["vertex"], ply["face"]
    assert len(face) == summary["faces"] <= summary["target_faces"]
    assert len(vertex) == summary["vertices"]
    names = [p.name for p in vertex.properties]
    assert names[:4] == ["x", "y", "z", "quality"] and "red" in names
    quality = np.asarray(vertex["quality"])
    assert 0 <= quality.min() and quality.max() <= 1 and quality.std() > 0


def test_none_and_a_values_file(tmp_path, capsys):
    plain = tmp_path / "plain.ply"
    assert (
        cli(capsys, "simplify", BUNNY, "-o", plain, "--faces", "500", "--saliency", "none")[0] == 0
    )
    ply = plyfile.PlyData.read(str(plain))
    assert [p.name for p in ply["vertex"].properties] == ["x", "y", "z"]
    assert len(ply["face"]) <= 500

    values = tmp_path / "height.npy"
    from shapemetric import load_shape

    height = load_shape(BUNNY).vertices[:, 1]
    np.save(values, (height - height.min()).astype(np.float32))
    out = tmp_path / "by_height.ply"
    code, stdout, err = cli(
        capsys, "simplify", BUNNY, "-o", out, "--faces", "500", "--saliency", values, "--json"
    )
    assert code == 0, err
    assert json.loads(stdout)["saliency"] == str(values)
    quality = np.asarray(plyfile.PlyData.read(str(out))["vertex"]["quality"])
    assert quality.min() >= 0 and quality.max() <= height.max() - height.min() + 1e-6


@pytest.mark.parametrize(
    ("arguments", "needles"),
    [
        (["--faces", "100000"], ["--faces 100000", f"{N_FACES} faces"]),
        (["--faces", "3674"], ["--faces 3674", "below 3674"]),
        (["--faces", "3"], ["--faces", "'3'"]),
        (["--faces", "0"], ["--faces", "share in (0, 1)"]),
        (["--faces", "12.5"], ["--faces", "'12.5'"]),
        (["--faces", "0.1", "--saliency", "bogus"], ["--saliency bogus", "none"]),
        (["--faces", "0.1", "--saliency", "none", "--model", "x"], ["--model", "learned"]),
    ],
)
def test_bad_options_are_one_line_exit_2_and_nothing_written(tmp_path, capsys, arguments, needles):
    out = tmp_path / "out.ply"
    code, stdout, err = cli(capsys, "simplify", BUNNY, "-o", out, *arguments)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], err
    assert "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_bad_inputs_are_one_line_exit_2_and_nothing_written(tmp_path, capsys):
    points = tmp_path / "points.npy"
    np.save(points, np.random.default_rng(0).normal(size=(100, 3)))
    short = tmp_path / "short.npy"
    np.save(short, np.ones(10))
    negative = tmp_path / "negative.npy"
    np.save(negative, -np.ones(N_VERTICES))
    cases = [
        ([points, "--saliency", "none"], "point cloud"),
        ([BUNNY, "--saliency", short], f"10 values but the mesh has {N_VERTICES} vertices"),
        ([BUNNY, "--saliency", negative], ">= 0"),
        ([BUNNY, "--saliency", tmp_path / "missing.npy"], "no such file"),
    ]
    for (mesh, *rest), needle in cases:
        out = tmp_path / "out.ply"
        code, _, err = cli(capsys, "simplify", mesh, "-o", out, "--faces", "0.2", *rest)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and needle in lines[0], err
        assert not out.exists()


def test_the_same_input_gives_the_same_bytes(tmp_path, capsys):
    for name in ("a.ply", "b.ply"):
        code = cli(capsys, "simplify", BUNNY, "-o", tmp_path / name, "--faces", "800", "--quiet")[0]
        assert code == 0
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()


def _rows(path):
    with open(path, newline="") as handle:
        return {row["input"]: row for row in csv.DictReader(handle)}


def test_a_folder_with_a_broken_mesh_and_a_rerun(tmp_path):
    folder = tmp_path / "scans"
    (folder / "sub").mkdir(parents=True)
    shutil.copy(BUNNY, folder / "bunny.ply")
    shutil.copy(BUNNY, folder / "sub" / "again.ply")
    (folder / "junk.obj").write_text("hello, not a mesh\n")
    out = tmp_path / "out"
    first = run(
        "simplify", folder, "-o", out, "--faces", "0.2", "--saliency", "mc", "--workers", "1",
        "--json",
    )  # fmt: skip
    assert first.returncode == 2, first.stderr
    summary = json.loads(first.stdout)
    assert (summary["done"], summary["failed"]) == (2, 1)
    assert "failed: junk.obj" in first.stderr and "Traceback" not in first.stderr
    rows = _rows(out / "results.csv")
    assert rows["bunny.ply"]["status"] == "done"
    assert int(rows["bunny.ply"]["faces"]) <= round(0.2 * N_FACES)
    assert (out / "bunny.ply").read_bytes() == (out / "sub" / "again.ply").read_bytes()
    stamp = (out / "bunny.ply").stat().st_mtime_ns
    again = run(
        "simplify", folder, "-o", out, "--faces", "0.2", "--saliency", "mc", "--workers", "1",
        "--json",
    )  # fmt: skip
    assert json.loads(again.stdout)["skipped"] == 2
    assert (out / "bunny.ply").stat().st_mtime_ns == stamp
    values = run("simplify", folder, "-o", tmp_path / "o2", "--faces", "0.2", "--saliency", "v.npy")
    assert values.returncode == 2 and "many inputs" in values.stderr
    assert not (tmp_path / "o2").exists()


def test_a_dask_cluster_gives_the_local_results(tmp_path):
    distributed = pytest.importorskip("distributed")
    from shapemetric.batch import Task, run_batch
    from shapemetric.cli.simplify import simplify_job

    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(BUNNY, folder / "a.ply")
    (folder / "broken.ply").write_text("ply\nnot really\n")
    settings = {
        "saliency": "mc",
        "faces": 0.2,
        "seed": 0,
        "model": None,
        "up": None,
        "colour_scale": "robust",
    }

    def tasks(out):
        return [
            Task(name, (str(folder / name),), {"ply": str(out / name)}, settings)
            for name in ("a.ply", "broken.ply")
        ]

    local = run_batch(tasks(tmp_path / "local"), simplify_job, tmp_path / "local")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = run_batch(
            tasks(tmp_path / "dask"),
            simplify_job,
            tmp_path / "dask",
            scheduler=cluster.scheduler_address,
            send_bytes=True,
        )
    assert [r["status"] for r in remote.rows] == ["done", "failed"]
    assert [r["status"] for r in local.rows] == ["done", "failed"]
    assert (tmp_path / "local" / "a.ply").read_bytes() == (tmp_path / "dask" / "a.ply").read_bytes()


def test_parsing_the_options_imports_none_of_the_heavy_modules():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from shapemetric.cli import build_parser\n"
        "parser = build_parser(['simplify'])\n"
        "parser.parse_args(['simplify', 'm.ply', '-o', 'o.ply', '--faces', '9'])\n"
        "heavy = [m for m in ('numba', 'torch', 'scipy.sparse', 'shapemetric.saliency.simplify',"
        " 'shapemetric.saliency.sparse_metric') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "", f"simplify's options import {done.stdout.strip()}"
