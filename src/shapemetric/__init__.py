"""shapemetric: metric representations for shape analysis and synthesis.

A shape is represented as a symmetric N x N metric relating every pair of its points;
each job reads the answer off an eigen-structure of that metric (S. Hu, 2020).

The names below are imported on first use, so that ``import shapemetric`` (and the command
line's start-up) costs nothing until a job is used.
"""

from shapemetric._lazy import lazy_names

__version__ = "0.1.0"

#: public name -> submodule that defines it
_NAMES = {
    "InvalidInputError": "errors",
    "SaliencyParameters": "saliency.parameters",
    "SaliencyResult": "saliency.sparse_metric",
    "compute_saliency": "saliency.sparse_metric",
    "Shape": "mesh.validate",
    "load_shape": "mesh.io",
    "validate_shape": "mesh.validate",
}

__getattr__, __dir__ = lazy_names(__name__, _NAMES)
__all__ = sorted(_NAMES)
