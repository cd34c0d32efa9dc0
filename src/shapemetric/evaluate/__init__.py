"""Benchmark runners and interest-point measures; the map measures are re-exported from
``shapemetric.measures``.

Names are imported on first use, so that one light module of this package does not pull in
its heavy siblings.
"""

from shapemetric._lazy import lazy_names

#: public name -> submodule that defines it
_NAMES = {
    "BlurCurve": "shapemetric.measures.maps",
    "DetectionCurve": "interest_points",
    "GroundTruth": "interest_points",
    "approximate_diameter": "interest_points",
    "auc_blur_curve": "shapemetric.measures.maps",
    "auc_blur_curves": "shapemetric.measures.maps",
    "detection_curve": "interest_points",
    "euclidean_distance": "interest_points",
    "gaussian_blur": "shapemetric.measures.maps",
    "gini_index": "shapemetric.measures.gini",
    "ground_truth_points": "interest_points",
    "lcc": "shapemetric.measures.maps",
    "lorenz_curve": "shapemetric.measures.gini",
    "nss": "shapemetric.measures.maps",
    "roc_auc": "shapemetric.measures.roc",
}

__getattr__, __dir__ = lazy_names(__name__, _NAMES)
__all__ = sorted(_NAMES)
