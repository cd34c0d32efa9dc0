"""Sparse metric-based mesh saliency (thesis chapter 3, §3.2).

Pipeline: normalise -> area-weighted samples -> Gaussian distance field -> multi-scale
SH descriptors F -> metric M = sum_tau M^tau (matrix-free) -> sparse principal
eigenvector by the truncated power method -> Gaussian interpolation to the vertices.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from threadpoolctl import threadpool_limits

from shapemetric.measures.gini import gini_index
from shapemetric.mesh.descriptors import shell_descriptors
from shapemetric.mesh.distance_field import gaussian_distance_field
from shapemetric.mesh.interpolate import gaussian_interpolate
from shapemetric.mesh.normalise import Frame, normalising_frame
from shapemetric.mesh.sampling import sample_surface
from shapemetric.mesh.validate import Shape, validate_shape
from shapemetric.metric import SquaredDistanceMetric, truncated_power_method
from shapemetric.progress import progress_bar
from shapemetric.saliency.parameters import (
    EDGE_VOXELS,
    GRID,
    LEAST_GRID,
    SaliencyParameters,
)


@dataclass(frozen=True)
class SaliencyResult:
    """Saliency of one shape.

    Attributes
    ----------
    vertex_saliency : (V,) float64
        One value per input vertex, in input order, scaled so the largest is 1.
    sample_points : (N, 3) float64
        The surface samples, input units.
    sample_saliency : (N,) float64
        The sparse eigenvector: non-negative, unit norm, at most mu N non-zeros.
    objective : float
        phi' M phi, the rarity of eq. 3.1 at the solution.
    iterations : int
        Truncated power iterations.
    converged : bool
    timings : dict
        Seconds for ``descriptors`` (Table 3.3 A), ``saliency`` (B), ``interpolation`` (C)
        and ``total``.
    dropped_faces : int
        Degenerate input faces left out.
    unreferenced_vertices : int
        Vertices used by no face: left out of sampling, given the interpolated value at
        their position.
    parameters : SaliencyParameters
        The settings used, ``grid`` as chosen for this shape.
    """

    vertex_saliency: np.ndarray
    sample_points: np.ndarray
    sample_saliency: np.ndarray
    objective: float
    iterations: int
    converged: bool
    timings: dict = field(repr=False)
    dropped_faces: int
    unreferenced_vertices: int
    parameters: SaliencyParameters

    @property
    def gini(self) -> float:
        """Gini index of the vertex map (0 uniform, near 1 concentrated)."""
        return gini_index(self.vertex_saliency)

    def summary(self) -> dict:
        """JSON-ready numbers about the run."""
        return {
            "n_vertices": int(self.vertex_saliency.size),
            "n_samples": int(self.sample_saliency.size),
            "grid": self.parameters.grid,
            "gini": self.gini,
            "iterations": self.iterations,
            "converged": self.converged,
            "support": int(np.count_nonzero(self.sample_saliency)),
            "objective": self.objective,
            "dropped_faces": self.dropped_faces,
            "unreferenced_vertices": self.unreferenced_vertices,
            "timings": dict(self.timings),
        }


def _to_input_units(frame: Frame, points: np.ndarray) -> np.ndarray:
    return (points / frame.scale) @ frame.axes + frame.center


def compute_saliency(
    vertices,
    faces=None,
    parameters: SaliencyParameters | None = None,
    progress: bool = False,
    **overrides,
) -> SaliencyResult:
    """Sparse metric-based saliency of a triangle mesh or point cloud.

    Parameters
    ----------
    vertices : (V, 3) array_like of float, or a validated ``Shape`` (then faces is ignored).
    faces : (F, 3) array_like of int, optional; None for a point cloud.
    parameters : SaliencyParameters, optional
    progress : bool
        Show a progress bar on a terminal.
    **overrides
        Any ``SaliencyParameters`` field, e.g. ``n_samples=10000``.

    Returns
    -------
    SaliencyResult

    Examples
    --------
    >>> result = compute_saliency(V, F, n_samples=5000, seed=0)
    >>> result.vertex_saliency.shape == (len(V),)
    """
    if parameters is None:
        parameters = SaliencyParameters(**overrides)
    elif overrides:
        raise TypeError("pass either parameters or keyword overrides, not both")
    shape = vertices if isinstance(vertices, Shape) else validate_shape(vertices, faces)
    # numba's threads do the heavy lifting; BLAS threads spinning beside them between
    # calls cost more than the small matrix products they speed up (1.5 s -> 1.1 s)
    with threadpool_limits(limits=1, user_api="blas"):
        return _compute(shape, parameters, progress)


def field_grid(points: np.ndarray, faces: np.ndarray | None) -> int:
    """Distance-field voxels along the longest side for a shape (``SaliencyParameters.grid``
    None): ``GRID``, or fewer (not below ``LEAST_GRID``) where the mesh's median edge would
    span more than ``EDGE_VOXELS`` voxels of the box's longest side over the grid; a point
    cloud keeps ``GRID``.

    Parameters
    ----------
    points : (V, 3) float
    faces : (F, 3) int or None
    """
    if faces is None or len(faces) == 0:
        return GRID
    used = points[np.unique(faces)]
    side = float(np.max(used.max(axis=0) - used.min(axis=0)))
    edges = np.linalg.norm(points[faces] - points[np.roll(faces, 1, axis=1)], axis=2)
    edge = float(np.median(edges))
    if not edge > 0:
        return GRID
    return int(np.clip(np.ceil(EDGE_VOXELS * side / edge), LEAST_GRID, GRID))


def _compute(shape: Shape, p: SaliencyParameters, progress: bool) -> SaliencyResult:
    start = time.perf_counter()
    frame = normalising_frame(shape)
    normalised = frame.apply(shape.vertices)
    if p.grid is None:
        p = replace(p, grid=field_grid(normalised, shape.faces))
    samples = sample_surface(normalised, shape.faces, p.n_samples, p.seed)
    field_ = gaussian_distance_field(normalised, shape.faces, p.grid, margin=max(p.scales))
    with progress_bar(len(samples), "descriptors", progress) as bar:
        features = shell_descriptors(
            field_, samples, p.scales, p.shells, p.bands, p.sphere_density, progress=bar.update
        )
    del field_
    after_descriptors = time.perf_counter()

    metric = SquaredDistanceMetric(features)
    k = max(1, int(np.floor(p.sparsity * len(samples))))
    sparse = truncated_power_method(metric, k, continuation=p.continuation)
    after_saliency = time.perf_counter()

    values = gaussian_interpolate(samples, sparse.vector, normalised, p.sigma)
    peak = values.max()
    values = values / peak if peak > 0 else values
    end = time.perf_counter()

    return SaliencyResult(
        vertex_saliency=values,
        sample_points=_to_input_units(frame, samples),
        sample_saliency=sparse.vector,
        objective=sparse.objective,
        iterations=sparse.iterations,
        converged=sparse.converged,
        timings={
            "descriptors": after_descriptors - start,
            "saliency": after_saliency - after_descriptors,
            "interpolation": end - after_saliency,
            "total": end - start,
        },
        dropped_faces=shape.dropped_faces,
        unreferenced_vertices=int(shape.unreferenced.sum()),
        parameters=p,
    )
