"""Measures of saliency maps: Gini index and Lorenz curve, ROC AUC, LCC, NSS, AUC over blur
scales and roughness. A leaf below the jobs: the saliency methods, training and the
evaluation all use it.

Names are imported on first use, so that one light module of this package does not pull in
its heavy siblings.
"""

from shapemetric._lazy import lazy_names

#: public name -> submodule that defines it
_NAMES = {
    "BlurCurve": "maps",
    "auc_blur_curve": "maps",
    "auc_blur_curves": "maps",
    "gaussian_blur": "maps",
    "gini_index": "gini",
    "lcc": "maps",
    "lorenz_curve": "gini",
    "map_roughness": "roughness",
    "nss": "maps",
    "roc_auc": "roc",
}

__getattr__, __dir__ = lazy_names(__name__, _NAMES)
__all__ = sorted(_NAMES)
