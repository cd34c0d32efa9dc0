"""Training of the learned metric (thesis §4.3.3, §4.4.1): SGD on eq. 4.6.

Each step draws one training gaze shape and ``points`` of its pool (saliency fitting, alpha)
and, when beta, gamma or delta is non-zero, a pair of training FAUST shapes with the same
``points`` pool rows on both (saliency and metric consistency, and delta's matching term,
``model.matching_loss``, against the geodesic distances between the pool's points). The
thesis' optimiser is SGD with momentum 0.9, learning rates 0.1 (weights) and 1e-4
(threshold), divided by 10 every 5,000 of 20,000 steps (``optimiser="sgd", decays=3``); in
the few thousand steps a 2-core CPU affords, Adam (1e-3, once divided by 10 halfway:
``decays=1``) reduced the validation loss where SGD stalled.
Every ``validate_every`` steps the saliency-fitting loss and the Gini index of the maps are
measured on fixed point sets of the validation shapes.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path, save_torch
from shapemetric.learned.data import POOL_BLAS_THREADS, PointPool
from shapemetric.learned.features import FeatureSettings, scale_steps
from shapemetric.learned.recipe import TRAINING_GRID, TRAINING_THREADS, Recipe
from shapemetric.learned.store import LearnedMetric, NetworkSettings, build_network
from shapemetric.progress import progress_bar

CHECKPOINT = "checkpoint.pt"
LOSSES = "losses.csv"
LOSS_COLUMNS = (
    "step",
    "loss",
    "fitting",
    "consistency",
    "metric_consistency",
    "threshold",
    "validation_fitting",
    "validation_gini",
    "seconds",
    "matching",
)


@dataclass(frozen=True)
class TrainSettings:
    """Loss weights (eq. 4.6), schedule and sizes; see the module notes. The defaults are the
    recommended recipe's (``learned.recipe.Recipe``); the thesis' are ``optimiser="sgd",
    learning_rate=0.1, threshold_learning_rate=1e-4, decays=3`` over 20,000 steps."""

    alpha: float = Recipe.alpha
    beta: float = Recipe.beta
    gamma: float = Recipe.gamma
    delta: float = Recipe.delta
    steps: int = Recipe.steps
    points: int = Recipe.points
    seed: int = Recipe.seed
    learning_rate: float = Recipe().rates[0]
    threshold_learning_rate: float = Recipe().rates[1]
    momentum: float = 0.9
    optimiser: str = Recipe.optimiser
    decays: int = Recipe.decays
    validate_every: int = 100
    checkpoint_every: int = 100
    threads: int = TRAINING_THREADS

    def __post_init__(self):
        checks = [
            (
                min(self.alpha, self.beta, self.gamma, self.delta) >= 0,
                "alpha, beta, gamma, delta >= 0",
            ),
            (
                self.alpha + self.beta + self.gamma + self.delta > 0,
                "one of alpha, beta, gamma, delta > 0",
            ),
            (self.steps >= 1, "steps >= 1"),
            (self.points >= 8, "points >= 8"),
            (self.seed >= 0, "seed >= 0"),
            (self.validate_every >= 1 and self.checkpoint_every >= 1, "intervals >= 1"),
            (self.optimiser in ("sgd", "adam"), "optimiser sgd or adam"),
        ]
        for ok, what in checks:
            if not ok:
                raise InvalidInputError(f"training settings: need {what}")

    @property
    def uses_matching(self) -> bool:
        return self.beta > 0 or self.gamma > 0 or self.delta > 0


def _gini(values: np.ndarray) -> float:
    from shapemetric.measures.gini import gini_index

    values = np.abs(values)
    return gini_index(values) if values.max() > 0 else 0.0


class Trainer:
    """Optimises a metric network on saliency pools and matching pools."""

    def __init__(
        self,
        features: FeatureSettings,
        network: NetworkSettings,
        settings: TrainSettings,
        saliency: list[PointPool],
        validation: list[PointPool],
        matching: list[PointPool],
        up: str = "y",
        distances: np.ndarray | None = None,
    ):
        """``up``: the training shapes' up axis, recorded in the model (``Recipe.up``).
        ``distances``: (P, P) ground distances between the matching pools' P points (the
        same body points on every shape; ``pool_geodesics``) for delta's matching term;
        None: 1 between any two points."""
        import torch

        if settings.alpha > 0 and not saliency:
            raise InvalidInputError("alpha > 0 needs saliency training shapes")
        if settings.uses_matching and len(matching) < 2:
            raise InvalidInputError("beta, gamma or delta > 0 needs at least 2 matching shapes")
        size = min((len(p.vertices) for p in matching), default=0)
        if distances is not None and np.shape(distances) != (size, size):
            raise InvalidInputError(
                f"the pool distances should be ({size}, {size}), are {np.shape(distances)}"
            )
        self.torch = torch
        self.features, self.network, self.settings = features, network, settings
        self.saliency, self.validation, self.matching = saliency, validation, matching
        self.distances = None if distances is None else np.asarray(distances, dtype=np.float32)
        self.net = build_network(features, network, settings.seed)
        weights = [p for name, p in self.net.named_parameters() if name != "threshold"]
        groups = [{"params": weights, "lr": settings.learning_rate}]
        if network.threshold:
            groups.append({"params": [self.net.threshold], "lr": settings.threshold_learning_rate})
        if settings.optimiser == "sgd":
            self.optimiser = torch.optim.SGD(groups, momentum=settings.momentum)
        else:
            self.optimiser = torch.optim.Adam(groups, betas=(settings.momentum, 0.999))
        self.up = up
        self.step = 0
        self.rng = np.random.default_rng(settings.seed)
        self.rows = []

    # -- one step -------------------------------------------------------------------
    def _steps(self, pool: PointPool, rows: np.ndarray):
        return scale_steps(self.torch.from_numpy(pool.raw[rows]), self.features)

    def _rows(self, size: int) -> np.ndarray:
        return np.sort(self.rng.choice(size, min(self.settings.points, size), replace=False))

    def _learning_rates(self) -> None:
        period = max(1, self.settings.steps // (self.settings.decays + 1))
        factor = 0.1 ** min(self.step // period, self.settings.decays)
        base = [self.settings.learning_rate, self.settings.threshold_learning_rate]
        for group, rate in zip(self.optimiser.param_groups, base, strict=False):
            group["lr"] = rate * factor

    def train_step(self) -> dict:
        from shapemetric.learned import model as m

        s = self.settings
        self._learning_rates()
        self.optimiser.zero_grad()
        terms = {"fitting": 0.0, "consistency": 0.0, "metric_consistency": 0.0, "matching": 0.0}
        loss = 0.0
        if s.alpha > 0:
            pool = self.saliency[self.rng.integers(len(self.saliency))]
            rows = self._rows(len(pool.vertices))
            metric = self.net(self._steps(pool, rows))
            phi = m.reparameterised_saliency(metric)
            fitting = m.saliency_fitting(phi, self.torch.from_numpy(pool.target[rows]).float())
            loss = loss + s.alpha * fitting
            terms["fitting"] = fitting.item()
        if s.uses_matching:
            a, b = self.rng.choice(len(self.matching), 2, replace=False)
            rows = self._rows(len(self.matching[a].vertices))
            metric_a = self.net(self._steps(self.matching[a], rows))
            metric_b = self.net(self._steps(self.matching[b], rows))
            consistency = m.saliency_consistency(
                m.reparameterised_saliency(metric_a), m.reparameterised_saliency(metric_b)
            )
            metric_consistency = m.metric_consistency(metric_a, metric_b)
            loss = loss + s.beta * consistency + s.gamma * metric_consistency
            terms["consistency"] = consistency.item()
            terms["metric_consistency"] = metric_consistency.item()
            if s.delta > 0:
                distances = None
                if self.distances is not None:
                    distances = self.torch.from_numpy(self.distances[rows[:, None], rows])
                order = self.torch.from_numpy(self.rng.permutation(len(rows)))
                matching = m.matching_loss(metric_a, metric_b, distances, order=order)
                loss = loss + s.delta * matching
                terms["matching"] = matching.item()
        loss.backward()
        self.optimiser.step()
        self.step += 1
        return {"loss": loss.item(), **terms}

    # -- validation -----------------------------------------------------------------
    def validate(self) -> tuple[float, float]:
        """Mean saliency-fitting loss and mean Gini index on the validation pools."""
        from shapemetric.learned import model as m

        if not self.validation:
            return float("nan"), float("nan")
        losses, ginis = [], []
        with self.torch.no_grad():
            for k, pool in enumerate(self.validation):
                rng = np.random.default_rng([self.settings.seed, k])
                size = len(pool.vertices)
                rows = np.sort(rng.choice(size, min(self.settings.points, size), replace=False))
                phi = m.principal_vector(self.net(self._steps(pool, rows)))
                target = self.torch.from_numpy(pool.target[rows]).float()
                losses.append(float(m.saliency_fitting(phi, target)))
                ginis.append(_gini(phi.numpy()))
        return float(np.mean(losses)), float(np.mean(ginis))

    # -- state ----------------------------------------------------------------------
    def state(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "step": self.step,
            "rng": self.rng.bit_generator.state,
            "rows": self.rows,
        }

    def load_state(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.step = int(state["step"])
        self.rng.bit_generator.state = state["rng"]
        self.rows = list(state["rows"])

    def learned(self) -> LearnedMetric:
        self.net.eval()
        return LearnedMetric(self.features, self.network, self.net, up=self.up)


@contextlib.contextmanager
def deterministic_torch(threads: int):
    """torch on ``threads`` intra-op threads with only deterministic algorithms inside the
    block (an op without one raises instead of running), both restored afterwards: the
    settings under which a training's weights are a function of its seed, data and settings
    (docs/decisions/reproducible-training.md)."""
    import torch

    threads_before = torch.get_num_threads()
    mode = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.set_num_threads(threads_before)
        torch.use_deterministic_algorithms(mode, warn_only=warn_only)


def reproduction_record(settings: TrainSettings, command: str | None = None) -> dict:
    """What a model folder records so that its training can be rerun to the same weights:
    the command lines (none for a run from the library), the seed, the torch threads, the
    BLAS threads of the inputs (``data.POOL_BLAS_THREADS``), that torch ran deterministic
    algorithms only, and the versions of the packages whose
    arithmetic the weights depend on."""
    import torch

    from shapemetric import __version__

    return {
        "commands": [] if command is None else [command],
        "seed": settings.seed,
        "threads": settings.threads,
        "pool_blas_threads": POOL_BLAS_THREADS,
        "deterministic_algorithms": True,
        "versions": {
            "shapemetric": __version__,
            "torch": torch.__version__,
            "numpy": np.__version__,
        },
    }


def file_digests(files: dict[str, Path]) -> dict:
    """{"files": {name: SHA-256 of the file}, "sha256": SHA-256 of the sorted "name digest"
    lines}: the input files of a training, named relative to their data set."""
    from shapemetric.models import sha256

    digests = {name: sha256(files[name]) for name in sorted(files)}
    lines = "".join(f"{name} {digest}\n" for name, digest in digests.items())
    return {"files": digests, "sha256": hashlib.sha256(lines.encode()).hexdigest()}


def _input_files(gaze: Path, faust: Path | None, faust_names: list[str]) -> dict[str, Path]:
    """The files the training reads, by name: the gaze set's gaze and mesh files and the
    training FAUST shapes' meshes and ground-truth point files."""
    from shapemetric.datasets.faust import CORRESPONDENCE_FOLDER, _mesh_folder

    files = {
        f"vr-gaze/{path.name}": path
        for pattern in ("gaze_*.npz", "mesh_*.npz")
        for path in gaze.glob(pattern)
        if path.is_file()
    }
    if faust is not None:
        folder = _mesh_folder(faust)
        for name in faust_names:
            for path in (
                folder / f"{name}.off",
                folder / CORRESPONDENCE_FOLDER / f"{name}.vts",
                folder / CORRESPONDENCE_FOLDER / f"{name}.sym.vts",
            ):
                if path.is_file():
                    files[f"faust/{path.relative_to(folder.parent).as_posix()}"] = path
    return files


def data_fingerprint(pools: list[PointPool]) -> str:
    digest = hashlib.sha256()
    for pool in pools:
        digest.update(pool.name.encode())
        digest.update(np.ascontiguousarray(pool.vertices).tobytes())
        digest.update(np.ascontiguousarray(pool.raw).tobytes())
        if pool.target is not None:
            digest.update(np.ascontiguousarray(pool.target).tobytes())
    return digest.hexdigest()[:16]


def _write_losses(folder: Path, rows: list[dict]) -> None:
    with atomic_path(folder / LOSSES) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=LOSS_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def train(
    trainer: Trainer,
    out: str | os.PathLike,
    provenance: dict,
    resume: bool = False,
    progress: bool = False,
    command: str | None = None,
) -> LearnedMetric:
    """Run (or resume) ``trainer`` to its settings' step count, writing the model directory.

    ``provenance`` (data folders, shape names, split, fingerprint, input file digests) goes
    into config.json; a resumed run must find the same settings and data fingerprint there.
    ``command``: the command line that runs this training, recorded with the seed, the torch
    threads and the library versions (``reproduction_record``); a resumed run's is added to
    the first run's.
    """
    torch = trainer.torch
    folder = Path(out)
    config = {
        "training": asdict(trainer.settings),
        "data": provenance,
        "reproduce": reproduction_record(trainer.settings, command),
    }
    checkpoint = folder / CHECKPOINT
    if resume:
        if not checkpoint.is_file():
            raise InvalidInputError(f"{folder}: nothing to resume (no {CHECKPOINT})")
        previous = json.loads((folder / "config.json").read_text())
        for key in ("features", "network"):
            mine = getattr(trainer, key).to_json()
            if previous.get(key) != mine:
                raise InvalidInputError(f"{folder}: --resume with different {key} settings")
        before = {k: v for k, v in previous["training"].items() if k != "steps"}
        for key, field in TrainSettings.__dataclass_fields__.items():  # older folders
            if key != "steps":
                before.setdefault(key, field.default)
        now = {k: v for k, v in config["training"].items() if k != "steps"}
        if before != now or previous["data"].get("fingerprint") != provenance.get("fingerprint"):
            raise InvalidInputError(f"{folder}: --resume with different training settings or data")
        trainer.load_state(torch.load(checkpoint, map_location="cpu", weights_only=False))
        earlier = previous.get("reproduce", {}).get("commands", [])
        config["reproduce"]["commands"] = earlier + config["reproduce"]["commands"]
    elif folder.exists() and any(folder.iterdir()):
        raise InvalidInputError(f"{folder}: exists and is not empty (use --resume or a new folder)")
    folder.mkdir(parents=True, exist_ok=True)
    learned = trainer.learned()
    settings = trainer.settings
    started = time.perf_counter()
    with (
        deterministic_torch(settings.threads),
        progress_bar(settings.steps - trainer.step, "training", progress, unit="step") as bar,
    ):
        trainer.net.train()
        while trainer.step < settings.steps:
            terms = trainer.train_step()
            row = {
                "step": trainer.step,
                **terms,
                "threshold": trainer.net.threshold.item(),
                "validation_fitting": "",
                "validation_gini": "",
                "seconds": round(time.perf_counter() - started, 3),
            }
            if trainer.step % settings.validate_every == 0 or trainer.step == settings.steps:
                row["validation_fitting"], row["validation_gini"] = trainer.validate()
            trainer.rows.append(row)
            if trainer.step % settings.checkpoint_every == 0 or trainer.step == settings.steps:
                learned.save(folder, {**config})
                save_torch(trainer.state(), checkpoint)
                _write_losses(folder, trainer.rows)
            bar.update(1)
    trainer.net.eval()
    return learned


def pool_geodesics(directory, name: str, vertices: np.ndarray) -> np.ndarray:
    """(P, P) float32 geodesic distances between vertices ``vertices`` (P,) of FAUST shape
    ``name`` (heat method, symmetrised, zero diagonal), over the square root of its area:
    the ground distances of the matching term, the same for every shape since a pool's row i
    is the same body point on all (FAUST's shapes are nearly isometric)."""
    import potpourri3d as pp3d

    from shapemetric.datasets.faust import read_faust_shape
    from shapemetric.mesh.area import surface_area

    shape = read_faust_shape(directory, name)
    points = np.ascontiguousarray(shape.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(shape.faces, dtype=np.int64)
    solver = pp3d.MeshHeatMethodDistanceSolver(points, faces)
    rows = np.stack([np.asarray(solver.compute_distance(int(v)))[vertices] for v in vertices])
    rows = 0.5 * (rows + rows.T) / np.sqrt(surface_area(points, faces))
    np.fill_diagonal(rows, 0.0)
    return rows.clip(min=0.0).astype(np.float32)


def _folder(path, what: str) -> Path:
    folder = Path(path)
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: no such folder ({what})")
    return folder


def recipe_settings(recipe: Recipe, **train) -> tuple:
    """(FeatureSettings, NetworkSettings, TrainSettings) of ``recipe``: its training grid and
    inputs, its network, and its losses and schedule (``train`` overrides fields of the last,
    e.g. ``threads``)."""
    features = FeatureSettings(grid=TRAINING_GRID, extra=recipe.extra)
    network = NetworkSettings(
        hidden=recipe.hidden,
        embedding=recipe.embedding,
        threshold=recipe.threshold,
        scale=recipe.metric_scale,
    )
    rate, threshold_rate = recipe.rates
    settings = TrainSettings(
        alpha=recipe.alpha,
        beta=recipe.beta,
        gamma=recipe.gamma,
        delta=recipe.delta,
        steps=recipe.steps,
        points=recipe.points,
        seed=recipe.seed,
        optimiser=recipe.optimiser,
        learning_rate=rate,
        threshold_learning_rate=threshold_rate,
        decays=recipe.decays,
        **train,
    )
    return features, network, settings


def train_model(
    out: str | os.PathLike,
    gaze: str | os.PathLike,
    faust: str | os.PathLike | None = None,
    recipe: Recipe | None = None,
    *,
    cache: str | os.PathLike | None = None,
    resume: bool = False,
    progress: bool = False,
    held_out: list[str] | None = None,
    threads: int | None = None,
    initial: str | os.PathLike | None = None,
    command: str | None = None,
) -> LearnedMetric:
    """Train the learned metric with ``recipe`` on the training splits and write ``out``.

    Parameters
    ----------
    out : path
        The model folder: new or empty, or the folder to continue with ``resume``.
    gaze : path
        The VR gaze set's folder; its training split is trained on, its validation split
        (``learned.data.gaze_split``) only measured.
    faust : path or None
        The FAUST folder holding ``vtx_5k/``, needed when ``recipe.uses_matching``; its
        training people (``learned.data.faust_split``) are used.
    recipe : Recipe or None
        Sizes, network and schedule; None: the recommended recipe, ``Recipe()``.
    cache : path or None
        Folder to keep the computed inputs in, for later runs.
    held_out : list of str or None
        Gaze shapes neither trained on nor measured (a cross-validation fold): every other
        shape trains and none validates. None: the fixed split.
    threads : int or None
        Torch threads of the training (None: ``TrainSettings``' own).
    initial : path or None
        A model folder to start from (fine-tuning): its weights replace the seeded initial
        ones; its input and network settings must be the recipe's. None: from scratch.
    command : str or None
        The command line that runs this training, recorded in ``out/config.json``.

    Returns
    -------
    LearnedMetric
        The trained model; ``out/config.json`` records the recipe, the splits (shape names),
        the data folders and a fingerprint of the inputs, so that a resumed run can check that
        it continues the same training; and, to trace and rerun it, the command line, seed,
        torch threads, package versions and the SHA-256 of every input file
        (``reproduction_record``, ``file_digests``). The same command, seed and threads on
        the same machine give the same weights, bit for bit.
    """
    from shapemetric.datasets.faust import faust_shapes
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import cached_pools, faust_split, gaze_split

    recipe = Recipe() if recipe is None else recipe
    try:
        import torch  # noqa: F401
    except ImportError:
        raise InvalidInputError("training needs torch: pip install 'shapemetric[torch]'") from None
    gaze = _folder(gaze, "the gaze data set")
    features, network, settings = recipe_settings(
        recipe, **({} if threads is None else {"threads": threads})
    )
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise InvalidInputError(f"{folder}: exists and is not a folder")
    if not resume and folder.is_dir() and any(folder.iterdir()):
        raise InvalidInputError(f"{folder}: exists and is not empty (resume, or a new folder)")
    if recipe.uses_matching:
        if faust is None:
            raise InvalidInputError("beta, gamma or delta > 0 needs the FAUST data set")
        faust = _folder(faust, "the FAUST data set")
    else:
        faust = None

    if faust is not None:
        faust_shapes(faust)  # a FAUST folder, checked before minutes of work on the gaze set
    if cache is not None and Path(cache).exists() and not Path(cache).is_dir():
        raise InvalidInputError(f"{cache}: exists and is not a folder (the input cache)")
    names = [s.name for s in read_vr_gaze(gaze)]
    if held_out is None:
        train_names, validation_names = gaze_split(names)
    else:
        train_names, validation_names = sorted(set(names) - set(held_out)), []
    pools = cached_pools(
        "vr-gaze",
        gaze,
        features,
        recipe.pool,
        recipe.seed,
        cache=cache,
        progress=progress,
        target=recipe.target,
        up=recipe.up,
    )
    saliency = [p for p in pools if p.name in train_names]
    validation = [p for p in pools if p.name in validation_names]
    matching, matching_names = [], []
    if faust is not None:
        matching_names = faust_split(faust_shapes(faust))[0]
        matching = cached_pools(
            "faust",
            faust,
            features,
            recipe.pool,
            recipe.seed,
            names=matching_names,
            cache=cache,
            progress=progress,
            up=recipe.up,
        )
    provenance = {
        "saliency": {
            "dataset": "vr-gaze",
            "folder": str(gaze.resolve()),
            "train": train_names,
            "validation": validation_names,
            **({} if held_out is None else {"held_out": sorted(held_out)}),
            "target": recipe.target,
        },
        "matching": None
        if faust is None
        else {"dataset": "faust", "folder": str(faust.resolve()), "train": matching_names},
        "pool": recipe.pool,
        "fingerprint": data_fingerprint(pools + matching),
        "inputs": file_digests(_input_files(gaze, faust, matching_names)),
    }
    distances = None
    if recipe.delta > 0:
        distances = pool_geodesics(faust, matching_names[0], matching[0].vertices)
    trainer = Trainer(
        features, network, settings, saliency, validation, matching, recipe.up, distances
    )
    if initial is not None and not (resume and (folder / CHECKPOINT).is_file()):
        from shapemetric.learned.store import read_model

        start = read_model(initial)
        if start.features != features or start.network != network:
            raise InvalidInputError(
                f"{initial}: its input or network settings are not the recipe's (fine-tuning "
                "keeps both)"
            )
        trainer.net.load_state_dict(start.net.state_dict())
        provenance["initial"] = str(Path(initial).resolve())
    return train(trainer, folder, provenance, resume=resume, progress=progress, command=command)
