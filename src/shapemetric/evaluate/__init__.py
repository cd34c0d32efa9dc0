"""Benchmark runners and interest-point measures; the map measures are re-exported from
``shapemetric.measures``."""

from shapemetric.evaluate.interest_points import (
    DetectionCurve,
    GroundTruth,
    approximate_diameter,
    detection_curve,
    euclidean_distance,
    ground_truth_points,
)
from shapemetric.measures.gini import gini_index, lorenz_curve
from shapemetric.measures.maps import (
    BlurCurve,
    auc_blur_curve,
    auc_blur_curves,
    gaussian_blur,
    lcc,
    nss,
)
from shapemetric.measures.roc import roc_auc

__all__ = [
    "BlurCurve",
    "DetectionCurve",
    "GroundTruth",
    "approximate_diameter",
    "auc_blur_curve",
    "auc_blur_curves",
    "detection_curve",
    "euclidean_distance",
    "gaussian_blur",
    "gini_index",
    "ground_truth_points",
    "lcc",
    "lorenz_curve",
    "nss",
    "roc_auc",
]
