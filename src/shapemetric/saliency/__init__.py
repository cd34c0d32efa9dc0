"""Mesh saliency (thesis chapter 3): the sparse-metric method, baselines and the learned one
behind one call, well-separated feature points, and the views that show the most saliency.

    from shapemetric import load_shape
    from shapemetric.saliency import saliency_map, feature_points
    shape = load_shape("src/shapemetric/data/bunny.ply")
    values = saliency_map(shape, "ours").values

Names are imported on first use, so that one light module of this package does not pull in
its heavy siblings.
"""

from shapemetric._lazy import lazy_names

#: public name -> submodule that defines it
_NAMES = {
    "BestViews": "viewpoint",
    "FeaturePoints": "features",
    "METHODS": "parameters",
    "SaliencyMap": "methods",
    "SaliencyParameters": "parameters",
    "SaliencyResult": "sparse_metric",
    "SimplifiedMesh": "simplify",
    "View": "viewpoint",
    "best_views": "viewpoint",
    "compute_saliency": "sparse_metric",
    "feature_points": "features",
    "saliency_map": "methods",
    "saliency_weights": "simplify",
    "simplify_mesh": "simplify",
    "simplify_shape": "simplify",
}

__getattr__, __dir__ = lazy_names(__name__, _NAMES)
__all__ = sorted(_NAMES)
