"""The bundled models: checksums against their cards, one recorded number of each card
reproduced from the shared data, and the command line's defaults."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from shapemetric import models
from shapemetric.cli import main
from shapemetric.errors import InvalidInputError

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
#: what the bundled models may take together (bytes)
BUDGET = 30_000_000


def test_there_are_bundled_models_with_complete_cards():
    cards = models.cards()
    assert "face-prior-300w" in {c.name for c in cards}
    for card in cards:
        for field in ("job", "summary", "data", "licence", "commands", "scores", "files"):
            assert card.fields[field], (card.name, field)
        assert (card.folder / models.README).is_file()
        for name, entry in card.fields["files"].items():
            assert (card.folder / name).stat().st_size == entry["bytes"]
            assert len(entry["sha256"]) == 64


def test_every_bundled_file_matches_its_checksum():
    for card in models.cards():
        folder = models.bundled(card.name)
        for name, entry in card.fields["files"].items():
            assert models.sha256(folder / name) == entry["sha256"]


def test_the_bundled_models_fit_the_budget():
    assert 0 < sum(c.size for c in models.cards()) <= BUDGET


def test_a_damaged_bundled_file_is_one_clear_error(tmp_path, monkeypatch):
    copy = tmp_path / "face-prior-300w"
    shutil.copytree(models.card("face-prior-300w").folder, copy)
    with open(copy / "prior.npz", "r+b") as handle:  # flip one byte
        handle.seek(100)
        byte = handle.read(1)
        handle.seek(100)
        handle.write(bytes([byte[0] ^ 0xFF]))
    monkeypatch.setattr(models, "FOLDER", tmp_path)
    models._verified.cache_clear()
    try:
        with pytest.raises(InvalidInputError, match="prior.npz does not match the checksum"):
            models.bundled("face-prior-300w")
        with pytest.raises(InvalidInputError, match="no bundled model 'nope'"):
            models.bundled("nope")
    finally:
        models._verified.cache_clear()


@pytest.mark.skipif(not (SHARED / "faces" / "300w_prior").is_dir(), reason="no shared 300-W data")
def test_the_face_prior_is_reproduced_by_the_command_in_its_card(tmp_path, monkeypatch):
    from shapemetric.face.prior import FacePrior

    card = models.card("face-prior-300w").fields
    command = card["commands"][0].replace("MODEL_DIR", str(tmp_path)).split()
    monkeypatch.chdir(Path(__file__).resolve().parents[2])  # the card's paths are the repo's
    assert main([*command[1:], "--quiet"]) == 0
    rebuilt = FacePrior.load(tmp_path / "prior.npz")
    bundled = FacePrior.load(models.bundled("face-prior-300w") / "prior.npz")
    expected = card["reproduce"]["value"]
    assert rebuilt.components.shape[0] == expected["components"] == bundled.components.shape[0]
    tolerance = card["reproduce"]["tolerance"]
    assert abs(rebuilt.explained_variance_ratio - expected["explained"]) <= tolerance
    assert np.allclose(rebuilt.mean, bundled.mean)


@pytest.mark.skipif(
    "learned-metric" not in {c.name for c in models.cards()}, reason="no bundled learned metric"
)
@pytest.mark.skipif(not (SHARED / "saliency" / "vr_gaze").is_dir(), reason="no shared gaze data")
def test_the_learned_metric_reproduces_its_recorded_auc():
    pytest.importorskip("torch")
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "models"))
    from build_models import learned_check_auc

    reproduce = models.card("learned-metric").fields["reproduce"]
    name, auc = learned_check_auc(models.bundled("learned-metric"), SHARED / "saliency" / "vr_gaze")
    assert name == reproduce["shape"]
    assert abs(auc - reproduce["value"]) <= reproduce["tolerance"]


def test_the_descriptor_network_reproduces_its_recorded_bunny_descriptors():
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "models"))
    from build_models import descriptor_check

    reproduce = models.card("matching-descriptors").fields["reproduce"]
    value = descriptor_check(models.bundled("matching-descriptors"))
    assert abs(value - reproduce["value"]) <= reproduce["tolerance"]


def test_models_lists_the_bundled_models(capsys):
    assert main(["models", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    names = {entry["name"]: entry for entry in listed}
    assert "face" in names["face-prior-300w"]["default_for"]
    assert names["face-prior-300w"]["licence"].startswith("research use only")
    assert main(["models"]) == 0
    assert "face-prior-300w" in capsys.readouterr().out


def test_an_exported_model_is_an_ordinary_model_folder(tmp_path, capsys):
    from shapemetric.face import load_prior

    out = tmp_path / "prior"
    assert main(["models", "export", "face-prior-300w", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["MODEL.md", "card.json", "prior.npz"]
    exported, default = load_prior(out), load_prior()
    assert np.array_equal(exported.components, default.components)
    assert main(["models", "export", "face-prior-300w", str(out)]) == 2  # not empty
    assert "not empty" in capsys.readouterr().err


def test_a_job_without_a_bundled_model_says_which_option_to_give(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(models, "DEFAULTS", {**models.DEFAULTS, "human": "not-bundled"})
    code = main(["human", "sample", "--n", "2", "-o", str(tmp_path / "s")])
    assert code == 2
    assert "no not-bundled model is bundled" in capsys.readouterr().err  # needs --model
    assert not (tmp_path / "s").exists()


def test_learned_saliency_without_a_bundled_model_needs_model(capsys, monkeypatch):
    monkeypatch.setattr(models, "DEFAULTS", {**models.DEFAULTS, "learned": "not-bundled"})
    code = main(["saliency", str(models.FOLDER.parent / "data" / "bunny.ply"), "--method",
                 "learned", "--json"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "needs --model" in err and len(err.strip().splitlines()) == 1


@pytest.mark.skipif(
    "learned-metric" not in {c.name for c in models.cards()}, reason="no bundled learned metric"
)
def test_learned_saliency_uses_the_bundled_model_when_none_is_given(tmp_path, capsys):
    pytest.importorskip("torch")
    bunny = models.FOLDER.parent / "data" / "bunny.ply"
    exported = tmp_path / "metric"
    assert main(["models", "export", "learned-metric", str(exported), "--quiet"]) == 0
    runs = {}
    for name, extra in (("bundled", []), ("exported", ["--model", str(exported)])):
        out = tmp_path / f"{name}.npy"
        args = ["saliency", str(bunny), "--method", "learned", "--values", str(out), "--quiet"]
        assert main([*args, *extra]) == 0
        runs[name] = np.load(out)
    assert np.array_equal(runs["bundled"], runs["exported"]) and runs["bundled"].std() > 0


@pytest.mark.skipif(
    "human-priors" not in {c.name for c in models.cards()}, reason="no bundled human priors"
)
def test_the_human_priors_reproduce_their_mean_height_and_sample_without_model(tmp_path):
    pytest.importorskip("torch")
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "models"))
    from build_models import human_mean_height

    reproduce = models.card("human-priors").fields["reproduce"]
    height = human_mean_height(models.bundled("human-priors"))
    assert abs(height - reproduce["value"]) <= reproduce["tolerance"]
    assert 1.4 < height < 2.0  # adults, in metres
    out = tmp_path / "samples"
    assert main(["human", "sample", "--n", "2", "-o", str(out), "--quiet"]) == 0
    assert len(list((out / "bodies").glob("*.ply"))) == 2 and (out / "poses.bvh").is_file()
