"""The up axis of a shape, for the learned metric's inputs that follow the input axes.

The ``height``, ``normal`` and ``visibility`` inputs (``learned.features``) are not rotation
invariant: a model learns them in the frame of its training data, where one input axis points
up (``FeatureSettings.up_axis``, the positive axis; y for the gaze and FAUST data). A shape
given with another up axis is turned before its inputs are computed, by the least rotation
that takes its up direction onto the model's (a quarter turn about the axis perpendicular to
both, or a half turn about the first other axis when they are opposite), so that the
shape's heading is kept; the vertices keep their order, so a map of the turned shape is a
map of the given one. The rotation is a signed permutation of the axes: the normalising frame
and so the rotation-invariant inputs are unchanged by it.

``auto_up`` guesses the up axis among the six signed input axes, for a user who does not know
it (``AUTO``): the axis along which the surface puts most of its area near one end of its
extent (a base), that end being down. It is a weak cue: on the 34 training gaze shapes (all
y-up) it picks +y for 18 and the y axis for 24 (docs/decisions/up-axis.md), so the default
stays the model's assumption and ``auto`` is asked for.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.validate import Shape

#: the signed input axes an up direction may be, by name
AXES = ("x", "y", "z", "-x", "-y", "-z")
#: the option value that asks ``auto_up`` to choose
AUTO = "auto"
#: the slab at each end of a shape's extent along an axis whose share of the surface area
#: ``auto_up`` compares, as a fraction of the extent; chosen on the training gaze shapes
#: (docs/decisions/up-axis.md)
BASE_SLAB = 0.02


def check_up(up: str) -> str:
    """``up`` lower-cased if it is one of ``AXES`` or ``AUTO``, else InvalidInputError."""
    text = str(up).strip().lower()
    if text.startswith("+"):
        text = text[1:]
    if text not in AXES and text != AUTO:
        raise InvalidInputError(f"up axis should be one of {', '.join(AXES)} or {AUTO}, is {up!r}")
    return text


def axis_name(axis: int) -> str:
    """The name in ``AXES`` of the positive input axis ``axis`` (0, 1 or 2)."""
    return AXES[axis]


def direction(up: str) -> np.ndarray:
    """(3,) float unit vector of a signed axis name of ``AXES``."""
    name = check_up(up)
    if name == AUTO:
        raise InvalidInputError("'auto' is not a direction; call auto_up first")
    vector = np.zeros(3)
    vector[AXES.index(name) % 3] = -1.0 if name.startswith("-") else 1.0
    return vector


def up_rotation(up: str, to: str) -> np.ndarray:
    """(3, 3) proper rotation R (a signed permutation) with R @ direction(up) =
    direction(to): the identity when they agree, a quarter turn about their cross product
    when they are perpendicular, and a half turn about the first input axis perpendicular
    to both when they are opposite."""
    a, b = direction(up), direction(to)
    if np.allclose(a, b):
        return np.eye(3)
    if np.allclose(a, -b):
        k = np.zeros(3)
        k[next(i for i in range(3) if a[i] == 0)] = 1.0
        return 2.0 * np.outer(k, k) - np.eye(3)  # half turn about k
    k = np.cross(a, b)  # unit: a and b are perpendicular unit axes
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    # Rodrigues' formula at 90 degrees: cos 90 = 0 leaves k k' + [k]x
    return np.outer(k, k) + cross


def reoriented(shape: Shape, up: str, to: str) -> Shape:
    """``shape`` turned by ``up_rotation(up, to)`` (a copy; the same shape when they agree).

    Parameters
    ----------
    shape : Shape, input units.
    up : the shape's up direction, one of ``AXES``.
    to : the up direction wanted, one of ``AXES``.

    Returns
    -------
    Shape with (V, 3) vertices v @ R.T, the same faces, in the same order.
    """
    rotation = up_rotation(up, to)
    if np.array_equal(rotation, np.eye(3)):
        return shape
    return dataclasses.replace(shape, vertices=shape.vertices @ rotation.T)


def _areas(shape: Shape) -> np.ndarray:
    """(V,) surface area around each vertex (a third of its faces'; 1 a point of a cloud)."""
    if shape.faces is None:
        return np.ones(len(shape.vertices))
    v, f = shape.vertices, shape.faces
    face = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return np.bincount(f.ravel(), weights=np.repeat(face / 3.0, 3), minlength=len(v))


def up_scores(shape: Shape, slab: float = BASE_SLAB) -> np.ndarray:
    """(6,) float score of each signed axis of ``AXES`` being up: the share of the surface
    area within ``slab`` of the extent from the low end along it, less the share near the
    high end (a base is down). Opposite axes score opposite values; the score is unchanged
    by scale and moves with the axes under a signed permutation."""
    weights = _areas(shape)
    weights = np.where(shape.unreferenced, 0.0, weights)
    weights = weights / max(weights.sum(), 1e-300)
    points = shape.vertices
    lo, hi = points.min(axis=0), points.max(axis=0)
    reach = slab * np.maximum(hi - lo, 1e-300)
    near_low = weights @ (points <= lo + reach)
    near_high = weights @ (points >= hi - reach)
    positive = near_low - near_high
    return np.concatenate([positive, -positive])


def auto_up(shape: Shape) -> str:
    """The signed input axis of ``AXES`` that ``up_scores`` rates highest (ties: the first
    in ``AXES``)."""
    return AXES[int(np.argmax(up_scores(shape)))]


def resolve_up(shape: Shape, up: str) -> str:
    """``up`` as a signed axis name: checked, and chosen by ``auto_up`` when it is ``AUTO``."""
    name = check_up(up)
    return auto_up(shape) if name == AUTO else name
