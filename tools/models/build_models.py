"""Build the models bundled in ``src/shapemetric/models/`` from ``../shared/data``: ``make models``.

Each recipe below is the exact command line that makes the model (the command a user could run
with the same data), then the numbers its card records, measured here through the library. The
card (``card.json`` for programs, ``MODEL.md`` for people) states the data and its terms, the
commands, the headline scores and the command that measures them, and the size and SHA-256 of
every file; ``tests/models/test_bundled.py`` checks the checksums and reproduces one number of
each card.

    python tools/models/build_models.py                      # every model
    python tools/models/build_models.py face-prior-300w      # one
    python tools/models/build_models.py learned-metric --from MODEL_DIR   # card an existing run
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared" / "data"
MODELS = REPO / "src" / "shapemetric" / "models"
# the human pose prior's training rate and length, and the realism protocol of its card: the
# library's, named once there
from shapemetric.human.evaluation import REALISM_SET_SIZE as _REALISM_SET_SIZE  # noqa: E402
from shapemetric.human.evaluation import REALISM_SETS as _REALISM_SETS  # noqa: E402
from shapemetric.human.poses import TRAINING_FPS as _TRAINING_FPS  # noqa: E402
from shapemetric.human.training import TrainSettings as _TrainSettings  # noqa: E402

_TRAINING_STEPS = _TrainSettings.steps
#: the command line of the environment the make targets build
SHAPEMETRIC = Path(sys.executable).parent / "shapemetric"

GAZE = "../shared/data/saliency/vr_gaze"
FAUST = "../shared/data/correspondence/bcicp/Dataset/FAUST"
LANDMARKS = "../shared/data/faces/300w_prior"
POSES = "../shared/data/human/cmu_expmap/cmu_expmap_38clips.npz"
#: bodies drawn from the human prior for the card's mean height
HEIGHT_SAMPLES = 1000
#: held-out anny bodies (and as many sampled ones) of the human card's body precision/recall,
#: the report's held-out set (benchmarks/human_priors.py): seed 1
HELDOUT_BODIES, HELDOUT_SEED = 1000, 1
#: poses sampled for the human card's pose measures (as benchmarks/human_priors.py: seed 1)
POSE_SAMPLES = 10000
#: the gaze validation shape whose learned AUC the card records (the first by name)
CHECK_SHAPE_INDEX = 0

RECIPES = {
    "face-prior-300w": {
        "job": "face",
        "summary": "Face prior for beautification: PCA of the projection metrics of 1,207 faces "
        "with the adaptive mean-shift bandwidths (thesis ch. 5).",
        "data": "the 68-point iBUG 300-W annotations of the Helen training set (870 faces) and "
        "AFW (337 faces), landmarks only: no image is used or shipped",
        "licence": "research use only: the 300-W annotations' terms (the annotations dlib's "
        "68-point predictor was trained on, shipped under the same terms as "
        "face-recognition-models ships that predictor); not for commercial use",
        "commands": [f"shapemetric face build-prior --landmarks {LANDMARKS} -o {{out}}/prior.npz"],
        "files": ["prior.npz"],
        "score_command": ["make bench"],
        "score_notes": "the face timing page; the numbers below are read from the prior",
    },
    "learned-metric": {
        "job": "learned",
        "summary": "The learned unified metric (thesis ch. 4): saliency where people look, and "
        "embeddings for matching; the recommended recipe (learned.recipe.Recipe).",
        "caveats": "For matching, its embeddings do not earn their cost: beside the spectral ones "
        "they lower the mean geodesic error on FAUST pairs of held-out people by 4 % (0.0368 "
        "against 0.0384), and an untrained metric's do as well as they do on the pairs the "
        "settings were chosen on (0.0281 against 0.0282; docs/results/learned-metric.md). "
        "`shapemetric match` without `--model` is the recommended route",
        "data": "the training split of the VR gaze set (34 of 42 shapes: fixation times of 32 "
        "people) and FAUST's training people (70 shapes of people 0-6); validation and "
        "held-out shapes are never trained on",
        "licence": "research use only: the gaze data state no licence (local evaluation) and "
        "FAUST is for non-commercial research; the weights carry those terms",
        "commands": [
            f"shapemetric learn train --dataset vr-gaze {GAZE} --dataset faust {FAUST} "
            "--out {out}"
        ],
        "files": ["config.json", "model.pt", "losses.csv"],
        "score_command": [
            "shapemetric models export learned-metric DIR",
            "python tools/models/build_models.py learned-metric --from DIR",
        ],
        "score_notes": "on the validation gaze shapes",
    },
    "matching-descriptors": {
        "job": "matching",
        "summary": "Point descriptors for matching: a diffusion network on the wave kernel "
        "signature (matching.descriptor_net) that tells a body's front from its back; "
        "`shapemetric match` uses them beside the signature by default, and refines its "
        "final map beside them.",
        "caveats": "Learned on people only (eight of FAUST's ten); on other shapes the wave "
        "kernel signature beside them still drives the map's choice, the final refinement "
        "weighs them by how well the map already carries them, and `match --descriptors wks` "
        "leaves them out",
        "data": "FAUST's training shapes 0-79 (eight people in ten poses, the BCICP re-meshing "
        "to about 5,000 vertices each, with their ground-truth points and mirror points); the "
        "test shapes 80-99 are never read",
        "licence": "research use only: FAUST is for non-commercial research, and the weights "
        "carry its terms",
        "commands": [f"shapemetric learn descriptors --dataset faust {FAUST} --out {{out}}"],
        "files": ["network.npz", "training.json"],
        "score_command": ["make matching-report"],
        "score_notes": "FAUST_r's test protocol, all 380 pairs of shapes 80-99; the numbers "
        "below are read from the training record",
    },
    "human-priors": {
        "job": "human",
        "summary": "Human shape and pose priors (thesis ch. 6): auto-encoders with a GAN in "
        "each latent space, for realistic adult bodies (13,718 vertices, rest pose) and mocap "
        "poses (BVH on the CMU skeleton).",
        "caveats": "The pose prior under-covers how people move: against the held-out CMU "
        "clips its recall is 0.86 of real data's and its diversity (APD) 0.81, and a "
        "classifier tells its poses from held-out ones with accuracy 0.91 (real training "
        "poses: 0.88; docs/results/human-priors.md). Its poses carry no root rotation, as the "
        "thesis has them: posed bodies are tilted over their feet when they are written "
        "(human.balance). The bodies are anny's adults only",
        "data": "4,000 adult bodies sampled from the anny body model (seed 0) and the poses of "
        "the training clips (32 of 38; the 6 test/ clips are held out for the scores) of the "
        "CMU motion-capture exp-map set (CMU's clips as converted by Li et al. 2018, "
        f"{_TRAINING_FPS:g} frames a "
        "second, 8,453 poses; the pose prior keeps each Euler angle inside the range of these "
        "poses); the bundled checkpoint keeps the networks only (no optimiser state: it is not "
        "resumable)",
        "licence": "bodies: anny (Apache-2.0 code, CC0 assets); poses: the CMU Graphics Lab "
        "Motion Capture Database (mocap.cs.cmu.edu), free for research and commercial use; "
        "CMU asks that the database be credited and that the data not be resold as such",
        "commands": [
            "shapemetric human bodies --n 4000 --seed 0 -o {work}/bodies.npz",
            f"shapemetric human train --bodies {{work}}/bodies.npz --poses {POSES} "
            f"--fps {_TRAINING_FPS:g} --out {{out}} --steps {_TRAINING_STEPS}",
        ],
        "files": None,  # every file of the trained folder
        "score_command": ["python tools/models/build_models.py human-priors"],
        "score_notes": f"bodies: against {HELDOUT_BODIES:,} held-out anny bodies, seed "
        f"{HELDOUT_SEED}; poses: {POSE_SAMPLES:,} samples against the held-out test/ clips at 4 "
        f"fps, and the realism measures over {_REALISM_SETS} sets of {_REALISM_SET_SIZE} "
        "samples (C2ST on the first 5), as shapemetric human evaluate and make human-report "
        "measure them; mean ± sd over the sets",
    },
}


def _run(command: str, out: Path) -> None:
    line = command.format(out=out, work=out.parent)
    print(line, file=sys.stderr)
    words = shlex.split(line)
    subprocess.run([str(SHAPEMETRIC), *words[1:]], cwd=REPO, check=True)


def _face_numbers(folder: Path) -> tuple[dict, dict]:
    from shapemetric.face.prior import FacePrior

    prior = FacePrior.load(folder / "prior.npz")
    scores = {
        "faces": int(prior.coefficients.shape[0]),
        "components": int(prior.components.shape[0]),
        "explained variance": round(prior.explained_variance_ratio, 4),
    }
    reproduce = {
        "what": "components and explained variance of the prior rebuilt from the same data",
        "command": RECIPES["face-prior-300w"]["commands"][0],
        "value": {"components": scores["components"], "explained": prior.explained_variance_ratio},
        "tolerance": 1e-9,
    }
    return scores, reproduce


def learned_check_auc(folder: Path, gaze: Path) -> tuple[str, float]:
    """(shape name, AUC) of the model at ``folder`` on the first validation gaze shape."""
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import gaze_split
    from shapemetric.learned.store import load_model
    from shapemetric.measures.roc import roc_auc
    from shapemetric.mesh.validate import validate_shape
    from shapemetric.saliency.methods import saliency_map

    shapes = read_vr_gaze(gaze)
    name = gaze_split([s.name for s in shapes])[1][CHECK_SHAPE_INDEX]
    record = next(s for s in shapes if s.name == name)
    shape = validate_shape(record.points, record.faces)
    values = saliency_map(shape, "learned", model=load_model(folder)).values
    return name, float(roc_auc(values, record.salient))


def learned_validation_aucs(folder: Path, gaze: Path) -> dict[str, float]:
    """AUC of the model at ``folder`` on every validation gaze shape, by name."""
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import gaze_split
    from shapemetric.learned.store import load_model
    from shapemetric.measures.roc import roc_auc
    from shapemetric.mesh.validate import validate_shape
    from shapemetric.saliency.methods import saliency_map

    shapes = read_vr_gaze(gaze)
    names = gaze_split([s.name for s in shapes])[1]
    model = load_model(folder)
    out = {}
    for record in (s for s in shapes if s.name in names):
        shape = validate_shape(record.points, record.faces)
        values = saliency_map(shape, "learned", model=model).values
        out[record.name] = float(roc_auc(values, record.salient))
    return out


def _recipe_cross_validation() -> dict:
    """The recipe's cross-validated AUC (``make learned-cv``'s page), when it has been run:
    the estimate for new shapes of this data set, which no single split gives."""
    import json

    path = REPO / "docs" / "results" / "learned-cv.json"
    if not path.is_file():
        return {}
    report = json.loads(path.read_text())
    learned = report["rows"]["learned"]
    label = (
        f"cross-validated AUC of the recipe ({len(learned['per_fold'])} folds by shape, "
        f"{report['steps']} steps a fold): mean"
    )
    return {
        label: round(learned["mean"]["auc"], 4),
        "its spread over folds (sd)": round(learned["sd"]["auc"], 4),
    }


def _learned_numbers(folder: Path) -> tuple[dict, dict]:
    import csv

    name, auc = learned_check_auc(folder, REPO / GAZE)
    aucs = learned_validation_aucs(folder, REPO / GAZE)
    with open(folder / "losses.csv") as handle:
        rows = [r for r in csv.DictReader(handle) if r["validation_fitting"]]
    scores = {
        f"AUC on the validation gaze shape {name}": round(auc, 4),
        f"mean AUC over the {len(aucs)} validation gaze shapes": round(
            sum(aucs.values()) / len(aucs), 4
        ),
        "lowest validation AUC": round(min(aucs.values()), 4),
        "validation fitting loss at the last step": round(float(rows[-1]["validation_fitting"]), 4),
        **_recipe_cross_validation(),
    }
    reproduce = {
        "what": f"AUC against the salient points of the validation gaze shape {name}",
        "shape": name,
        "value": auc,
        "tolerance": 0.005,
    }
    return scores, reproduce


def human_mean_height(folder: Path) -> float:
    """Mean height (metres) of ``HEIGHT_SAMPLES`` bodies drawn with seed 0 from the prior."""
    from shapemetric.human.plausibility import body_height
    from shapemetric.human.prior import read_prior

    prior = read_prior(folder)[0]
    return float(body_height(prior.sample_bodies(HEIGHT_SAMPLES, seed=0)).mean())


def human_scores(folder: Path) -> dict:
    """The human card's headline measures of the priors in ``folder``, as the report takes
    them (`shapemetric.human.evaluation`): body precision/recall against held-out anny bodies,
    and the pose measures against the held-out CMU clips with their real reference values."""
    from shapemetric.human.bodies import sample_bodies
    from shapemetric.human.evaluation import evaluate_poses
    from shapemetric.human.measures import precision_recall
    from shapemetric.human.poses import SAMPLING_FPS, load_poses, split_poses
    from shapemetric.human.prior import read_prior

    prior = read_prior(folder)[0]
    heldout = sample_bodies(HELDOUT_BODIES, seed=HELDOUT_SEED, progress=False).vertices
    generated = prior.sample_bodies(HELDOUT_BODIES, seed=HELDOUT_SEED)
    flat = lambda v: v.reshape(len(v), -1)  # noqa: E731
    bodies = precision_recall(flat(heldout), flat(generated))
    poses = load_poses(REPO / POSES, fps=SAMPLING_FPS)
    train, test = split_poses(poses, "train"), split_poses(poses, "test")
    measured = evaluate_poses(prior, train, test, POSE_SAMPLES, seed=1, sets=_REALISM_SETS)
    real = measured["reference"]
    sets, real_sets = measured["realism"]["sets"], real["realism"]["sets"]
    c2st, real_c2st = measured["realism"]["c2st"], real["realism"]["c2st"]
    return {
        "body precision": round(bodies["precision"], 3),
        "body recall": round(bodies["recall"], 3),
        "pose precision (held-out clips; real training poses)": _pair(measured, real, "precision"),
        "pose recall (held-out clips; real training poses)": _pair(measured, real, "recall"),
        "pose precision against the training poses (real held-out poses)": _pair(
            measured, real, "train_precision"
        ),
        "pose recall against the training poses (real held-out poses)": _pair(
            measured, real, "train_recall"
        ),
        "pose APD of all samples, skeleton units (real held-out poses')": _pair(
            measured, real, "apd"
        ),
        "pose FID of all samples to the held-out clips (real training poses)": _pair(
            measured, real, "fid", 1
        ),
        "pose C2ST against the held-out clips, 0.5: indistinguishable (real training poses)": (
            f"{_ms(c2st['heldout'])} ({_ms(real_c2st['heldout'])})"
        ),
        "pose C2ST against the training poses (two sets of training poses)": (
            f"{_ms(c2st['train'])} ({_ms(real_c2st['train'])})"
        ),
        "pose FID of sets to the held-out clips (sets of real training poses)": (
            f"{_ms(sets['fid'], 1)} ({_ms(real_sets['fid'], 1)})"
        ),
        "pose APD of sets, skeleton units (sets of real training poses)": (
            f"{_ms(sets['apd'])} ({_ms(real_sets['apd'])})"
        ),
        "pose d_NN of sets to the held-out clips, skeleton units (sets of real training poses)": (
            f"{_ms(sets['dnn_heldout'])} ({_ms(real_sets['dnn_heldout'])})"
        ),
    }


def descriptor_check(folder: Path) -> float:
    """The sum of the bundled bunny's descriptors from the network in ``folder``: the number a
    test reproduces from the shipped file."""
    from shapemetric.data import BUNNY
    from shapemetric.matching.descriptor_net import NETWORK_FILE, load_descriptor_net
    from shapemetric.matching.embedding import ZOOMOUT_DIMENSION, mesh_embedding
    from shapemetric.matching.meshes import network_descriptors, prepare_piece
    from shapemetric.mesh import load_shape

    shape = load_shape(BUNNY)
    _, _, points, faces, _, _ = prepare_piece(shape.vertices, shape.faces, "bunny")
    embedding = mesh_embedding(points, faces, m=ZOOMOUT_DIMENSION)
    network = load_descriptor_net(folder / NETWORK_FILE)
    return float(network_descriptors(network, embedding)[0].sum())


def _descriptor_numbers(folder: Path) -> tuple[dict, dict]:
    record = json.loads((folder / "training.json").read_text())
    losses = record["losses"]
    tail = losses[-100:]
    scores = {
        "training shapes": len(record["shapes"]),
        "steps": len(losses),
        "descriptors per point": record["settings"]["dimension"],
        "loss, first 100 steps": round(sum(losses[:100]) / len(losses[:100]), 3),
        "loss, last 100 steps": round(sum(tail) / len(tail), 3),
    }
    reproduce = {
        "what": "the sum of the bundled bunny's descriptors (signature and network)",
        "value": descriptor_check(folder),
        "tolerance": 1e-3,  # of about 1.7e5: rounding in the products, not a changed network
    }
    return scores, reproduce


def _ms(s: dict, digits: int = 3) -> str:
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def _pair(measured: dict, real: dict, key: str, digits: int = 3) -> str:
    return f"{measured[key]:.{digits}f} ({real[key]:.{digits}f})"


def _human_numbers(folder: Path) -> tuple[dict, dict]:
    height = human_mean_height(folder)
    scores = {f"mean height of {HEIGHT_SAMPLES} sampled bodies (m)": round(height, 4)}
    scores.update(human_scores(folder))
    reproduce = {
        "what": f"mean height of {HEIGHT_SAMPLES} bodies sampled with seed 0",
        "value": height,
        "tolerance": 1e-4,
    }
    return scores, reproduce


NUMBERS = {
    "face-prior-300w": _face_numbers,
    "learned-metric": _learned_numbers,
    "matching-descriptors": _descriptor_numbers,
    "human-priors": _human_numbers,
}


def _strip_optimisers(folder: Path) -> None:
    """Keep the networks of the human priors' checkpoint and drop the optimiser and random
    states (about 5 MB): the bundled folder samples and evaluates, it is not resumed."""
    import torch

    from shapemetric.files import save_torch

    state = torch.load(folder / "checkpoint.pt", map_location="cpu", weights_only=True)
    save_torch({k: state[k] for k in ("shape", "pose") if k in state}, folder / "checkpoint.pt")


def _finish_human(folder: Path) -> None:
    """Strip the optimisers, and write the data paths of ``config.json``'s provenance relative
    to the repository root (as the recipe's commands give them), not as the training
    machine's absolute paths."""
    import os

    _strip_optimisers(folder)
    config = json.loads((folder / "config.json").read_text())
    for record in config.get("info", {}).get("provenance", {}).values():
        path = record.get("path")
        if isinstance(path, str) and os.path.isabs(path):
            record["path"] = os.path.relpath(os.path.normpath(path), REPO)
    (folder / "config.json").write_text(json.dumps(config, indent=2) + "\n")


#: model -> what is done to the trained folder before it is bundled
FINISH = {"human-priors": _finish_human}


def _files(name: str, folder: Path) -> list[str]:
    listed = RECIPES[name]["files"]
    if listed is not None:
        return listed
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.is_file() and p.name not in ("card.json", "MODEL.md")
    )


def _card(name: str, folder: Path, scores: dict, reproduce: dict) -> dict:
    from shapemetric.models import sha256

    recipe = RECIPES[name]
    files = {
        f: {"bytes": (folder / f).stat().st_size, "sha256": sha256(folder / f)}
        for f in _files(name, folder)
    }
    return {
        "name": name,
        "job": recipe["job"],
        "summary": recipe["summary"],
        **({"caveats": recipe["caveats"]} if "caveats" in recipe else {}),
        "data": recipe["data"],
        "licence": recipe["licence"],
        "commands": [c.format(out="MODEL_DIR", work="WORK") for c in recipe["commands"]],
        "scores": scores,
        "score_command": recipe["score_command"],
        "score_notes": recipe["score_notes"],
        "reproduce": reproduce,
        "files": files,
    }


def _model_md(card: dict) -> str:
    lines = [f"# {card['name']}", "", card["summary"], ""]
    if card.get("caveats"):
        lines += ["## Caveats", "", card["caveats"] + ".", ""]
    lines += ["## Data", "", card["data"] + ".", ""]
    lines += ["## How it was made", "", "From the repository root, with `../shared/data`:", ""]
    lines += ["```", *card["commands"], "```", ""]
    commands = ", then ".join(f"`{c}`" for c in card["score_command"])
    lines += ["## Scores", "", f"Measured by {commands} ({card['score_notes']}).", ""]
    lines += ["| measure | value |", "|---|---:|"]
    lines += [f"| {k} | {v} |" for k, v in card["scores"].items()]
    lines += ["", "## Licence", "", card["licence"] + ".", "", "## Files", ""]
    lines += ["| file | bytes | SHA-256 |", "|---|---:|---|"]
    lines += [f"| {f} | {e['bytes']:,} | `{e['sha256']}` |" for f, e in card["files"].items()]
    return "\n".join(lines) + "\n"


def build(name: str, existing: Path | None = None) -> Path:
    """Make model ``name`` (or take the files of ``existing``) and write it with its card."""
    recipe = RECIPES[name]
    target = MODELS / name
    with tempfile.TemporaryDirectory() as work:
        made = Path(work) / "model"
        if existing is None:
            made.mkdir()  # the commands take an empty folder
            for command in recipe["commands"]:
                _run(command, made)
        else:
            made = existing
        if name in FINISH:
            if existing is not None:
                made = Path(work) / "copy"
                shutil.copytree(existing, made)
            FINISH[name](made)
        scores, reproduce = NUMBERS[name](made)
        if target.exists():
            shutil.rmtree(target)
        target.mkdir(parents=True)
        for f in _files(name, made):
            (target / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(made / f, target / f)
    card = _card(name, target, scores, reproduce)
    (target / "card.json").write_text(json.dumps(card, indent=1) + "\n")
    (target / "MODEL.md").write_text(_model_md(card))
    print(f"wrote {target}", file=sys.stderr)
    return target


def recard(name: str) -> Path:
    """Write a shipped model's card again from its recipe's text, keeping its scores and its
    record (nothing is trained or scored again; the files' digests are taken afresh)."""
    target = MODELS / name
    old = json.loads((target / "card.json").read_text())
    card = _card(name, target, old["scores"], old["reproduce"])
    (target / "card.json").write_text(json.dumps(card, indent=1) + "\n")
    (target / "MODEL.md").write_text(_model_md(card))
    print(f"wrote the card of {target}", file=sys.stderr)
    return target


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help=f"models: {', '.join(RECIPES)} (default all)")
    parser.add_argument("--from", dest="existing", help="card this already trained model folder")
    parser.add_argument(
        "--cards-only",
        action="store_true",
        help="write the shipped models' cards again from their recipes' text (no training, no "
        "scoring)",
    )
    args = parser.parse_args(argv)
    names = args.names or list(RECIPES)
    unknown = [n for n in names if n not in RECIPES]
    if unknown:
        parser.error(f"unknown model {unknown[0]!r}; choose from {', '.join(RECIPES)}")
    if args.existing and len(names) != 1:
        parser.error("--from goes with one model name")
    if args.cards_only:
        if args.existing:
            parser.error("--cards-only takes no --from")
        for name in names:
            recard(name)
        return 0
    for name in names:
        build(name, Path(args.existing) if args.existing else None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
