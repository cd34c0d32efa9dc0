"""A trained metric on disk, and its use on any shape: the metric among chosen vertices, saliency.

A model directory holds ``config.json`` (format, version, feature and network settings, the
constants of its optional input channels, the inference settings (points, sweeps,
interpolation width), the training settings and data provenance), ``model.pt`` (the
network's weights), and, from training, ``checkpoint.pt`` (weights, optimiser, step, RNG
states) and ``losses.csv``.

At inference the metric is built on draws of ``points`` vertices each (all vertices when
fewer), in one of two ``LAYOUTS``:

* ``spread`` (the default): each of ``sweeps`` sweeps is one draw of ``points`` vertices spread
  over the surface (``spread_vertices``: one random vertex per occupied cell of a grid in the
  normalising frame), so the work is bounded by the points, not the vertices; the raw inputs
  are computed at the drawn vertices only;
* ``cover`` (models whose config records points and sweeps but no layout, the first models
  of format 1): a
  sweep is a seeded permutation of the vertices cut into consecutive draws, so that every
  vertex is in at least one draw (the last draw wraps round to the start of the permutation
  to fill up to ``points``); the work grows with vertices times points.

Each draw's principal eigenvector is carried to every vertex by Gaussian interpolation in the
normalising frame, as in chapter 3, and the saliency is the mean of these maps over the draws.
A draw larger than the training draws has its pooled metric scaled as theirs would be
(``scale_as_training``), so that the learned threshold cuts as it did in training. A shape
whose up axis differs from the model's is turned first (``learned.up``; ``with_up``).
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path, read_model_config, save_torch
from shapemetric.learned import budget
from shapemetric.learned.features import (
    FeatureSettings,
    channel_parameters,
    raw_features,
    scale_steps,
)
from shapemetric.learned.up import axis_name, check_up, reoriented, resolve_up
from shapemetric.mesh.interpolate import gaussian_interpolate
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import Shape
from shapemetric.progress import progress_bar

FORMAT = "shapemetric-learned-metric"
VERSION = 1
CONFIG = "config.json"
WEIGHTS = "model.pt"

#: how the draws are laid out at inference (``LAYOUTS``), the points of each draw the metric
#: is built on, and the sweeps (draws, in the ``spread`` layout); chosen on the training gaze
#: shapes (docs/decisions/spread-draws.md); a config that records points and sweeps but no
#: layout means ``cover`` draws (``RECORDED_LAYOUT``)
INFERENCE_LAYOUT = "spread"
INFERENCE_POINTS = 4000
INFERENCE_SWEEPS = 2
#: ``spread``: draws of spread vertices, one a sweep; ``cover``: sweeps of draws that cover
#: every vertex
LAYOUTS = ("spread", "cover")
#: the layout of models that record points and sweeps but no layout
RECORDED_LAYOUT = "cover"
#: whether saliency scales each draw's pooled metric as a training draw's would be (the
#: ``largest`` scale only, ``model.block_scale``): the learned threshold is a fraction of the
#: largest entry of a training draw, which grows with the points of a draw; chosen on the
#: training gaze shapes (docs/decisions/scale-as-training.md)
SCALE_AS_TRAINING = True
#: points of a training draw, for model folders that do not record them
TRAINING_POINTS = 500
#: relative accuracy of each draw's principal eigenvalue (the metric is float32)
DRAW_TOL = 1e-6
#: width of the Gaussian that carries point saliency to vertices, normalised units; chosen on
#: the training gaze shapes (docs/decisions/spread-draws.md; 0.005 for the ``cover`` draws of
#: 20,000 points, docs/decisions/interpolation-width.md)
SIGMA = 0.01
#: torch threads while ``saliency`` builds the draws' metrics (restored afterwards): on two
#: shared cores the embedding of a 4,000-point draw took 1.4 s with one thread and 1.0-7.1 s
#: with two (docs/decisions/spread-draws.md); None leaves torch's setting
INFERENCE_THREADS = 1
#: grid refinements ``spread_vertices`` tries to occupy between ``points`` and
#: ``SPREAD_SLACK`` times as many cells
SPREAD_ROUNDS = 8
SPREAD_SLACK = 1.05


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


def build_network(features: FeatureSettings, network: NetworkSettings, seed: int = 0):
    """The network of these settings, its initial weights drawn by a torch generator of its
    own seeded by ``seed`` (torch's global random state is neither read nor changed)."""
    import torch

    from shapemetric.learned.model import MetricNet

    return MetricNet(
        features.step_width,
        features.shells,
        hidden=network.hidden,
        layers=network.layers,
        embedding=network.embedding,
        threshold=network.threshold,
        scale=network.scale,
        generator=torch.Generator().manual_seed(seed),
    )


@dataclass(frozen=True)
class LearnedSaliency:
    """values: (V,) float64 in [0, 1], peak 1; ids[k]: (n,) the vertices of draw k;
    point_values[k]: (n,) the principal eigenvector of draw k's metric (unit length); sweeps:
    the sweeps drawn (1 where one draw took every vertex), each of len(ids) / sweeps draws;
    up: the shape's up axis the inputs were computed with (``learned.up.AXES``); layout: the
    draws' layout (``LAYOUTS``); timings: seconds of each stage (choosing the draws, raw
    inputs, every draw's metric, eigenvector, carrying to the vertices)."""

    values: np.ndarray
    ids: list
    point_values: list
    sweeps: int
    up: str = "y"
    layout: str = INFERENCE_LAYOUT
    timings: dict | None = None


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


def spread_vertices(points: np.ndarray, candidates: np.ndarray, count: int, seed) -> np.ndarray:
    """``count`` of the ``candidates`` spread over the surface, sorted.

    A cubic grid (its origin shifted at random) is refined until between ``count`` and
    ``SPREAD_SLACK`` times as many cells hold a candidate; each such cell gives the candidate
    nearest its centre, ``count`` of those are kept at random (or all, filled up with other random
    candidates where fewer cells were reached). Each point so stands for about the same
    surface area, whatever the tessellation. O(V log V).

    Parameters
    ----------
    points : (V, 3) float, normalised units (radius 1).
    candidates : (n,) int, the vertex ids to choose from.
    count : int, at most n.
    seed : int or tuple, seeds ``numpy.random.default_rng``.

    Returns
    -------
    (count,) int64, sorted vertex ids.
    """
    candidates = np.asarray(candidates, dtype=np.int64)
    rng = np.random.default_rng(seed)
    where = points[candidates]
    low = where.min(axis=0)
    span = float(np.ptp(where, axis=0).max()) or 1.0
    shift = rng.random(3)
    cell = span / np.sqrt(count)  # a surface of area about span^2 fills about count cells
    for _ in range(SPREAD_ROUNDS):
        scaled = (where - low) / cell + shift
        index = np.floor(scaled).astype(np.int64)
        sizes = index.max(axis=0) + 1
        keys = (index[:, 0] * sizes[1] + index[:, 1]) * sizes[2] + index[:, 2]
        # the candidate nearest its cell's centre stands for the cell
        offset = np.square(scaled - index - 0.5).sum(axis=1)
        order = np.lexsort((offset, keys))
        _, first = np.unique(keys[order], return_index=True)
        if count <= len(first) <= SPREAD_SLACK * count:
            break
        cell *= np.sqrt(len(first) / (0.5 * (1.0 + SPREAD_SLACK) * count))
    chosen = order[first]
    if len(chosen) >= count:
        chosen = rng.choice(chosen, size=count, replace=False)
    else:
        rest = np.setdiff1d(np.arange(len(candidates)), chosen)
        chosen = np.concatenate([chosen, rng.choice(rest, size=count - len(chosen), replace=False)])
    return np.sort(candidates[chosen])


@contextlib.contextmanager
def _torch_threads(threads: int | None):
    """torch limited to ``threads`` threads inside the block (None: unchanged)."""
    import torch

    before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _candidates(shape: Shape) -> np.ndarray:
    """The vertices a metric may be built on: those used by a face (any point of a cloud)."""
    if shape.faces is not None:
        return np.flatnonzero(~shape.unreferenced)
    return np.arange(len(shape.vertices))


class LearnedMetric:
    """A metric network with the settings of its inputs."""

    def __init__(
        self,
        features: FeatureSettings,
        network: NetworkSettings,
        net,
        config=None,
        up: str | None = None,
    ):
        self.features = features
        self.network = network
        self.net = net
        self.config = config or {}
        self._up = None if up is None else check_up(up)

    def with_up(self, up: str | None) -> LearnedMetric:
        """This model, reading every shape as ``up``-up (one of ``learned.up.AXES``, or
        ``auto`` to guess it a shape at a time); None: ``self`` (``shape_up``)."""
        if up is None:
            return self
        return LearnedMetric(self.features, self.network, self.net, self.config, up)

    def embedder(self, m: int | None = None, theta: float | None = None, memory_limit=None):
        """This metric's embeddings for matching (``learned.embedding.LearnedEmbedder``),
        ``m`` eigenvectors each (None: ``matching.embedding.DEFAULT_DIMENSION``)."""
        from shapemetric.learned.embedding import DEFAULT_DIMENSION, LearnedEmbedder

        return LearnedEmbedder(self, m or DEFAULT_DIMENSION, theta, memory_limit)

    @property
    def model_up(self) -> str:
        """The up direction of the model's inputs: the positive ``features.up_axis``."""
        return axis_name(self.features.up_axis)

    @property
    def shape_up(self) -> str:
        """The up axis a shape is read with: ``with_up``'s, else the model's recorded one
        (its training data's), else ``model_up``."""
        if self._up is not None:
            return self._up
        return check_up(self._inference.get("up", self.model_up))

    def turned(self, shape: Shape, up: str | None = None) -> tuple[Shape, str]:
        """(``shape`` turned so that its up axis is the model's, that up axis): ``up``, else
        ``shape_up``; ``auto`` is resolved by ``learned.up.auto_up``."""
        name = resolve_up(shape, self.shape_up if up is None else up)
        return reoriented(shape, name, self.model_up), name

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
    def layout(self) -> str:
        """How ``saliency`` lays out its draws (``LAYOUTS``): the model's recorded layout;
        ``RECORDED_LAYOUT`` for a model that records inference settings but no layout; else
        ``INFERENCE_LAYOUT``."""
        default = RECORDED_LAYOUT if "points" in self._inference else INFERENCE_LAYOUT
        layout = str(self._inference.get("layout", default))
        if layout not in LAYOUTS:
            raise InvalidInputError(f"inference layout should be one of {LAYOUTS}, is {layout!r}")
        return layout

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

    def metric_at(self, shape: Shape, ids: np.ndarray, up: str | None = None) -> np.ndarray:
        """(n, n) float64 learned metric M among vertices ``ids`` of ``shape``, read as
        ``up``-up (None: ``shape_up``)."""
        return self.metric_of(raw_features(self.turned(shape, up)[0], ids, self.features))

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

    def draws(
        self, shape: Shape, points: int, sweeps: int, seed: int = 0, layout: str | None = None
    ) -> list[np.ndarray]:
        """The vertex ids (sorted, (points,) each) of every draw the metric is built on, in
        ``layout`` (None: ``self.layout``).

        ``spread``: sweep s is one draw, ``spread_vertices`` seeded by (seed, s), among the
        vertices used by a face (any point of a cloud), in the normalising frame (so a
        turned copy of a shape gets the same draws). ``cover``: sweep s permutes those
        vertices, seeded by (seed, s), and cuts the permutation into ceil(n / points)
        consecutive draws, the last one filled up from the permutation's start: every vertex
        is in at least one draw of each sweep, and the fill-up in two. (So n just above
        ``points`` costs two nearly equal draws: every draw has ``points`` vertices, the size
        the metric was chosen at.)
        A shape with ``points`` such vertices or fewer has one draw, of all of them.
        """
        if points < 4:
            raise InvalidInputError(f"points should be >= 4, is {points}")
        if sweeps < 1:
            raise InvalidInputError(f"sweeps should be >= 1, is {sweeps}")
        layout = self.layout if layout is None else layout
        if layout not in LAYOUTS:
            raise InvalidInputError(f"layout should be one of {LAYOUTS}, is {layout!r}")
        candidates = _candidates(shape)
        n = len(candidates)
        if points >= n:
            return [candidates]
        if layout == "spread":
            normalised = normalising_frame(shape).apply(shape.vertices)
            return [
                spread_vertices(normalised, candidates, points, (seed, s)) for s in range(sweeps)
            ]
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
        up: str | None = None,
        layout: str | None = None,
        memory_limit: float | None = None,
    ) -> LearnedSaliency:
        """Per-vertex saliency: the mean over the ``draws`` of ``points`` vertices in
        ``sweeps`` sweeps laid out as ``layout`` (None: ``draw_points``,
        ``inference_sweeps``, ``layout``) of each draw's principal metric eigenvector,
        carried to every vertex and scaled to peak 1. The raw inputs are computed once, on
        the union of the draws, with the shape turned from ``up`` (None: ``shape_up``) to
        the model's up. ``progress``: a bar over the draws on a terminal. ``memory_limit``:
        megabytes the process may hold; more is refused before any work
        (``learned.budget``)."""
        points = self.draw_points if points is None else points
        sweeps = self.inference_sweeps if sweeps is None else sweeps
        layout = self.layout if layout is None else layout
        clock = {"started": time.perf_counter()}
        timings = dict.fromkeys(("draws", "raw_inputs", "metric", "eigenvector", "carry"), 0.0)

        def lap(stage: str) -> None:
            now = time.perf_counter()
            timings[stage] += now - clock["started"]
            clock["started"] = now

        chosen = self.draws(shape, points, sweeps, seed, layout)
        largest = max(len(ids) for ids in chosen)
        budget.check_limit(
            budget.saliency_bytes(largest),
            memory_limit,
            f"learned saliency on draws of {largest:,} points",
            "build the metric on fewer points a draw",
        )
        union = np.unique(np.concatenate(chosen))
        turned, up = self.turned(shape, up)
        lap("draws")
        raw = raw_features(turned, union, self.features)
        lap("raw_inputs")
        vectors = []
        scale_as = self.training_points if self.scale_as_training else None
        with (
            progress_bar(len(chosen), "draws", progress, unit="draw") as bar,
            _torch_threads(INFERENCE_THREADS),
        ):
            for ids in chosen:
                # the Perron vector: non-negative up to rounding; sign fixed by the solver;
                # the metric is freed before the next draw's is built
                metric = self._metric32(raw[np.searchsorted(union, ids)], scale_as)
                lap("metric")
                vectors.append(np.clip(draw_vector(metric), 0.0, None))
                del metric
                lap("eigenvector")
                bar.update(1)
        normalised = normalising_frame(shape).apply(shape.vertices)
        values = carry_draws(normalised, chosen, vectors, self.interpolation_width)
        lap("carry")
        return LearnedSaliency(
            values, chosen, vectors, sweeps if len(chosen) > 1 else 1, up, layout, timings
        )

    def save(self, folder: str | os.PathLike, extra_config: dict | None = None) -> Path:

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        config = {
            "format": FORMAT,
            "version": VERSION,
            "features": self.features.to_json(),
            "network": self.network.to_json(),
            "inference": {
                "layout": self.layout,
                "up": self.shape_up,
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


def load_model(model: str | os.PathLike | None = None, up: str | None = None) -> LearnedMetric:
    """The learned metric in folder ``model`` (``learn train``'s), or the bundled one when
    ``model`` is None or ``"default"``; read once a process (``models.cached``) and reading
    shapes as ``up``-up (None: the model's recorded up axis; ``LearnedMetric.with_up``).

    >>> learned = load_model()                                # doctest: +SKIP
    """
    from shapemetric import models

    try:
        import torch  # noqa: F401
    except ImportError:
        raise InvalidInputError(
            "the learned metric needs torch: pip install 'shapemetric[torch]'"
        ) from None
    folder = models.resolve(model, "learned", "a model folder (shapemetric learn train)")
    return models.cached(folder, read_model).with_up(up)


def read_model(folder: str | os.PathLike) -> LearnedMetric:
    """Read a model directory written by ``learn train`` (or ``LearnedMetric.save``), every
    time (``load_model`` reads each once)."""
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
