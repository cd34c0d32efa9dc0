"""The recommended training recipe of the learned metric: every default of ``learn train``.

A light module (no numpy, no torch) so that the command line can show the defaults in its
help without importing the trainer. ``learned.training.train_model`` turns a recipe into a
model folder; the benchmarks and the command line both call it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

#: saliency targets per point: stored fixation times, salient labels, or the times smoothed
#: over the shape (``learned.data.gaze_target``)
TARGETS = ("fixation", "salient", "smoothed")
#: multi-scale embeddings (thesis Fig. 4.7): ours, and three MLP baselines (``learned.model``)
EMBEDDINGS = ("rnn", "mlp-single", "mlp-shared", "mlp-multiple")
#: what the pooled metric is divided by before the soft threshold
METRIC_SCALES = ("largest", "mean")
#: the recommended extra input channels (``learned.features.EXTRA_CHANNELS``)
RECOMMENDED_EXTRA = ("height", "normal", "visibility", "openness")
#: with ``metric_scale="mean"`` the threshold is in units of the mean pair distance, about 6
#: times smaller than the largest entry of a 500-point draw (median 6.4, 4.8-9.6, on 9
#: training gaze shapes): its default Adam rate is this much larger, so that it moves at the
#: same pace relative to the metric
MEAN_SCALE_THRESHOLD_PACE = 6.0
#: distance-field resolution of the training inputs
TRAINING_GRID = 192
#: torch threads of a training unless told otherwise: a fixed number, not the machine's cores,
#: since the weights depend on it (docs/decisions/reproducible-training.md)
TRAINING_THREADS = 2


@dataclass(frozen=True)
class Recipe:
    """Data sizes, network and schedule of one training run; the defaults are the recommended
    recipe (the one the reported model was trained with).

    Attributes
    ----------
    alpha, beta, gamma : float >= 0
        Weights of saliency fitting, saliency consistency and metric consistency (eq. 4.6).
    delta : float >= 0
        Weight of the matching term (``learned.model.matching_loss``) on FAUST pairs; 0 (the
        recommended recipe) leaves it out.
    steps : int
        Optimiser steps.
    points : int
        Points per shape and step.
    pool : int
        Points per shape whose inputs are computed once (>= ``points``).
    seed : int
        Seed of the pools, the network's initial weights and the steps.
    target : str
        Saliency target per point, one of ``TARGETS``.
    embedding : str
        Multi-scale embedding, one of ``EMBEDDINGS``.
    hidden : int
        Embedding width (the thesis: 256).
    threshold : bool
        Learn the soft threshold of eq. 4.5.
    metric_scale : str
        What the pooled metric is divided by before the threshold: ``"largest"`` entry or
        ``"mean"`` entry.
    extra : tuple of str
        Extra input channels (``learned.features.EXTRA_CHANNELS``); height, normal and
        visibility depend on the up axis, openness does not.
    optimiser : str
        ``"adam"`` or ``"sgd"`` (the thesis').
    learning_rate, threshold_learning_rate : float or None
        Rates of the weights and the threshold; None: 1e-3 for adam, 0.1 for sgd, and for the
        threshold the weights' rate for adam (``MEAN_SCALE_THRESHOLD_PACE`` times that with
        ``metric_scale="mean"``), 1e-4 for sgd.
    decays : int
        Times the rates are divided by 10, evenly spaced.
    up : str
        The training shapes' up axis (``learned.up.AXES``; y for the gaze and FAUST data):
        they are turned to the model's up (+y) before their inputs are computed, and the
        model records it as the up axis of a shape given without one.
    """

    alpha: float = 1.0
    beta: float = 0.02
    gamma: float = 0.02
    delta: float = 0.0
    steps: int = 1500
    points: int = 500
    pool: int = 3000
    seed: int = 0
    target: str = TARGETS[0]
    embedding: str = EMBEDDINGS[0]
    hidden: int = 128
    threshold: bool = True
    metric_scale: str = "largest"
    extra: tuple[str, ...] = RECOMMENDED_EXTRA
    optimiser: str = "adam"
    learning_rate: float | None = None
    threshold_learning_rate: float | None = None
    decays: int = 1
    up: str = "y"

    def __post_init__(self):
        from shapemetric.errors import InvalidInputError
        from shapemetric.learned.up import AUTO, AXES, check_up

        object.__setattr__(self, "extra", tuple(self.extra))
        if check_up(self.up) == AUTO:
            raise InvalidInputError(
                f"the training shapes' up axis should be one of {', '.join(AXES)}, is {AUTO!r}"
            )
        object.__setattr__(self, "up", check_up(self.up))
        checks = [
            (self.hidden >= 2, f"hidden should be >= 2, is {self.hidden}"),
            (self.pool >= self.points, f"pool ({self.pool}) should be >= points ({self.points})"),
            (self.target in TARGETS, f"target {self.target!r}: choose from {', '.join(TARGETS)}"),
            (
                self.embedding in EMBEDDINGS,
                f"embedding {self.embedding!r}: choose from {', '.join(EMBEDDINGS)}",
            ),
            (
                self.metric_scale in METRIC_SCALES,
                f"metric scale {self.metric_scale!r}: choose from {', '.join(METRIC_SCALES)}",
            ),
            (self.optimiser in ("sgd", "adam"), f"optimiser {self.optimiser!r}: sgd or adam"),
            (self.decays >= 0, f"decays should be >= 0, is {self.decays}"),
        ]
        for rate, name in (
            (self.learning_rate, "learning rate"),
            (self.threshold_learning_rate, "threshold learning rate"),
        ):
            checks.append((rate is None or rate > 0, f"{name} should be > 0, is {rate}"))
        for ok, message in checks:
            if not ok:
                raise InvalidInputError(message)

    @property
    def uses_matching(self) -> bool:
        """Whether the recipe needs a matching data set (beta, gamma or delta > 0)."""
        return self.beta > 0 or self.gamma > 0 or self.delta > 0

    @property
    def rates(self) -> tuple[float, float]:
        """(weights' rate, threshold's rate) with the defaults above filled in."""
        rate = self.learning_rate or (0.1 if self.optimiser == "sgd" else 1e-3)
        threshold = self.threshold_learning_rate
        if threshold is None:
            threshold = 1e-4 if self.optimiser == "sgd" else rate
            if self.metric_scale == "mean":
                threshold *= MEAN_SCALE_THRESHOLD_PACE
        return rate, threshold

    def with_(self, **changes) -> Recipe:
        """A copy with some fields changed (checked again)."""
        return replace(self, **changes)

    def to_json(self) -> dict:
        return {**asdict(self), "extra": list(self.extra)}
