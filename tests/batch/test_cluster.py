"""The same saliency tasks through a Dask LocalCluster (two worker processes, one thread
each) give the local run's results, with workers reading the paths or bytes sent along."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from shapemetric.batch import Task, run_batch
from shapemetric.batch.record import read_results
from shapemetric.data import BUNNY

distributed = pytest.importorskip("distributed")

SETTINGS = {
    "method": "ours",
    "parameters": {"n_samples": 600, "grid": 48, "seed": 0},
    "model": None,
    "points": None,
    "colour_scale": "robust",
}


def _tasks(folder, out):
    return [
        Task(
            name,
            (str(folder / name),),
            {"ply": str(out / name), "values": str(out / name.replace(".ply", ".npy"))},
            SETTINGS,
        )
        for name in ("a.ply", "b.ply", "broken.ply")
    ]


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as local:
        yield local.scheduler_address


def test_a_local_cluster_gives_the_local_results(tmp_path, cluster):
    from shapemetric.cli.saliency import saliency_job

    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(BUNNY, folder / "a.ply")
    (folder / "b.ply").write_bytes(BUNNY.read_bytes())
    (folder / "broken.ply").write_text("ply\nnot really\n")
    local = run_batch(_tasks(folder, tmp_path / "local"), saliency_job, tmp_path / "local")
    remote = run_batch(
        _tasks(folder, tmp_path / "dask"), saliency_job, tmp_path / "dask", scheduler=cluster
    )
    sent = run_batch(
        _tasks(folder, tmp_path / "sent"),
        saliency_job,
        tmp_path / "sent",
        scheduler=cluster,
        send_bytes=True,
    )
    for other in (remote, sent):
        assert [r["status"] for r in other.rows] == ["done", "done", "failed"]
        assert [r["status"] for r in other.rows] == [r["status"] for r in local.rows]
        for name in ("a.npy", "b.npy"):
            a = np.load(tmp_path / "local" / name)
            b = np.load(other.results.parent / name)
            np.testing.assert_array_equal(a, b)
    table = read_results(tmp_path / "sent" / "results.csv")
    assert table[2]["error"] and "broken.ply" in table[2]["error"]
    assert [r["gini"] for r in table] == [r["gini"] for r in read_results(local.results)]
