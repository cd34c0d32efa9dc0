"""Measures of saliency maps: Gini index and Lorenz curve, ROC AUC, LCC, NSS and AUC over blur
scales. A leaf below the jobs: the saliency methods, training and the evaluation all use it."""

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
    "auc_blur_curve",
    "auc_blur_curves",
    "gaussian_blur",
    "gini_index",
    "lcc",
    "lorenz_curve",
    "nss",
    "roc_auc",
]
