"""A trained metric on disk, and its use on any shape: the metric among chosen vertices, saliency.

A model directory holds ``config.json`` (format, version, feature and network settings, the
constants of its optional input channels, the inference interpolation width, the training
settings and data provenance), ``model.pt`` (the network's weights), and, from
training, ``checkpoint.pt`` (weights, optimiser, step, RNG states) and ``losses.csv``.

At inference the metric is built on ``points`` vertices of the shape (2,000 by default, a
seeded random choice; all vertices when fewer) and the saliency at the other vertices is
carried from them by Gaussian interpolation in the normalising frame, as in chapter 3.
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

FORMAT = "shapemetric-learned-metric"
VERSION = 1
CONFIG = "config.json"
WEIGHTS = "model.pt"

#: points the metric is built on at inference
INFERENCE_POINTS = 2000
#: width of the Gaussian that carries point saliency to vertices, normalised units; chosen on
#: the training gaze shapes (docs/decisions.md, "Interpolation width")
SIGMA = 0.015


@dataclass(frozen=True)
class NetworkSettings:
    """hidden, layers: embedding width and depth; embedding: ``model.EMBEDDINGS``;
    threshold: whether eq. 4.5's threshold is learned."""

    hidden: int = 256
    layers: int = 3
    embedding: str = "rnn"
    threshold: bool = True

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
    )


class LearnedMetric:
    """A metric network with the settings of its inputs."""

    def __init__(self, features: FeatureSettings, network: NetworkSettings, net, config=None):
        self.features = features
        self.network = network
        self.net = net
        self.config = config or {}

    @property
    def interpolation_width(self) -> float:
        """Width of the Gaussian that carries point saliency to vertices (normalised units):
        the model's recorded one, else ``SIGMA`` (models saved before it was recorded)."""
        return float(self.config.get("inference", {}).get("interpolation_width", SIGMA))

    def metric_at(self, shape: Shape, ids: np.ndarray) -> np.ndarray:
        """(n, n) float64 learned metric M among vertices ``ids`` of ``shape``."""
        import torch

        raw = raw_features(shape, ids, self.features)
        with torch.no_grad():
            steps = scale_steps(torch.from_numpy(raw), self.features)
            # float32 rounding can leave the largest entry a hair above 1
            return np.clip(self.net(steps).double().numpy(), 0.0, 1.0)

    def inference_points(self, shape: Shape, points: int, seed: int) -> np.ndarray:
        """(n,) sorted vertex ids the metric is built on: a seeded choice of ``points``
        vertices used by a face (any point of a cloud), or all of them when fewer."""
        if shape.faces is not None:
            candidates = np.flatnonzero(~shape.unreferenced)
        else:
            candidates = np.arange(len(shape.vertices))
        if points >= len(candidates):
            return candidates
        rng = np.random.default_rng(seed)
        return np.sort(rng.choice(candidates, points, replace=False))

    def saliency(self, shape: Shape, points: int = INFERENCE_POINTS, seed: int = 0):
        """Per-vertex saliency in [0, 1] (max 1) and the per-point details.

        Returns
        -------
        values : (V,) float64
        ids : (n,) int, the vertices the metric was built on.
        point_values : (n,) float64, the principal eigenvector there (unit length).
        metric : (n, n) float64
        """
        from shapemetric.metric.truncated_power import principal_eigenpair

        if points < 4:
            raise InvalidInputError(f"points should be >= 4, is {points}")
        ids = self.inference_points(shape, points, seed)
        metric = self.metric_at(shape, ids)
        # the Perron vector: non-negative up to rounding, sign fixed by principal_eigenpair
        v = np.clip(principal_eigenpair(metric).vector, 0.0, None)
        normalised = normalising_frame(shape).apply(shape.vertices)
        values = gaussian_interpolate(normalised[ids], v, normalised, self.interpolation_width)
        peak = values.max()
        return (values / peak if peak > 0 else values), ids, v, metric

    def save(self, folder: str | os.PathLike, extra_config: dict | None = None) -> Path:

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        config = {
            "format": FORMAT,
            "version": VERSION,
            "features": self.features.to_json(),
            "network": self.network.to_json(),
            "inference": {"interpolation_width": self.interpolation_width},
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
    net = build_network(features, network)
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
