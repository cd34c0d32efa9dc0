"""Shape embeddings for matching: Laplacian eigenvectors of a mesh or of a metric (thesis §4.2.3).

Both embeddings solve the generalised eigenproblem ``K phi = lambda B phi`` for the ``m``
smallest non-zero eigenvalues, where ``K`` is a positive semi-definite Laplacian whose rows sum
to 0 (so the constant vector has eigenvalue 0 and is dropped) and ``B`` a diagonal inner
product (vertex areas, or the identity):

* ``spectral_embedding``: ``K`` the cotangent Laplacian, ``B`` the lumped mass (Rustamov 2007);
  the baseline spectral embedding.
* ``metric_embedding``: ``K = Delta[A]`` with ``A = (1 - theta) C + theta S`` (eq. 4.2):
  ``C`` the cotangent affinity (``cotangent_affinity``: the off-diagonal cotangent weights,
  ``C_ij = -L_ij``), ``S`` the salient affinity of a metric ``M`` (``salient_affinity``:
  ``1 - M`` with a zero diagonal) and ``Delta[X] = diag(X 1) - X`` the graph Laplacian. The
  thesis' constraint is ``E^T E = I`` (``mass=None``); with ``mass`` given and ``theta = 0``
  the result is exactly ``spectral_embedding`` of the same Laplacian.

Eigenvectors come from ``scipy.sparse.linalg.eigsh`` in shift-invert mode (a sparse LU for a
sparse ``K``, a Cholesky factor for a dense one). Each returned basis is ``B``-orthonormal and
``B``-orthogonal to the constants to rounding; each column's sign is fixed so that its entry of
largest magnitude is positive (the matcher does not rely on it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from shapemetric.errors import InvalidInputError
from shapemetric.matching.settings import (  # noqa: F401  (re-exported: their home here)
    DEFAULT_DIMENSION,
    DEFAULT_THETA,
    LARGE_MESH,
    REDUCED_SAMPLES,
    ZOOMOUT_DIMENSION,
)

#: nearest samples each vertex blends in the reduced basis
REDUCED_NEIGHBOURS = 6


@dataclass(frozen=True)
class Embedding:
    """``m`` eigenfunctions of a shape, with their eigenvalues and inner product.

    Attributes
    ----------
    basis : (n, m) float64
        Column k is the eigenvector of the k-th smallest non-zero eigenvalue;
        ``basis.T @ (mass[:, None] * basis) = I`` and ``basis.T @ mass = 0``.
    eigenvalues : (m,) float64
        Ascending, > 0 on a connected shape (1 / squared length units for a cotangent
        Laplacian with vertex areas).
    mass : (n,) float64
        The diagonal inner product: vertex areas, or ones for the Euclidean one.
    """

    basis: np.ndarray
    eigenvalues: np.ndarray
    mass: np.ndarray

    @property
    def n(self) -> int:
        return self.basis.shape[0]

    @property
    def m(self) -> int:
        return self.basis.shape[1]

    def truncated(self, k: int) -> Embedding:
        """The first ``k`` eigenfunctions."""
        if not 1 <= k <= self.m:
            raise InvalidInputError(f"cannot keep {k} of {self.m} eigenfunctions")
        return Embedding(self.basis[:, :k], self.eigenvalues[:k], self.mass)

    def project(self, values: np.ndarray) -> np.ndarray:
        """Coefficients (m, ...) of functions ``values`` (n, ...) in this basis."""
        values = np.asarray(values, dtype=np.float64)
        weights = self.mass.reshape((-1,) + (1,) * (values.ndim - 1))
        return self.basis.T @ (weights * values)


def _check_dimension(m: int, n: int) -> None:
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1:
        raise InvalidInputError(f"the embedding dimension m should be a positive integer, got {m}")
    if m + 2 > n:
        raise InvalidInputError(f"m = {m} eigenvectors need at least {m + 2} points, got {n}")


def _check_square(matrix, name: str):
    if not (sp.issparse(matrix) or isinstance(matrix, np.ndarray)):
        matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
        raise InvalidInputError(f"{name} should be a square (n, n) matrix, shape is {matrix.shape}")
    data = matrix.data if sp.issparse(matrix) else matrix
    if not np.all(np.isfinite(data)):
        raise InvalidInputError(f"{name} has NaN or inf entries")
    if sp.issparse(matrix):
        asymmetry = abs(matrix - matrix.T).max() if matrix.nnz else 0.0
        scale = abs(matrix).max() if matrix.nnz else 0.0
    else:
        asymmetry = np.abs(matrix - matrix.T).max()
        scale = np.abs(matrix).max()
    if asymmetry > 1e-8 * max(scale, 1e-300):
        raise InvalidInputError(f"{name} is not symmetric (largest |X - X^T| is {asymmetry:.3g})")
    return sp.csr_matrix(matrix, dtype=np.float64) if sp.issparse(matrix) else matrix.astype(float)


def _check_mass(mass, n: int) -> np.ndarray:
    if mass is None:
        return np.ones(n)
    if sp.issparse(mass) or np.ndim(mass) == 2:  # a diagonal matrix
        if mass.shape != (n, n):
            raise InvalidInputError(f"mass should have shape ({n},), shape is {mass.shape}")
        mass = mass.diagonal()
    mass = np.asarray(mass, dtype=np.float64)
    if mass.shape != (n,):
        raise InvalidInputError(f"mass should have shape ({n},), shape is {mass.shape}")
    if not np.all(np.isfinite(mass)) or np.any(mass <= 0):
        raise InvalidInputError("mass should be finite and > 0 at every point")
    return mass


#: ARPACK's relative tolerance on the eigenvalues: shift-invert converges past it to
#: machine precision for the lowest ones anyway, in about half the time of asking for it
EIGEN_TOLERANCE = 1e-8


def _smallest_eigenpairs(K, mass: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` smallest eigenpairs of ``K v = w diag(mass) v``, K PSD (sparse or dense)."""
    n = K.shape[0]
    diagonal = K.diagonal() if sp.issparse(K) else np.diag(K)
    sigma = -1e-8 * max(float(np.mean(diagonal / mass)), 1e-300)  # makes K - sigma B definite
    B = sp.diags(mass)
    if sp.issparse(K):
        solve = sla.factorized(sp.csc_matrix(K - sigma * B))
    else:
        shifted = K.copy()
        shifted[np.diag_indices(n)] -= sigma * mass
        try:
            factor = scipy.linalg.cho_factor(shifted, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            raise InvalidInputError("the Laplacian is not positive semi-definite") from None

        def solve(b):
            return scipy.linalg.cho_solve(factor, b, check_finite=False)

    inverse = sla.LinearOperator((n, n), matvec=solve, dtype=np.float64)
    start = np.random.default_rng(0).standard_normal(n)
    values, vectors = sla.eigsh(
        K, k=k, M=B, sigma=sigma, which="LM", OPinv=inverse, v0=start, tol=EIGEN_TOLERANCE
    )
    order = np.argsort(values)
    return values[order], vectors[:, order]


def _laplacian_embedding(K, mass: np.ndarray, m: int) -> Embedding:
    """Drop the constant from the m + 1 smallest eigenvectors; orthonormalise exactly."""
    values, vectors = _smallest_eigenpairs(K, mass, m + 1)
    constant = np.ones(len(mass)) / np.sqrt(mass.sum())
    overlap = np.abs(vectors.T @ (mass * constant))
    drop = int(np.argmax(overlap))
    if overlap[drop] < 0.5:
        raise InvalidInputError(
            "the constant vector is not among the smallest eigenvectors (is the Laplacian's "
            "row sum 0?)"
        )
    keep = np.delete(np.arange(m + 1), drop)
    basis = vectors[:, keep]
    basis -= np.outer(constant, constant @ (mass[:, None] * basis))
    gram = basis.T @ (mass[:, None] * basis)
    basis = scipy.linalg.solve_triangular(np.linalg.cholesky(gram), basis.T, lower=True).T
    largest = np.argmax(np.abs(basis), axis=0)
    basis *= np.sign(basis[largest, np.arange(m)])
    eigenvalues = np.clip(values[keep], 0.0, None)
    return Embedding(np.ascontiguousarray(basis), eigenvalues, mass)


def spectral_embedding(laplacian, mass=None, m: int = DEFAULT_DIMENSION) -> Embedding:
    """Laplacian eigenvectors: ``L phi = lambda M phi``, constant dropped, M-orthonormal.

    Parameters
    ----------
    laplacian : (n, n) sparse or dense
        Symmetric positive semi-definite, rows summing to 0 (e.g. ``surface_laplacian``).
    mass : (n,) float > 0, a diagonal (n, n) matrix, or None
        Lumped vertex areas (squared length units); None for the identity.
    m : int
        Number of eigenvectors kept, after dropping the constant.
    """
    K = _check_square(laplacian, "the Laplacian")
    _check_dimension(m, K.shape[0])
    return _laplacian_embedding(K, _check_mass(mass, K.shape[0]), m)


def mesh_embedding(vertices, faces=None, m: int = DEFAULT_DIMENSION) -> Embedding:
    """``spectral_embedding`` of a mesh's cotangent Laplacian and vertex areas.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (F, 3) int or None
        None for a point cloud (``surface_laplacian``'s point-cloud Laplacian).
    """
    from shapemetric.mesh.curvature import surface_laplacian
    from shapemetric.mesh.validate import validate_shape

    shape = validate_shape(vertices, faces)
    if shape.unreferenced.any():
        raise InvalidInputError(
            f"{int(shape.unreferenced.sum())} vertices are used by no face; remove them first"
        )
    laplacian, mass = surface_laplacian(shape.vertices, shape.faces)
    if np.any(mass <= 0):
        raise InvalidInputError("the mesh has vertices of zero area")
    _check_dimension(m, len(mass))
    return _laplacian_embedding(laplacian, mass, m)


def cotangent_affinity(laplacian) -> sp.csr_matrix:
    """``C``: the cotangent weights ``C_ij = -L_ij`` off the diagonal, 0 on it; (n, n) sparse."""
    L = _check_square(laplacian, "the Laplacian")
    C = sp.csr_matrix(sp.diags(L.diagonal()) - L)
    C.eliminate_zeros()
    if C.nnz and C.data.min() < -1e-12 * abs(C.data).max():
        raise InvalidInputError("the Laplacian has positive off-diagonal weights")
    C.data = np.clip(C.data, 0.0, None)
    return C


def salient_affinity(metric) -> np.ndarray:
    """``S``: ``1 - M`` with a zero diagonal, for a metric ``M`` with entries in [0, 1] (§4.2.3).

    Parameters
    ----------
    metric : (n, n) float
        Symmetric distances in [0, 1] (the learned, soft-thresholded metric); its diagonal is
        ignored.

    Returns
    -------
    (n, n) float64, dense, non-negative
    """
    M = _check_square(metric, "the metric")
    M = M.toarray() if sp.issparse(M) else M
    off = ~np.eye(len(M), dtype=bool)
    if M[off].min(initial=0.0) < 0 or M[off].max(initial=0.0) > 1:
        raise InvalidInputError(
            f"the metric's entries should lie in [0, 1] so that 1 - M is an affinity, found "
            f"[{M[off].min():.3g}, {M[off].max():.3g}]"
        )
    S = 1.0 - M
    np.fill_diagonal(S, 0.0)
    return S


def graph_laplacian(affinity):
    """``Delta[A] = diag(A 1) - A`` of a symmetric non-negative affinity, its diagonal ignored."""
    A = _check_square(affinity, "the affinity")
    if sp.issparse(A):
        A = sp.csr_matrix(A - sp.diags(A.diagonal()))
        A.eliminate_zeros()
        if A.nnz and A.data.min() < 0:
            raise InvalidInputError("the affinity has negative entries")
        return sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A
    A = A.copy()
    np.fill_diagonal(A, 0.0)
    if A.min() < 0:
        raise InvalidInputError("the affinity has negative entries")
    K = -A
    K[np.diag_indices(len(A))] = A.sum(axis=1)
    return K


def metric_embedding(
    C,
    S=None,
    theta: float = DEFAULT_THETA,
    m: int = DEFAULT_DIMENSION,
    mass=None,
) -> Embedding:
    """Eigenvectors of ``Delta[(1 - theta) C + theta S]`` (eq. 4.2), constant dropped.

    Parameters
    ----------
    C : (n, n) sparse or dense, >= 0
        Cotangent affinity (``cotangent_affinity`` of the shape's Laplacian).
    S : (n, n) dense or sparse, >= 0, or None
        Salient affinity (``salient_affinity`` of the learned metric); may be None when
        ``theta == 0``.
    theta : float in [0, 1]
        0 gives the spectral embedding of ``C``; the thesis uses 0.1.
    m : int
        Number of eigenvectors kept, after dropping the constant.
    mass : (n,) float > 0 or None
        The inner product; None for ``E^T E = I`` as in eq. 4.2c.

    Notes
    -----
    ``C`` (about 6 cotangent weights of order 1 per row) and a dense ``S`` (n entries in
    [0, 1] per row) are used as given, as in the thesis; their relative scale is the caller's
    (a learned metric's) business.
    """
    theta = float(theta)
    if not 0.0 <= theta <= 1.0:
        raise InvalidInputError(f"theta should lie in [0, 1], got {theta}")
    C = _check_square(C, "C")
    n = C.shape[0]
    if theta > 0:
        if S is None:
            raise InvalidInputError("theta > 0 needs the salient affinity S")
        S = _check_square(S, "S")
        if S.shape != C.shape:
            raise InvalidInputError(f"C is {C.shape} but S is {S.shape}")
    _check_dimension(m, n)
    mass = _check_mass(mass, n)
    K = (1.0 - theta) * graph_laplacian(C)
    if theta > 0:
        K_s = theta * graph_laplacian(S)
        if sp.issparse(K) and sp.issparse(K_s):
            K = K + K_s
        else:
            K = (K.toarray() if sp.issparse(K) else K) + (
                K_s.toarray() if sp.issparse(K_s) else K_s
            )
    return _laplacian_embedding(K, mass, m)


def spread_sample(points, size: int, pool: int = 20) -> np.ndarray:
    """(min(size, n),) ids of points spread over a shape: farthest-point order from point 0.

    Every prefix of the order is itself spread out, and the same points give the same ids.
    Above ``pool * size`` points the farthest points are taken among an evenly spaced subset
    of that many.

    Parameters
    ----------
    points : (n, d) float
        Vertex positions (any units) or embedding rows.
    size : int
    pool : int
        Candidates per sample point.
    """
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    ids = np.arange(n)
    if n > pool * size:
        ids = np.unique(np.linspace(0, n - 1, pool * size).astype(np.int64))
    # one coordinate at a time into preallocated buffers: a third of the time of a
    # (n, d) difference per step, and the same sums in the same order
    columns = [np.ascontiguousarray(column) for column in points[ids].T]
    size = min(size, len(ids))
    out = np.empty(size, dtype=np.int64)
    out[0] = 0
    distance, square, step = (np.empty(len(ids)) for _ in range(3))

    def squared_distances_to(i: int, into: np.ndarray) -> None:
        into[:] = 0.0
        for column in columns:
            np.subtract(column, column[i], out=step)
            np.multiply(step, step, out=step)
            np.add(into, step, out=into)

    squared_distances_to(0, distance)
    for i in range(1, size):
        out[i] = int(np.argmax(distance))
        squared_distances_to(out[i], square)
        np.minimum(distance, square, out=distance)
    return ids[out]


def reduced_basis(vertices: np.ndarray, samples: int) -> tuple[np.ndarray, sp.csr_matrix]:
    """(chosen, P): ``samples`` vertex ids spread over a mesh (``spread_sample``) and the
    (n, samples) sparse blend ``P`` in which every vertex mixes its ``REDUCED_NEIGHBOURS``
    nearest samples (weights ``(1 - d / d_next)^2``, rows summing to 1, so constants stay in
    the span)."""
    from scipy.spatial import cKDTree

    n = len(vertices)
    chosen = spread_sample(vertices, samples, pool=4)
    distance, nearest = cKDTree(vertices[chosen]).query(vertices, k=REDUCED_NEIGHBOURS + 1)
    reach = np.maximum(distance[:, -1:], 1e-300)
    weights = (1.0 - distance[:, :-1] / reach) ** 2
    weights /= weights.sum(axis=1, keepdims=True)
    P = sp.csr_matrix(
        (
            weights.ravel(),
            nearest[:, :-1].ravel(),
            np.arange(0, n * REDUCED_NEIGHBOURS + 1, REDUCED_NEIGHBOURS),
        ),
        shape=(n, len(chosen)),
    )
    return chosen, P


def ritz_embedding(apply_K, reduced_K, P: sp.csr_matrix, mass: np.ndarray, m: int) -> Embedding:
    """The m-eigenvector ``Embedding`` of an (n, n) operator K (PSD, constants in its null
    space) with the lumped ``mass``, through the reduced basis ``P`` (``reduced_basis``).

    ``reduced_K``: ``P^T K P``, (s, s) sparse or dense; ``apply_K``: X (n, k) -> K X. The
    reduced problem with mass ``P^T mass`` gives m + 1 eigenvectors; their span ``P Phi_r``
    is then solved exactly against K and the full mass (an (m + 1)-square problem), the
    constant dropped, mass-orthonormal, each column's largest entry positive."""
    n = P.shape[0]
    reduced_mass = P.T @ mass
    if sp.issparse(reduced_K):
        reduced_K = sp.csr_matrix(reduced_K)
    else:
        reduced_K = (np.asarray(reduced_K) + np.asarray(reduced_K).T) / 2
    _, reduced = _smallest_eigenpairs(reduced_K, reduced_mass, m + 1)
    span = P @ reduced  # (n, m + 1)
    stiffness = span.T @ apply_K(span)
    gram = span.T @ (mass[:, None] * span)
    values, coefficients = scipy.linalg.eigh((stiffness + stiffness.T) / 2, (gram + gram.T) / 2)
    basis = span @ coefficients[:, 1:]  # the smallest Ritz value is the constant's
    constant = np.ones(n) / np.sqrt(mass.sum())
    basis -= np.outer(constant, constant @ (mass[:, None] * basis))
    gram = basis.T @ (mass[:, None] * basis)
    basis = scipy.linalg.solve_triangular(np.linalg.cholesky(gram), basis.T, lower=True).T
    largest = np.argmax(np.abs(basis), axis=0)
    basis *= np.sign(basis[largest, np.arange(m)])
    return Embedding(np.ascontiguousarray(basis), np.clip(values[1:], 0.0, None), mass)


def reduced_mesh_embedding(
    vertices,
    faces,
    m: int = DEFAULT_DIMENSION,
    samples: int = REDUCED_SAMPLES,
) -> Embedding:
    """``mesh_embedding`` of a large mesh, from a reduced basis (Rayleigh-Ritz).

    ``samples`` vertices spread over the mesh blend into an (n, s) sparse ``P``
    (``reduced_basis``). The eigenproblem of ``P^T L P`` with the lumped mass ``P^T B 1``
    gives ``m + 1`` reduced eigenvectors; their span ``P Phi_r`` is then solved exactly
    against the full mesh's cotangent Laplacian ``L`` and vertex areas ``B``
    (``ritz_embedding``). The result has one row per vertex, like ``mesh_embedding``; its low
    eigenfunctions match the full ones closely (the approach of Nasikun et al. 2018). The
    cost is about that of the full Laplacian plus an ``s``-vertex eigenproblem.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (F, 3) int
    m : int
        Eigenvectors kept, after dropping the constant.
    samples : int
        Size ``s`` of the reduced basis (all vertices when n is not larger: then this is
        ``mesh_embedding``).
    """
    from shapemetric.mesh.curvature import surface_laplacian
    from shapemetric.mesh.validate import validate_shape

    shape = validate_shape(vertices, faces)
    if shape.faces is None:
        raise InvalidInputError("a reduced mesh embedding needs (F, 3) triangle faces")
    if shape.unreferenced.any():
        raise InvalidInputError(
            f"{int(shape.unreferenced.sum())} vertices are used by no face; remove them first"
        )
    n = len(shape.vertices)
    if n <= samples:
        return mesh_embedding(shape.vertices, shape.faces, m=m)
    _check_dimension(m, samples)
    laplacian, mass = surface_laplacian(shape.vertices, shape.faces)
    if np.any(mass <= 0):
        raise InvalidInputError("the mesh has vertices of zero area")
    _, P = reduced_basis(shape.vertices, samples)
    return ritz_embedding(lambda X: laplacian @ X, P.T @ laplacian @ P, P, mass, m)
