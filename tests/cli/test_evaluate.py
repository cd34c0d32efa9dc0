"""``shapemetric evaluate`` and ``shapemetric features`` as a user runs them."""

import json
import shutil

import numpy as np
import pytest

from tests.cli.test_saliency import run
from tests.shapes import make_bumpy_sphere


@pytest.fixture(scope="module")
def gaze_folder(tmp_path_factory):
    """A two-shape data set in the VR gaze format: gaze = the bumps."""
    folder = tmp_path_factory.mktemp("gaze")
    vertices, faces, height = make_bumpy_sphere(3)
    for name, with_mesh in (("bumps", True), ("cloud", False)):
        np.savez(
            folder / f"gaze_train_{name}.npz",
            xyz=vertices.astype(np.float32),
            normal=vertices.astype(np.float32),
            fixation_time=height.astype(np.float32),
            salient_binary=(height > 0.1).astype(np.uint8),
        )
        if with_mesh:
            order = np.random.default_rng(0).permutation(len(vertices))  # as in the real set
            inverse = np.argsort(order)
            np.savez(
                folder / f"mesh_{name}.npz",
                vertices=vertices[order].astype(np.float32),
                faces=inverse[faces].astype(np.int32),
            )
    return folder


def test_evaluate_saliency_writes_results_report_and_plots(gaze_folder, tmp_path):
    out = tmp_path / "eval"
    result = run(
        "evaluate",
        "saliency",
        "--dataset",
        "vr-gaze",
        gaze_folder,
        "--methods",
        "mc,ms",
        "--out",
        out,
        "--quiet",
    )
    assert result.returncode == 0, result.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["dataset"] == "vr-gaze"
    assert {"mc", "ms", "height", "uniform-random"} <= set(results["methods"])
    mc = results["methods"]["mc"]
    assert set(mc["per_shape"]) == {"bumps", "cloud"}
    assert mc["per_shape"]["bumps"]["mode"] == "mesh"
    assert mc["per_shape"]["cloud"]["mode"] == "points"
    for key in ("auc", "lcc", "nss"):
        assert key in mc["mean"] and key in mc["per_shape"]["bumps"]
    # curvature finds the bumps people "looked" at; a random map does not
    assert mc["mean"]["auc"] > 0.9 and mc["mean"]["lcc"] > 0.3
    assert results["methods"]["uniform-random"]["mean"]["lcc"] < 0.2
    report = (out / "report.md").read_text()
    assert "| mc |" in report and "auc_vs_blur.png" in report
    for plot in ("auc_vs_blur.png", "lorenz.png"):
        assert (out / plot).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "args, message",
    [
        (["--dataset", "nope", "{data}", "--out", "{out}"], "unknown dataset"),
        (
            ["--dataset", "vr-gaze", "{data}", "--methods", "ours,zzz", "--out", "{out}"],
            "unknown method",
        ),
        (["--dataset", "vr-gaze", "{missing}", "--out", "{out}"], "missing"),
    ],
)
def test_evaluate_bad_input(gaze_folder, tmp_path, args, message):
    values = {"data": gaze_folder, "out": tmp_path / "o", "missing": tmp_path / "missing"}
    result = run("evaluate", "saliency", *[a.format(**values) for a in args])
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert message in result.stderr.lower() or "no such" in result.stderr.lower()
    assert not (tmp_path / "o").exists()


def _write_off(path, vertices, faces):
    lines = ["OFF", f"{len(vertices)} {len(faces)} 0"]
    lines += [" ".join(f"{c:.9f}" for c in p) for p in vertices]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def test_evaluate_robustness(tmp_path):
    vertices, faces, _ = make_bumpy_sphere(3)
    mesh = tmp_path / "bumps.off"
    _write_off(mesh, vertices, faces)
    out = tmp_path / "robust"
    result = run("evaluate", "robustness", mesh, "--methods", "mc", "--out", out, "--quiet")
    assert result.returncode == 0, result.stderr
    results = json.loads((out / "robustness.json").read_text())
    row = results["meshes"]["bumps"]["mc"]
    assert set(row) == set(results["corruptions"]) == set(results["mean"]["mc"])
    assert row["rotation"] > 0.99  # mean curvature is intrinsic
    assert row["noise 0.02"] < row["noise 0.005"]  # more noise, less agreement
    assert row["simplified 5k"] is None  # the mesh has fewer vertices: not applied
    assert 0.3 < row["simplified 25%"] <= 1.0 and 0.3 < row["holes"] <= 1.0
    assert "n/a" in (out / "robustness.md").read_text()
    assert "| mc |" in (out / "robustness.md").read_text()


def test_robustness_refuses_meshes_with_the_same_name(tmp_path):
    vertices, faces, _ = make_bumpy_sphere(2)
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        _write_off(tmp_path / folder / "m.off", vertices, faces)
    result = run(
        "evaluate",
        "robustness",
        tmp_path / "a" / "m.off",
        tmp_path / "b" / "m.off",
        "--methods",
        "mc",
        "--out",
        tmp_path / "o",
    )
    assert result.returncode == 2 and "share a file name" in result.stderr


def test_features_command(tmp_path):
    vertices, faces, height = make_bumpy_sphere(3)
    mesh = tmp_path / "bumps.off"
    _write_off(mesh, vertices, faces)
    values = tmp_path / "height.npy"
    np.save(values, height)
    out = tmp_path / "points.json"
    result = run("features", mesh, "-o", out, "--from-values", values, "--quiet")
    assert result.returncode == 0, result.stderr
    document = json.loads(out.read_text())
    assert document["n_points"] == len(document["points"]) >= 3
    for point in document["points"]:
        assert height[point["vertex"]] == pytest.approx(point["saliency"])
        np.testing.assert_allclose(point["position"], vertices[point["vertex"]], atol=1e-6)
    computed = run("features", mesh, "-o", tmp_path / "mc.json", "--method", "mc", "--quiet")
    assert computed.returncode == 0, computed.stderr


def test_features_rejects_a_values_file_of_the_wrong_length(tmp_path):
    vertices, faces, height = make_bumpy_sphere(2)
    mesh = tmp_path / "bumps.off"
    _write_off(mesh, vertices, faces)
    values = tmp_path / "short.npy"
    np.save(values, height[:-3])
    out = tmp_path / "points.json"
    result = run("features", mesh, "-o", out, "--from-values", values)
    assert result.returncode == 2
    assert "values but the mesh has" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_saliency_method_switch(tmp_path):
    vertices, faces, height = make_bumpy_sphere(3)
    mesh = tmp_path / "bumps.off"
    _write_off(mesh, vertices, faces)
    result = run("saliency", mesh, "--method", "ms", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["method"] == "ms" and summary["n_vertices"] == len(vertices)
    bad = run("saliency", mesh, "--method", "nope", "--json")
    assert bad.returncode == 2 and "invalid choice" in bad.stderr


def test_height_reference_uses_the_data_sets_up_axis(tmp_path):
    from shapemetric.datasets.vr_gaze import GazeShape
    from shapemetric.evaluate.saliency_benchmark import evaluate_dataset

    # a cloud longest along y, so the normalising frame's first axis is y and its second is
    # x: the salient points at the top (largest y) must be found along the data's own y
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, size=(3000, 3)) * np.array([1.0, 3.0, 0.5])
    salient = points[:, 1] > 2.4
    fields = GazeShape.__dataclass_fields__
    values = {
        "name": "slab",
        "split": "test",
        "points": points,
        "normals": points,
        "fixation_time": salient.astype(float),
        "salient": salient,
        "faces": None,
    }
    shape = GazeShape(
        **{k: v for k, v in values.items() if k in fields},
        **{k: 0 for k in fields if k not in values},
    )
    results = evaluate_dataset([shape], ["mc"], "test")
    assert results["methods"]["height"]["mean"]["auc"] > 0.95
    assert results["human"]["mean"]["top_height"] > 0.85


def _evaluate(folder, out, *extra):
    result = run(
        "evaluate", "saliency", "--dataset", "vr-gaze", folder, "--methods", "mc,ms",
        "--out", out, "--quiet", "--json", *extra,
    )  # fmt: skip
    return result, (json.loads(result.stdout)["results"] if result.stdout.strip() else None)


def _scores(results):
    return {m: v["per_shape"] for m, v in results["methods"].items()}


def test_a_rerun_reuses_every_score_and_gives_the_same_results(gaze_folder, tmp_path):
    out = tmp_path / "eval"
    first, results = _evaluate(gaze_folder, out)
    assert first.returncode == 0, first.stderr
    assert results["reused"] == 0
    again, rerun = _evaluate(gaze_folder, out)
    assert again.returncode == 0, again.stderr
    assert rerun["reused"] == 2 * 4  # two shapes, two methods and two references
    assert _scores(rerun) == _scores(results)
    forced, fresh = _evaluate(gaze_folder, out, "--force")
    assert forced.returncode == 0 and fresh["reused"] == 0
    assert _scores(fresh) == _scores(results)


def test_a_changed_setting_or_shape_is_scored_again(gaze_folder, tmp_path):
    copy = tmp_path / "gaze"
    shutil.copytree(gaze_folder, copy)
    out = tmp_path / "eval"
    _evaluate(copy, out)
    _, reseeded = _evaluate(copy, out, "--seed", "1")
    assert reseeded["reused"] == 0
    data = dict(np.load(copy / "gaze_train_cloud.npz"))
    data["fixation_time"] = data["fixation_time"][::-1].copy()
    np.savez(copy / "gaze_train_cloud.npz", **data)
    _, changed = _evaluate(copy, out, "--seed", "1")
    assert changed["reused"] == 4  # the unchanged shape only


def test_a_broken_shape_is_listed_and_the_others_are_scored(gaze_folder, tmp_path):
    copy = tmp_path / "gaze"
    shutil.copytree(gaze_folder, copy)
    vertices, faces, height = make_bumpy_sphere(2)
    vertices[0] = np.nan
    np.savez(
        copy / "gaze_train_broken.npz",
        xyz=vertices.astype(np.float32),
        normal=vertices.astype(np.float32),
        fixation_time=height.astype(np.float32),
        salient_binary=(height > 0.1).astype(np.uint8),
    )
    out = tmp_path / "eval"
    result, _ = _evaluate(copy, out)
    assert result.returncode == 2
    assert "failed: broken:" in result.stderr and "Traceback" not in result.stderr
    written = json.loads((out / "results.json").read_text())
    assert set(written["failed"]) == {"broken"}
    assert set(written["methods"]["mc"]["per_shape"]) == {"bumps", "cloud"}
    assert "broken" in (out / "report.md").read_text()


def test_an_interrupt_keeps_the_shapes_scored(gaze_folder, tmp_path, monkeypatch):
    from shapemetric.batch.record import KeyedJournal
    from shapemetric.evaluate import saliency_benchmark as bench
    from shapemetric.evaluate.saliency_benchmark import DATASETS, evaluate_dataset

    shapes = DATASETS["vr-gaze"](gaze_folder)
    whole = evaluate_dataset(shapes, ["mc"], "vr-gaze")
    real = bench.saliency_map
    seen = []

    def stop_at_the_second_shape(shape, *args, **kwargs):
        seen.append(shape)
        if len(seen) > 1:
            raise KeyboardInterrupt
        return real(shape, *args, **kwargs)

    monkeypatch.setattr(bench, "saliency_map", stop_at_the_second_shape)
    journal = KeyedJournal(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        evaluate_dataset(shapes, ["mc"], "vr-gaze", journal=journal)
    journal.close()
    monkeypatch.setattr(bench, "saliency_map", real)
    journal = KeyedJournal(tmp_path)
    resumed = evaluate_dataset(shapes, ["mc"], "vr-gaze", journal=journal)
    journal.close()
    assert resumed["reused"] == 3  # the first shape's map and its two references
    assert _scores(resumed) == _scores(whole)
