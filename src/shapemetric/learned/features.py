"""Raw multi-scale inputs of the learned metric (thesis §4.4.1).

Every point gets the SH amplitudes of the shape's Gaussian distance field on 16 concentric
shells of equally increasing radii, the outermost one eighth of the shape's diameter, 16
bands each (the pipeline's ``mesh.descriptors.shell_descriptors``). Scale step tau of the RNN
sees the shells 1..tau (16 tau values), zero-padded to 256, so that the last step holds all
256 amplitudes; this is our reading of "we pad the raw features of each scale with zeros to
create a dimension of 256" (docs/decisions/learned-inputs.md).

The diameter is taken in the rotation-invariant normalising frame (radius 1, so a diameter of
2 and an outermost shell of 0.25). Optional channels, appended to every step, are *not*
rotation invariant: ``height`` (the input coordinate along ``up_axis``, rescaled to [0, 1]
over the shape), ``normal`` (the unit normal in input coordinates, 3 values) and
``visibility`` (whether the point sees out of the shape along each of the 14
``mesh.visibility.view_directions`` of the input axes, 0 or 1). ``openness``, the fraction
of ``OPENNESS_DIRECTIONS`` directions spread over the sphere that the point sees out along,
is counted in the normalising frame, so it is rotation invariant as the SH amplitudes are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.descriptors import shell_descriptors
from shapemetric.mesh.distance_field import gaussian_distance_field
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import Shape
from shapemetric.mesh.visibility import ray_visibility, sphere_directions, view_directions

#: optional input channels and their widths
EXTRA_CHANNELS = {"height": 1, "normal": 3, "visibility": 14, "openness": 1}

#: directions over the sphere that ``openness`` counts
OPENNESS_DIRECTIONS = 64

#: neighbours used to estimate a point-cloud normal
NORMAL_NEIGHBOURS = 12

#: where a visibility ray starts (voxels from its point) and the field value that blocks it
VISIBILITY_START = 3.0
VISIBILITY_THRESHOLD = 0.3


def channel_parameters(extra: tuple[str, ...]) -> dict:
    """Constants of the optional channels ``extra`` that ``FeatureSettings`` does not carry.
    Model configs and the pool cache key record them, so that a change here is refused by
    old models and rebuilds cached inputs instead of silently reusing them."""
    parameters = {}
    if "normal" in extra:
        parameters["normal_neighbours"] = NORMAL_NEIGHBOURS
    if "visibility" in extra or "openness" in extra:
        parameters["visibility_start"] = VISIBILITY_START
        parameters["visibility_threshold"] = VISIBILITY_THRESHOLD
    if "openness" in extra:
        parameters["openness_directions"] = OPENNESS_DIRECTIONS
    return parameters


@dataclass(frozen=True)
class FeatureSettings:
    """How the raw inputs are computed.

    Attributes
    ----------
    shells, bands : int
        Shells (= scale steps of the RNN) and SH bands per shell (thesis: 16 and 16).
    outer_radius : float
        Radius of the outermost shell, normalised units (0.25 = one eighth of the diameter 2).
    grid : int
        Distance-field voxels along the longest side.
    extra : tuple of str
        Optional channels from ``EXTRA_CHANNELS``, in this order.
    up_axis : int
        The input axis pointing up in the model's inputs (1: +y, as in the gaze and FAUST
        data): ``height`` is measured along it, and a shape with another up axis is turned
        onto it before its inputs are computed (``learned.up``, ``--up``).
    """

    shells: int = 16
    bands: int = 16
    outer_radius: float = 0.25
    grid: int = 128
    extra: tuple[str, ...] = ()
    up_axis: int = 1

    def __post_init__(self):
        object.__setattr__(self, "extra", tuple(self.extra))
        unknown = [e for e in self.extra if e not in EXTRA_CHANNELS]
        if unknown:
            raise InvalidInputError(
                f"unknown input channel {unknown[0]!r}; choose from {', '.join(EXTRA_CHANNELS)}"
            )
        if self.shells < 1 or self.bands < 1 or self.grid < 16:
            raise InvalidInputError("shells and bands should be >= 1 and grid >= 16")
        if not 0.0 < self.outer_radius <= 1.0:
            raise InvalidInputError(f"outer_radius should be in (0, 1], is {self.outer_radius}")
        if self.up_axis not in (0, 1, 2):
            raise InvalidInputError(f"up_axis should be 0, 1 or 2, is {self.up_axis}")

    @property
    def extra_width(self) -> int:
        return sum(EXTRA_CHANNELS[e] for e in self.extra)

    @property
    def step_width(self) -> int:
        """Width of one scale step's input: shells x bands, plus the extra channels."""
        return self.shells * self.bands + self.extra_width

    def to_json(self) -> dict:
        return {
            "shells": self.shells,
            "bands": self.bands,
            "outer_radius": self.outer_radius,
            "grid": self.grid,
            "extra": list(self.extra),
            "up_axis": self.up_axis,
        }


def _unit(rows: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(rows, axis=1, keepdims=True)
    return rows / np.where(length > 0, length, 1.0)


def point_normals(shape: Shape, ids: np.ndarray | None = None) -> np.ndarray:
    """(V, 3) unit normals, or (len(ids), 3) at vertices ``ids``: area-weighted face normals
    of a mesh; for a cloud, the least principal axis of each point's neighbourhood, pointing
    away from the centroid (computed at ``ids`` only)."""
    v = shape.vertices
    if shape.faces is not None:
        f = shape.faces
        face_normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        corners, weights = f.ravel(), np.repeat(face_normals, 3, axis=0)
        normals = _unit(
            np.stack(
                [np.bincount(corners, weights[:, i], minlength=len(v)) for i in range(3)], axis=1
            )
        )
        return normals if ids is None else normals[ids]
    at = v if ids is None else v[ids]
    k = min(NORMAL_NEIGHBOURS, len(v))
    _, neighbours = cKDTree(v).query(at, k=k)
    local = v[neighbours] - v[neighbours].mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", local, local))
    normals = vectors[:, :, 0]
    outward = np.einsum("ni,ni->n", normals, at - v.mean(axis=0)) < 0
    normals[outward] *= -1.0
    return _unit(normals)


def _seen(field, points: np.ndarray, directions: np.ndarray) -> np.ndarray:
    return ray_visibility(field, points, directions, VISIBILITY_START, VISIBILITY_THRESHOLD)


def raw_features(shape: Shape, points: np.ndarray, settings: FeatureSettings) -> np.ndarray:
    """Per-point raw inputs at chosen vertices of a shape.

    Parameters
    ----------
    shape : Shape (mesh or point cloud), input units.
    points : (N,) int
        Vertex ids at which to compute the inputs.
    settings : FeatureSettings

    Returns
    -------
    (N, shells * bands + extra) float32: the amplitudes ordered shell-major (inner shell
    first), then the extra channels. ``scale_steps`` turns this into the RNN's sequence.
    """
    ids = np.asarray(points, dtype=np.int64)
    if ids.ndim != 1 or ids.size == 0 or ids.min() < 0 or ids.max() >= len(shape.vertices):
        raise InvalidInputError("points should be a non-empty list of vertex ids of the shape")
    frame = normalising_frame(shape)
    normalised = frame.apply(shape.vertices)
    field = gaussian_distance_field(
        normalised, shape.faces, settings.grid, margin=settings.outer_radius
    )
    amplitudes = shell_descriptors(
        field, normalised[ids], (settings.outer_radius,), settings.shells, settings.bands
    )
    columns = [amplitudes.astype(np.float32)]
    for name in settings.extra:
        if name == "height":
            up = shape.vertices[:, settings.up_axis]
            span = max(float(np.ptp(up)), 1e-12)
            column = ((up[ids] - up.min()) / span)[:, None]
        elif name == "normal":
            column = point_normals(shape, ids)
        elif name == "visibility":
            # input-axis directions, turned into the normalising frame the field lives in
            column = _seen(field, normalised[ids], view_directions() @ frame.axes.T)
        else:
            seen = _seen(field, normalised[ids], sphere_directions(OPENNESS_DIRECTIONS))
            column = seen.mean(axis=1, keepdims=True)
        columns.append(np.asarray(column, dtype=np.float32))
    return np.concatenate(columns, axis=1)


def scale_steps(raw, settings: FeatureSettings):
    """(N, shells*bands + extra) raw inputs -> (shells, N, shells*bands + extra) sequence.

    Step tau (0-based) keeps the amplitudes of shells 0..tau, zeros elsewhere, and every
    extra channel. Works on numpy arrays and torch tensors alike.
    """
    width = settings.shells * settings.bands
    steps = []
    for tau in range(settings.shells):
        keep = (tau + 1) * settings.bands
        step = raw * 1.0
        step[:, keep:width] = 0.0
        steps.append(step)
    if hasattr(raw, "new_zeros"):
        import torch

        return torch.stack(steps)
    return np.stack(steps)
