"""A trained metric on disk, and its use on any shape: the metric among chosen vertices, saliency.

A model directory holds ``config.json`` (format, version, feature and network settings, the
constants of its optional input channels, the inference settings (points, sweeps,
interpolation width), the training settings and data provenance), ``model.pt`` (the
network's weights), and, from training, ``checkpoint.pt`` (weights, optimiser, step, RNG
states) and ``losses.csv``.

At inference the metric is built on draws of ``points`` vertices each (20,000 by default; all
vertices when fewer). A sweep is a seeded permutation of the vertices cut into consecutive
draws, so that every vertex is in at least one draw (the last draw wraps round to the start
of the permutation to fill up to ``points``). Each draw's principal eigenvector is carried to every
vertex by Gaussian interpolation in the normalising frame, as in chapter 3, and the saliency
is the mean of these maps over the draws of ``sweeps`` sweeps (2 by default). A draw larger
than the training draws has its pooled metric scaled as theirs would be (``scale_as_training``),
so that the learned threshold cuts as it did in training.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path, read_model_config, save_torch
from shapemetric.learned.features import (
    FeatureSettings,
    channel_parameters,
    raw_features,
    scale_steps,
)
from shapemetric.mesh.interpolate import gaussian_interpolate
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import Shape
from shapemetric.progress import progress_bar

FORMAT = "shapemetric-learned-metric"
VERSION = 1
CONFIG = "config.json"
WEIGHTS = "model.pt"

#: points of each draw the metric is built on at inference, and sweeps over every vertex;
#: chosen on the training gaze shapes (docs/decisions.md, "Inference points and sweeps");
#: models saved before 2026-12-17 record 4,000
INFERENCE_POINTS = 20000
INFERENCE_SWEEPS = 2
#: whether saliency scales each draw's pooled metric as a training draw's would be (the
#: ``largest`` scale only, ``model.block_scale``): the learned threshold is a fraction of the
#: largest entry of a training draw, which grows with the points of a draw; chosen on the
#: training gaze shapes (docs/decisions.md, "Scaled as a training draw")
SCALE_AS_TRAINING = True
#: points of a training draw, for model folders that do not record them
TRAINING_POINTS = 500
#: relative accuracy of each draw's principal eigenvalue (the metric is float32)
DRAW_TOL = 1e-6
#: width of the Gaussian that carries point saliency to vertices, normalised units; chosen on
#: the training gaze shapes (docs/decisions.md, "Interpolation width")
SIGMA = 0.005


@dataclass(frozen=True)
class NetworkSettings:
    """hidden, layers: embedding width and depth; embedding: ``model.EMBEDDINGS``;
    threshold: whether eq. 4.5's threshold is learned; scale: ``model.METRIC_SCALES`` (models
    saved before it was recorded used ``largest``)."""

    hidden: int = 256
    layers: int = 3
    embedding: str = "rnn"
    threshold: bool = True
    scale: str = "largest"

    def to_json(self) -> dict:
        return dict(self.__dict__)


def build_network(features: FeatureSettings, network: NetworkSettings):
    from shapemetric.learned.model import MetricNet

    return MetricNet(
        features.step_width,
        features.shells,
        hidden=network.hidden,
        layers=network.layers,
        embedding=network.embedding,
        threshold=network.threshold,
        scale=network.scale,
    )


@dataclass(frozen=True)
class LearnedSaliency:
    """values: (V,) float64 in [0, 1], peak 1; ids[k]: (n,) the vertices of draw k;
    point_values[k]: (n,) the principal eigenvector of draw k's metric (unit length); sweeps:
    the sweeps drawn (1 where one draw took every vertex), each of len(ids) / sweeps draws."""

    values: np.ndarray
    ids: list
    point_values: list
    sweeps: int


def draw_vector(metric: np.ndarray) -> np.ndarray:
    """(n,) unit principal eigenvector of a float32 (n, n) metric, by Lanczos with products
    in float32, to the relative accuracy ``DRAW_TOL`` (float32 cannot reach float64's)."""
    from scipy.sparse.linalg import LinearOperator

    from shapemetric.metric.truncated_power import principal_eigenpair

    def product(x):
        return (metric @ x.astype(np.float32)).astype(np.float64)

    operator = LinearOperator(metric.shape, matvec=product, dtype=np.float64)
    return principal_eigenpair(operator, tol=DRAW_TOL).vector


def carry_draws(points: np.ndarray, ids: list, point_values: list, width: float) -> np.ndarray:
    """(V,) the mean over draws of each draw's point values carried to ``points`` (normalised
    frame) by Gaussian interpolation of ``width`` and scaled to peak 1, then scaled to peak 1."""
    total = np.zeros(len(points))
    for draw, values in zip(ids, point_values, strict=True):
        carried = gaussian_interpolate(points[draw], values, points, width)
        peak = carried.max()
        total += carried / peak if peak > 0 else carried
    peak = total.max()
    return total / peak if peak > 0 else total


def _candidates(shape: Shape) -> np.ndarray:
    """The vertices a metric may be built on: those used by a face (any point of a cloud)."""
    if shape.faces is not None:
        return np.flatnonzero(~shape.unreferenced)
    return np.arange(len(shape.vertices))


class LearnedMetric:
    """A metric network with the settings of its inputs."""

    def __init__(self, features: FeatureSettings, network: NetworkSettings, net, config=None):
        self.features = features
        self.network = network
        self.net = net
        self.config = config or {}

    @property
    def _inference(self) -> dict:
        """The recorded inference settings; none for models saved before they were recorded,
        or with random ``draws`` (before commit 6a7a41b), whose width went with those draws."""
        recorded = self.config.get("inference", {})
        return {} if "draws" in recorded else recorded

    def _recorded(self, key: str, default):
        """The recorded inference setting ``key``, else ``default``, of the default's type."""
        return type(default)(self._inference.get(key, default))

    @property
    def interpolation_width(self) -> float:
        """Width of the Gaussian that carries point saliency to vertices (normalised units):
        the model's recorded one, else ``SIGMA``."""
        return self._recorded("interpolation_width", float(SIGMA))

    @property
    def draw_points(self) -> int:
        """Points of each draw ``saliency`` builds the metric on by default: the model's
        recorded number, else ``INFERENCE_POINTS``."""
        return self._recorded("points", int(INFERENCE_POINTS))

    @property
    def inference_sweeps(self) -> int:
        """Sweeps of draws over every vertex whose maps ``saliency`` averages: the model's
        recorded number, else ``INFERENCE_SWEEPS``."""
        return self._recorded("sweeps", int(INFERENCE_SWEEPS))

    @property
    def scale_as_training(self) -> bool:
        """Whether ``saliency`` scales each draw's metric as a training draw's: the model's
        recorded choice, else ``SCALE_AS_TRAINING``."""
        return self._recorded("scale_as_training", bool(SCALE_AS_TRAINING))

    @property
    def training_points(self) -> int:
        """Points of the training draws (``TRAINING_POINTS`` where not recorded)."""
        return int(self.config.get("training", {}).get("points", TRAINING_POINTS))

    def metric_at(self, shape: Shape, ids: np.ndarray) -> np.ndarray:
        """(n, n) float64 learned metric M among vertices ``ids`` of ``shape``."""
        return self.metric_of(raw_features(shape, ids, self.features))

    def metric_of(self, raw: np.ndarray, scale_as: int | None = None) -> np.ndarray:
        """(n, n) float64 learned metric M of n points' ``raw_features``; ``scale_as``: see
        ``MetricNet.forward`` (None: as it is, the metric matching uses)."""
        return self._metric32(raw, scale_as).astype(np.float64)

    def _metric32(self, raw: np.ndarray, scale_as: int | None = None) -> np.ndarray:
        """``metric_of`` in the network's float32 (half the memory)."""
        import torch

        with torch.no_grad():
            steps = scale_steps(torch.from_numpy(raw), self.features)
            # float32 rounding can leave the largest entry a hair above 1
            return self.net(steps, scale_as).clamp_(0.0, 1.0).numpy()

    def draws(self, shape: Shape, points: int, sweeps: int, seed: int = 0) -> list[np.ndarray]:
        """The vertex ids (sorted, (points,) each) of every draw the metric is built on.

        Sweep s permutes the vertices used by a face (any point of a cloud), seeded by
        (seed, s), and cuts the permutation into ceil(n / points) consecutive draws, the last
        one filled up from the permutation's start: every vertex is in at least one draw of
        each sweep, and the fill-up in two. (So n just above ``points`` costs two nearly
        equal draws: every draw has ``points`` vertices, the size the metric was chosen at.)
        A shape with ``points`` such vertices or fewer has one draw, of all of them.
        """
        if points < 4:
            raise InvalidInputError(f"points should be >= 4, is {points}")
        if sweeps < 1:
            raise InvalidInputError(f"sweeps should be >= 1, is {sweeps}")
        candidates = _candidates(shape)
        n = len(candidates)
        if points >= n:
            return [candidates]
        chosen = []
        for sweep in range(sweeps):
            order = np.random.default_rng((seed, sweep)).permutation(candidates)
            for start in range(0, n, points):
                chosen.append(np.sort(order[np.arange(start, start + points) % n]))
        return chosen

    def saliency(
        self,
        shape: Shape,
        points: int | None = None,
        seed: int = 0,
        sweeps: int | None = None,
        progress: bool = False,
    ) -> LearnedSaliency:
        """Per-vertex saliency: the mean over the ``draws`` of ``points`` vertices in
        ``sweeps`` sweeps (None: ``draw_points``, ``inference_sweeps``) of each draw's
        principal metric eigenvector, carried to every vertex and scaled to peak 1. The raw
        inputs are computed once, on the union of the draws. ``progress``: a bar over the
        draws on a terminal."""
        points = self.draw_points if points is None else points
        sweeps = self.inference_sweeps if sweeps is None else sweeps
        chosen = self.draws(shape, points, sweeps, seed)
        union = np.unique(np.concatenate(chosen))
        raw = raw_features(shape, union, self.features)
        vectors = []
        scale_as = self.training_points if self.scale_as_training else None
        with progress_bar(len(chosen), "draws", progress, unit="draw") as bar:
            for ids in chosen:
                # the Perron vector: non-negative up to rounding; sign fixed by the solver;
                # the metric is freed before the next draw's is built
                metric = self._metric32(raw[np.searchsorted(union, ids)], scale_as)
                vectors.append(np.clip(draw_vector(metric), 0.0, None))
                del metric
                bar.update(1)
        normalised = normalising_frame(shape).apply(shape.vertices)
        values = carry_draws(normalised, chosen, vectors, self.interpolation_width)
        return LearnedSaliency(values, chosen, vectors, sweeps if len(chosen) > 1 else 1)

    def save(self, folder: str | os.PathLike, extra_config: dict | None = None) -> Path:

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        config = {
            "format": FORMAT,
            "version": VERSION,
            "features": self.features.to_json(),
            "network": self.network.to_json(),
            "inference": {
                "points": self.draw_points,
                "sweeps": self.inference_sweeps,
                "interpolation_width": self.interpolation_width,
                "scale_as_training": self.scale_as_training,
            },
            **(extra_config or self.config),
        }
        config["format"], config["version"] = FORMAT, VERSION
        config["channels"] = channel_parameters(self.features.extra)
        save_torch(self.net.state_dict(), folder / WEIGHTS)
        with atomic_path(folder / CONFIG) as tmp:  # last: a complete folder
            tmp.write_text(json.dumps(config, indent=2) + "\n")
        self.config = config
        return folder


def load_model(folder: str | os.PathLike) -> LearnedMetric:
    """Read a model directory written by ``learn train`` (or ``LearnedMetric.save``)."""
    import torch

    folder = Path(folder)
    config = read_model_config(
        folder, FORMAT, VERSION, "learned-metric model", "shapemetric learn train"
    )
    try:
        features = FeatureSettings(**config["features"])
        network = NetworkSettings(**config["network"])
    except (KeyError, TypeError) as error:
        raise InvalidInputError(f"{folder / CONFIG}: incomplete settings ({error})") from None
    recorded = config.get("channels")  # absent in models saved before it was recorded
    if recorded is not None and recorded != channel_parameters(features.extra):
        raise InvalidInputError(
            f"{folder}: its input channels were computed with {recorded}, this version uses "
            f"{channel_parameters(features.extra)}; retrain it"
        )
    try:
        net = build_network(features, network)
    except ValueError as error:  # an unknown embedding or scale
        raise InvalidInputError(f"{folder / CONFIG}: {error}") from None
    path = folder / WEIGHTS
    if not path.is_file():
        raise InvalidInputError(f"{folder}: no {WEIGHTS}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
        net.load_state_dict(state)
    except Exception as error:  # a truncated or foreign file
        raise InvalidInputError(f"{path}: unreadable weights ({type(error).__name__})") from None
    net.eval()
    return LearnedMetric(features, network, net, config)
