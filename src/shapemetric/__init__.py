"""shapemetric: metric representations for shape analysis and synthesis.

A shape is represented as a symmetric N x N metric relating every pair of its points;
each job reads the answer off an eigen-structure of that metric (S. Hu, 2020).

The names below are imported on first use, so that ``import shapemetric`` (and the command
line's start-up) costs nothing until a job is used.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> module that defines it
_PUBLIC = {
    "InvalidInputError": "shapemetric.errors",
    "SaliencyParameters": "shapemetric.saliency.sparse_metric",
    "SaliencyResult": "shapemetric.saliency.sparse_metric",
    "compute_saliency": "shapemetric.saliency.sparse_metric",
    "Shape": "shapemetric.mesh.validate",
    "load_shape": "shapemetric.mesh.io",
    "validate_shape": "shapemetric.mesh.validate",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str):
    if name in _PUBLIC:
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'shapemetric' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_PUBLIC])
