"""``shapemetric learn train`` and the commands that use its model, as a user runs them."""

import json

import numpy as np
import pytest
import trimesh

from shapemetric.cli import main
from tests.shapes import make_bumpy_sphere, random_rotation

pytest.importorskip("torch")

SMOKE = ["--steps", "4", "--points", "40", "--pool", "120", "--hidden", "8", "--quiet"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Five gaze shapes (bumpy spheres, gaze on the bumps) and a three-shape FAUST layout."""
    root = tmp_path_factory.mktemp("learn")
    gaze = root / "gaze"
    gaze.mkdir()
    vertices, faces, height = make_bumpy_sphere(3)
    for k in range(5):
        moved = vertices @ random_rotation(k).T * (1.0 + 0.1 * k)
        np.savez(
            gaze / f"gaze_train_s{k}.npz",
            xyz=moved.astype(np.float32),
            normal=moved.astype(np.float32),
            fixation_time=height.astype(np.float32),
            salient_binary=(height > 0.1).astype(np.uint8),
        )
        if k % 2 == 0:
            np.savez(
                gaze / f"mesh_s{k}.npz",
                vertices=moved.astype(np.float32),
                faces=faces.astype(np.int32),
            )
    faust = root / "FAUST"
    (faust / "vtx_5k" / "corres").mkdir(parents=True)
    rng = np.random.default_rng(0)
    for k in range(3):
        noisy = vertices + 0.01 * rng.normal(size=vertices.shape)
        trimesh.Trimesh(noisy, faces, process=False).export(faust / "vtx_5k" / f"tr_reg_00{k}.off")
        np.savetxt(
            faust / "vtx_5k" / "corres" / f"tr_reg_00{k}.vts",
            np.arange(len(vertices)) + 1,
            fmt="%d",
        )
    (faust / "test_pairs.txt").write_text("tr_reg_000 tr_reg_001\n")
    mesh = root / "bumps.ply"
    trimesh.Trimesh(vertices, faces, process=False).export(mesh)
    model = root / "model"
    code = main(
        [
            "learn",
            "train",
            "--dataset",
            "vr-gaze",
            str(gaze),
            "--dataset",
            "faust",
            str(faust),
            "--out",
            str(model),
            "--cache",
            str(root / "cache"),
            *SMOKE,
        ]
    )
    assert code == 0
    return {
        "root": root,
        "gaze": gaze,
        "faust": faust,
        "mesh": mesh,
        "model": model,
        "vertices": vertices,
        "faces": faces,
    }


def test_train_writes_a_versioned_model_with_provenance(data):
    config = json.loads((data["model"] / "config.json").read_text())
    assert config["format"] == "shapemetric-learned-metric" and config["version"] == 1
    assert config["data"]["saliency"]["validation"] == ["s2"]
    assert "s2" not in config["data"]["saliency"]["train"]
    assert config["data"]["matching"]["train"] == ["tr_reg_000", "tr_reg_001", "tr_reg_002"]
    rows = (data["model"] / "losses.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("step,loss,fitting")
    assert list((data["root"] / "cache").glob("pools_*.npz"))


def test_train_records_what_reruns_it(data):
    config = json.loads((data["model"] / "config.json").read_text())
    record = config["reproduce"]
    assert record["commands"] == [
        f"shapemetric learn train --dataset vr-gaze {data['gaze']} --dataset faust "
        f"{data['faust']} --out {data['model']} --cache {data['root'] / 'cache'} " + " ".join(SMOKE)
    ]
    assert record["seed"] == 0 and record["threads"] == 2 and record["pool_blas_threads"] == 1
    files = config["data"]["inputs"]["files"]
    assert sorted(files) == sorted(
        [f"vr-gaze/gaze_train_s{k}.npz" for k in range(5)]
        + [f"vr-gaze/mesh_s{k}.npz" for k in (0, 2, 4)]
        + [f"faust/vtx_5k/tr_reg_00{k}.off" for k in range(3)]
        + [f"faust/vtx_5k/corres/tr_reg_00{k}.vts" for k in range(3)]
    )
    assert len(config["data"]["inputs"]["sha256"]) == 64


def test_resume_continues_and_a_second_run_from_the_cache_is_identical(data, tmp_path):
    args = [
        "learn",
        "train",
        "--dataset",
        "vr-gaze",
        str(data["gaze"]),
        "--dataset",
        "faust",
        str(data["faust"]),
        "--cache",
        str(data["root"] / "cache"),
    ]
    assert main([*args, "--out", str(tmp_path / "m"), *SMOKE]) == 0
    a = (tmp_path / "m" / "model.pt").read_bytes()
    b = (data["model"] / "model.pt").read_bytes()
    assert a == b  # same seed, same data (from the cache): same weights
    longer = [*SMOKE]
    longer[1] = "6"
    assert main([*args, "--out", str(tmp_path / "m"), "--resume", *longer]) == 0
    assert len((tmp_path / "m" / "losses.csv").read_text().splitlines()) == 7
    commands = json.loads((tmp_path / "m" / "config.json").read_text())["reproduce"]["commands"]
    assert len(commands) == 2 and "--resume" in commands[1].split()


def test_mean_metric_scale_is_recorded_with_its_threshold_pace(data, tmp_path):
    from shapemetric.learned.recipe import MEAN_SCALE_THRESHOLD_PACE
    from shapemetric.learned.store import load_model

    out = tmp_path / "mean"
    args = ["learn", "train", "--dataset", "vr-gaze", str(data["gaze"]), "--out", str(out)]
    args += ["--beta", "0", "--gamma", "0", "--metric-scale", "mean", *SMOKE]
    assert main(args) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["network"]["scale"] == "mean"
    training = config["training"]
    assert training["threshold_learning_rate"] == pytest.approx(
        MEAN_SCALE_THRESHOLD_PACE * training["learning_rate"]
    )
    assert load_model(out).net.scale == "mean"
    default = json.loads((data["model"] / "config.json").read_text())
    assert default["network"]["scale"] == "largest"
    assert default["training"]["threshold_learning_rate"] == default["training"]["learning_rate"]


def test_saliency_with_the_learned_model(data, tmp_path, capsys):
    out = tmp_path / "s.ply"
    code = main(
        [
            "saliency",
            str(data["mesh"]),
            "--method",
            "learned",
            "--model",
            str(data["model"]),
            "--samples",
            "300",
            "-o",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["method"] == "learned" and summary["n_samples"] == 300
    assert out.exists()


def test_evaluate_saliency_learned_on_the_validation_split(data, tmp_path):
    out = tmp_path / "eval"
    code = main(
        [
            "evaluate",
            "saliency",
            "--dataset",
            "vr-gaze",
            str(data["gaze"]),
            "--methods",
            "learned",
            "--model",
            str(data["model"]),
            "--split",
            "validation",
            "--samples",
            "200",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    results = json.loads((out / "results.json").read_text())
    assert results["split"] == "validation"
    assert list(results["methods"]["learned"]["per_shape"]) == ["s2"]


@pytest.mark.parametrize("alone", [False, True])
def test_match_with_the_learned_model_maps_a_shape_to_itself(data, tmp_path, alone):
    vertices, faces = data["vertices"], data["faces"]
    perm = np.random.default_rng(5).permutation(len(vertices))
    trimesh.Trimesh(vertices[perm], np.argsort(perm)[faces], process=False).export(
        tmp_path / "b.ply"
    )
    code = main(
        [
            "match",
            str(data["mesh"]),
            str(tmp_path / "b.ply"),
            "--model",
            str(data["model"]),
            "-o",
            str(tmp_path / "map.txt"),
            "--render",
            str(tmp_path / "map.png"),
            *(["--learned-only"] if alone else []),
        ]
    )
    assert code == 0
    correspondence = np.loadtxt(tmp_path / "map.txt", dtype=int)
    assert (correspondence == perm).mean() > 0.99
    assert (tmp_path / "map.png").stat().st_size > 1000


def test_evaluate_matching_learned_against_spectral(data, tmp_path):
    out = tmp_path / "m"
    code = main(
        [
            "evaluate",
            "matching",
            "--dataset",
            "faust",
            str(data["faust"]),
            "--model",
            str(data["model"]),
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    results = json.loads((out / "matching.json").read_text())["methods"]
    from shapemetric.learned.embedding import ALONE_THETA, LEARNED_THETA

    assert list(results) == [  # each use of the learned embeddings at its own default theta
        "spectral, m = 120",
        f"learned alone, theta = {ALONE_THETA:g}",
        f"spectral + learned, theta = {LEARNED_THETA:g}, weight = 1",
    ]
    for run in results.values():
        assert run["summary"]["mean_error"] < 0.05  # noisy copies with one connectivity


@pytest.mark.parametrize(
    "args, message",
    [
        (["saliency", "{mesh}", "--model", "{model}", "--json"], "used by method 'learned'"),
        (
            ["saliency", "{mesh}", "--method", "learned", "--model", "{root}", "--json"],
            "not a learned-metric model",
        ),
        (
            ["learn", "train", "--dataset", "vr-gaze", "{root}/nope", "--out", "{root}/x"],
            "no such folder",
        ),
        (["learn", "train", "--dataset", "vr-gaze", "{gaze}", "--out", "{model}"], "not empty"),
        (
            ["learn", "train", "--dataset", "vr-gaze", "{gaze}", "--out", "{root}/y"],
            "needs --dataset faust",
        ),
        (
            [
                "match",
                "{mesh}",
                "{mesh}",
                "--model",
                "{model}",
                "--theta",
                "2",
                "-o",
                "{root}/m.txt",
            ],
            "--theta",
        ),
        (
            [
                "match",
                "{mesh}",
                "{mesh}",
                "--model",
                "{model}",
                "--weight",
                "-1",
                "-o",
                "{root}/m.txt",
            ],
            "--weight",
        ),
        (["match", "{mesh}", "{mesh}", "--learned-only", "-o", "{root}/m.txt"], "needs --model"),
        (
            [
                "learn",
                "train",
                "--dataset",
                "vr-gaze",
                "{gaze}",
                "--beta",
                "0",
                "--gamma",
                "0",
                "--threshold-learning-rate",
                "0",
                "--out",
                "{root}/y",
            ],
            "--threshold-learning-rate",
        ),
        (
            ["learn", "train", "--dataset", "vr-gaze", "{gaze}", "--delta", "-1"]
            + ["--out", "{root}/y"],
            "--delta should be >= 0",
        ),
        (
            ["learn", "train", "--dataset", "vr-gaze", "{gaze}", "--beta", "0", "--gamma", "0"]
            + ["--delta", "1", "--out", "{root}/y"],
            "needs --dataset faust",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(data, capsys, args, message):
    filled = [
        a.format(**{k: str(v) for k, v in data.items() if k in ("mesh", "model", "root", "gaze")})
        for a in args
    ]
    code = main(filled)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (data["root"] / "x").exists() and not (data["root"] / "y").exists()
    assert not (data["root"] / "m.txt").exists()


def test_a_model_of_another_version_is_refused(data, tmp_path, capsys):
    import shutil

    copy = tmp_path / "old"
    shutil.copytree(data["model"], copy)
    config = json.loads((copy / "config.json").read_text())
    config["version"] = 0
    (copy / "config.json").write_text(json.dumps(config))
    code = main(
        ["saliency", str(data["mesh"]), "--method", "learned", "--model", str(copy), "--json"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "version 0" in err


def test_targets_are_the_stored_data_and_share_one_cache(data, tmp_path):
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned import recipe
    from shapemetric.learned.data import TARGETS, cached_pools, fixation_map, gaze_target
    from shapemetric.learned.features import FeatureSettings
    from shapemetric.mesh.validate import validate_shape

    assert recipe.TARGETS == TARGETS
    record = read_vr_gaze(data["gaze"])[0]
    ids = np.array([0, 5, 17, 40])
    assert np.array_equal(gaze_target(record, ids, "fixation"), record.fixation_time[ids])
    assert np.array_equal(gaze_target(record, ids, "salient"), record.salient[ids].astype(float))
    shape = validate_shape(record.points, record.faces)
    smoothed = fixation_map(shape, record.fixation_time.astype(float), ids)
    assert np.allclose(gaze_target(record, ids, "smoothed"), smoothed)
    with pytest.raises(Exception, match="unknown target"):
        gaze_target(record, ids, "loudness")

    settings = FeatureSettings(grid=32)
    cache = tmp_path / "cache"
    by_target = {
        t: cached_pools("vr-gaze", data["gaze"], settings, 50, 0, cache=cache, target=t)
        for t in TARGETS
    }
    assert len(list(cache.glob("pools_*.npz"))) == 1  # inputs cached once for every target
    records = {r.name: r for r in read_vr_gaze(data["gaze"])}
    for t, pools in by_target.items():
        for p, same in zip(pools, by_target["fixation"], strict=True):
            assert np.array_equal(p.raw, same.raw) and np.array_equal(p.vertices, same.vertices)
            assert np.allclose(p.target, gaze_target(records[p.name], p.vertices, t))
    uncached = cached_pools("vr-gaze", data["gaze"], settings, 50, 0, target="salient")
    assert all(
        np.array_equal(a.target, b.target) and np.array_equal(a.raw, b.raw)
        for a, b in zip(uncached, by_target["salient"], strict=True)
    )


def test_a_held_out_fold_is_neither_trained_on_nor_measured(data, tmp_path):
    from shapemetric.learned.recipe import Recipe
    from shapemetric.learned.training import train_model

    recipe = Recipe(steps=2, points=40, pool=120, hidden=8, beta=0.0, gamma=0.0)
    out = tmp_path / "fold"
    train_model(out, data["gaze"], None, recipe, held_out=["s1", "s3"], threads=1)
    saliency = json.loads((out / "config.json").read_text())["data"]["saliency"]
    assert saliency["train"] == ["s0", "s2", "s4"]
    assert saliency["validation"] == [] and saliency["held_out"] == ["s1", "s3"]
    fixed = json.loads((data["model"] / "config.json").read_text())["data"]["saliency"]
    assert "held_out" not in fixed and fixed["validation"]  # the fixed split as before


def test_fine_tuning_with_the_matching_term_starts_from_the_given_model(data, tmp_path):
    import csv

    import torch

    from shapemetric.errors import InvalidInputError
    from shapemetric.learned.recipe import Recipe
    from shapemetric.learned.store import load_model
    from shapemetric.learned.training import train_model

    recipe = Recipe(steps=1, points=40, pool=120, hidden=8, delta=1.0, learning_rate=1e-12)
    tuned = train_model(
        tmp_path / "tuned",
        data["gaze"],
        data["faust"],
        recipe,
        cache=data["root"] / "cache",
        threads=1,
        initial=data["model"],
    )
    start = load_model(data["model"]).net.state_dict()
    for name, value in tuned.net.state_dict().items():  # one step at a rate of 1e-12
        assert torch.allclose(value, start[name], atol=1e-6), name
    config = json.loads((tmp_path / "tuned" / "config.json").read_text())
    assert config["training"]["delta"] == 1.0
    assert config["data"]["initial"] == str(data["model"].resolve())
    with open(tmp_path / "tuned" / "losses.csv") as handle:
        (row,) = list(csv.DictReader(handle))
    assert float(row["matching"]) > 0
    with pytest.raises(InvalidInputError, match="not the recipe's"):
        train_model(
            tmp_path / "other",
            data["gaze"],
            data["faust"],
            recipe.with_(hidden=6),
            cache=data["root"] / "cache",
            initial=data["model"],
        )
