"""The face prior of thesis §5.2.3: PCA of a collection's metrics and adaptive bandwidths.

Vectorisation. A symmetric (N, N) metric is stored as its upper triangle including the diagonal,
``N (N + 1) / 2`` values (2,346 for 68 landmarks), with every off-diagonal entry multiplied by
``sqrt(2)``. The Euclidean distance between two such vectors then equals the Frobenius distance
between the two metrics, so PCA and the mean-shift kernel of eq. 5.5 work with ``||M^i - M||_F``
as the thesis writes it, at half the size of the full matrix.

Bandwidths. Eq. 5.6 writes ``h_i = ||M^i - M^{gamma m}||^2``, a squared distance. We take
``h_i = ||M^i - M^{gamma m}||``, the distance itself: ``h_i`` divides a distance in the Gaussian
``exp(-||M^i - M||^2 / 2 h_i^2)``, so it must have the units of a distance. With the square the
exponent would change with the units of the coefficients and the kernel would get relatively
wider when the faces are closer together; with the distance, mean-shift commutes with a uniform
scaling of the coefficient space (tested), as adaptive mean-shift (Comaniciu and Meer, 2002)
requires.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.metric import projection_metric, validate_landmarks
from shapemetric.face.parts import N_LANDMARKS
from shapemetric.files import atomic_path, read_npz

GAMMAS: tuple[float, ...] = (0.005, 0.01, 0.02, 0.04, 0.08)
"""Neighbourhood fractions of the thesis' multi-scale mean-shift (§5.2.3)."""

N_FIXED = 2
"""Leading PCA coefficients (pose, expression) held fixed during beautification."""

VARIANCE_KEPT = 0.95
"""Fraction of the collection's metric variance the PCA keeps."""

FORMAT_KIND = "shapemetric.face.FacePrior"
FORMAT_VERSION = 1

_MIN_BANDWIDTH_RATIO = 1e-6
"""Bandwidths are floored at this fraction of their median (duplicate faces give h_i = 0)."""


def metric_to_vector(metric: np.ndarray) -> np.ndarray:
    """Vectorise symmetric metrics: upper triangle with the diagonal, off-diagonal x sqrt(2).

    Parameters
    ----------
    metric : (..., N, N) float
        Symmetric metrics (only the upper triangle is read).

    Returns
    -------
    (..., N (N + 1) / 2) float64, with ``||v(A) - v(B)|| = ||A - B||_F``.
    """
    metric = np.asarray(metric, dtype=np.float64)
    n = metric.shape[-1]
    rows, cols = np.triu_indices(n)
    scale = np.where(rows == cols, 1.0, np.sqrt(2.0))
    return metric[..., rows, cols] * scale


def vector_to_metric(vector: np.ndarray, n: int = N_LANDMARKS) -> np.ndarray:
    """Invert `metric_to_vector`.

    Parameters
    ----------
    vector : (..., n (n + 1) / 2) float
    n : int
        Size of the metric.

    Returns
    -------
    (..., n, n) float64, exactly symmetric.
    """
    vector = np.asarray(vector, dtype=np.float64)
    rows, cols = np.triu_indices(n)
    if vector.shape[-1] != rows.size:
        raise InvalidInputError(
            f"a vectorised {n} x {n} metric has {rows.size} entries, got {vector.shape[-1]}"
        )
    scale = np.where(rows == cols, 1.0, np.sqrt(0.5))
    out = np.zeros((*vector.shape[:-1], n, n))
    out[..., rows, cols] = vector * scale
    out[..., cols, rows] = vector * scale
    return out


def neighbour_count(gamma: float, m: int) -> int:
    """The rank ``k = round(gamma m)`` of the neighbour that sets a bandwidth, in [1, m - 1]."""
    return int(min(max(round(gamma * m), 1), m - 1))


def adaptive_bandwidths(samples: np.ndarray, gammas: Sequence[float] = GAMMAS) -> np.ndarray:
    """Adaptive bandwidths of eq. 5.6 as distances (see the module docstring).

    Parameters
    ----------
    samples : (m, d) float
        The collection's points in the space the mean-shift works in (coefficients 3..C).
    gammas : sequence of float in (0, 1)

    Returns
    -------
    (len(gammas), m) float64, ``h[g, i]`` the Euclidean distance (coefficient units) from sample
    i to its ``round(gammas[g] m)``-th nearest other sample, floored at 1e-6 times its median.
    """
    samples = np.asarray(samples, dtype=np.float64)
    m = samples.shape[0]
    if m < 2:
        raise InvalidInputError(f"a face prior needs at least 2 faces, got {m}")
    for g in gammas:
        if not 0.0 < g < 1.0:
            raise InvalidInputError(f"gamma must be in (0, 1), got {g}")
    ks = [neighbour_count(g, m) for g in gammas]
    from scipy.spatial import cKDTree  # here: building a prior only (loading needs no scipy)

    # The first neighbour returned is the sample itself (distance 0), hence k + 1.
    dist, _ = cKDTree(samples).query(samples, k=max(ks) + 1)
    dist = np.asarray(dist).reshape(m, -1)
    h = np.stack([dist[:, k] for k in ks])
    median = np.median(h, axis=1, keepdims=True)
    if np.any(median <= 0.0):
        raise InvalidInputError("the faces of the collection are (nearly) all identical")
    return np.maximum(h, _MIN_BANDWIDTH_RATIO * median)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class FacePrior:
    """PCA of a face collection's projection metrics, with mean-shift bandwidths.

    A metric ``M`` has coefficients ``lambda = components @ (v(M) - mean)`` and is approximated
    by ``v(M) ~ mean + lambda @ components`` (eq. 5.4), ``v`` the Frobenius-preserving
    vectorisation of the module docstring; all quantities are dimensionless.

    Attributes
    ----------
    source : str
        Where the collection came from (free text, saved with the prior).
    n_landmarks : int
        N, the size of each metric.
    mean : (D,) float64
        Vectorised mean metric, ``D = N (N + 1) / 2``.
    components : (C, D) float64
        Orthonormal principal directions, by decreasing variance; C the smallest number that
        keeps `VARIANCE_KEPT` of the variance, and at least ``n_fixed + 1``.
    coefficients : (m, C) float64
        The coefficients of the m faces of the collection.
    explained_variance : (C,) float64
        Variance of each coefficient (divided by m - 1).
    total_variance : float
        Total variance of the collection's vectorised metrics (divided by m - 1).
    n_fixed : int
        Leading coefficients held fixed by beautification (2: pose and expression).
    gammas : tuple of float
        Neighbourhood fractions of the bandwidths.
    bandwidths : (len(gammas), m) float64
        ``h_i`` per gamma, a Frobenius distance in the space of coefficients ``n_fixed..C``.
    """

    source: str
    n_landmarks: int
    mean: np.ndarray
    components: np.ndarray
    coefficients: np.ndarray
    explained_variance: np.ndarray
    total_variance: float
    n_fixed: int
    gammas: tuple[float, ...]
    bandwidths: np.ndarray

    def __post_init__(self) -> None:
        for name in ("mean", "components", "coefficients", "explained_variance", "bandwidths"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        d = self.n_landmarks * (self.n_landmarks + 1) // 2
        c = self.components.shape[0]
        m = self.coefficients.shape[0]
        expected = {
            "mean": (d,),
            "components": (c, d),
            "coefficients": (m, c),
            "explained_variance": (c,),
            "bandwidths": (len(self.gammas), m),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise InvalidInputError(
                    f"face prior {name} should have shape {shape}, "
                    f"shape is {getattr(self, name).shape}"
                )
        if not 0 <= self.n_fixed < c:
            raise InvalidInputError(f"n_fixed must be in [0, {c}), got {self.n_fixed}")

    @property
    def n_components(self) -> int:
        """C, the number of principal components kept."""
        return self.components.shape[0]

    @property
    def n_faces(self) -> int:
        """m, the number of faces in the collection."""
        return self.coefficients.shape[0]

    @property
    def explained_variance_ratio(self) -> float:
        """Fraction of the collection's variance the C components keep (>= 0.95)."""
        return float(self.explained_variance.sum() / self.total_variance)

    def project(self, metric: np.ndarray) -> np.ndarray:
        """PCA coefficients of metrics.

        Parameters
        ----------
        metric : (..., N, N) float

        Returns
        -------
        (..., C) float64.
        """
        return (metric_to_vector(metric) - self.mean) @ self.components.T

    def reconstruct(self, coefficients: np.ndarray) -> np.ndarray:
        """Metrics from coefficients, ``mean + sum_c lambda_c Gamma_c`` (eq. 5.4).

        Parameters
        ----------
        coefficients : (..., C) float

        Returns
        -------
        (..., N, N) float64, symmetric, rows summing to 1 (every component has zero row sums).
        """
        coefficients = np.asarray(coefficients, dtype=np.float64)
        return vector_to_metric(self.mean + coefficients @ self.components, self.n_landmarks)

    def component_metrics(self, coefficients: np.ndarray) -> np.ndarray:
        """The change of metric ``sum_c lambda_c Gamma_c`` for coefficient changes (no mean).

        Parameters
        ----------
        coefficients : (..., C) float

        Returns
        -------
        (..., N, N) float64, symmetric, rows summing to 0.
        """
        coefficients = np.asarray(coefficients, dtype=np.float64)
        return vector_to_metric(coefficients @ self.components, self.n_landmarks)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the prior as an ``.npz`` file, atomically (a temporary file, then a rename).

        The file holds ``kind`` and ``format_version`` so that `load` can reject other files.
        """
        with atomic_path(path) as temporary, open(temporary, "wb") as fh:
            np.savez(
                fh,
                kind=np.array(FORMAT_KIND),
                format_version=np.array(FORMAT_VERSION),
                source=np.array(self.source),
                n_landmarks=np.array(self.n_landmarks),
                mean=self.mean,
                components=self.components,
                coefficients=self.coefficients,
                explained_variance=self.explained_variance,
                total_variance=np.array(self.total_variance),
                n_fixed=np.array(self.n_fixed),
                gammas=np.array(self.gammas, dtype=np.float64),
                bandwidths=self.bandwidths,
            )

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> FacePrior:
        """Read a prior written by `save`.

        Raises
        ------
        InvalidInputError
            A missing or unreadable file, a file that is not a face prior, another format
            version, or missing or inconsistent arrays.
        """
        path = Path(path)
        arrays = read_npz(path, "face prior")
        if "kind" not in arrays:
            raise InvalidInputError(
                f"{path}: not a face prior file: an .npz archive of other arrays (no 'kind' entry)"
            )
        if str(arrays["kind"]) != FORMAT_KIND:
            raise InvalidInputError(
                f"{path}: not a face prior file: it holds {str(arrays['kind'])!r}, not "
                f"{FORMAT_KIND!r}"
            )
        try:
            version = int(arrays.get("format_version", -1))
        except (TypeError, ValueError):
            version = -1
        if version != FORMAT_VERSION:
            raise InvalidInputError(
                f"{path}: face prior format version {version}; this shapemetric reads version "
                f"{FORMAT_VERSION}: rebuild it with `shapemetric face build-prior`"
            )
        fields = (
            "source",
            "n_landmarks",
            "mean",
            "components",
            "coefficients",
            "explained_variance",
            "total_variance",
            "n_fixed",
            "gammas",
            "bandwidths",
        )
        missing = [f for f in fields if f not in arrays]
        if missing:
            raise InvalidInputError(f"{path}: face prior file lacks {', '.join(missing)}")
        numbers = ("mean", "components", "coefficients", "explained_variance", "bandwidths")
        if not all(np.all(np.isfinite(np.asarray(arrays[f], dtype=np.float64))) for f in numbers):
            raise InvalidInputError(f"{path}: the face prior holds NaN or inf values")
        gammas = np.asarray(arrays["gammas"], dtype=np.float64)
        if np.any(np.asarray(arrays["bandwidths"]) <= 0) or np.any((gammas <= 0) | (gammas >= 1)):
            raise InvalidInputError(f"{path}: the face prior's bandwidths or gammas are invalid")
        return cls(
            source=str(arrays["source"]),
            n_landmarks=int(arrays["n_landmarks"]),
            mean=arrays["mean"],
            components=arrays["components"],
            coefficients=arrays["coefficients"],
            explained_variance=arrays["explained_variance"],
            total_variance=float(arrays["total_variance"]),
            n_fixed=int(arrays["n_fixed"]),
            gammas=tuple(float(g) for g in arrays["gammas"]),
            bandwidths=arrays["bandwidths"],
        )


def _principal_components(
    centred: np.ndarray, variance_kept: float, n_fixed: int
) -> tuple[np.ndarray, np.ndarray, float]:
    """Leading principal directions of centred rows, via the (m, m) Gram matrix.

    The spectrum of the Gram matrix chooses C; `eigsh` finds its C leading eigenvectors U, and
    an SVD of the small (C, D) matrix ``U' X`` gives exactly orthonormal directions (much
    cheaper than an SVD of the (m, D) data when m ~ 1,000 and D = 2,346).

    Returns
    -------
    components : (C, D), variance : (C,) (divided by m - 1), total variance : float.
    """
    m = centred.shape[0]
    gram = centred @ centred.T
    spectrum = np.clip(np.linalg.eigvalsh(gram)[::-1], 0.0, None)
    total_ss = float(np.einsum("ij,ij->", centred, centred))
    # Metrics are dimensionless with a fixed size (trace 3), so an absolute threshold far above
    # rounding (about 1e-27 per face) and far below any real shape variation (about 1e-3) works.
    n_nonzero = int(np.sum(spectrum > 1e-18 * m))
    if n_nonzero < n_fixed + 1:
        raise InvalidInputError(
            f"the faces' metrics vary in {n_nonzero} direction(s); at least {n_fixed + 1} are "
            "needed (are they affine copies of each other?)"
        )
    ratio = np.cumsum(spectrum) / total_ss
    c = int(np.searchsorted(ratio, variance_kept * (1.0 - 1e-12)) + 1)
    c = min(max(c, n_fixed + 1), n_nonzero)
    if c < m - 1:
        from scipy.sparse.linalg import eigsh  # here: building a prior only

        _, u = eigsh(gram, k=c, which="LA", v0=np.ones(m))
    else:
        u = np.linalg.eigh(gram)[1][:, ::-1][:, :c]
    _, s, vt = np.linalg.svd(u.T @ centred, full_matrices=False)
    # Deterministic signs: each component's entry of largest magnitude is positive.
    vt *= np.sign(vt[np.arange(c), np.abs(vt).argmax(axis=1)])[:, None]
    return vt, s**2 / (m - 1), total_ss / (m - 1)


def build_prior(
    landmark_sets: Sequence[np.ndarray],
    source: str,
    *,
    variance_kept: float = VARIANCE_KEPT,
    n_fixed: int = N_FIXED,
    gammas: Sequence[float] = GAMMAS,
) -> FacePrior:
    """Build a `FacePrior` from a collection of faces' landmarks.

    Parameters
    ----------
    landmark_sets : sequence of (68, 2) array_like
        One face per entry, in any units (pixels); each must be a valid landmark set.
    source : str
        Free-text description of the collection, kept with the prior.
    variance_kept : float in (0, 1]
        Fraction of variance the PCA keeps (0.95, thesis).
    n_fixed : int
        Leading coefficients held fixed (2, thesis).
    gammas : sequence of float in (0, 1)
        Bandwidth neighbourhood fractions (thesis' five by default).

    Returns
    -------
    FacePrior

    Raises
    ------
    InvalidInputError
        Fewer than ``n_fixed + 2`` faces, a bad landmark set (its index is named), faces whose
        metrics vary in fewer than ``n_fixed + 1`` directions, or bad parameters.
    """
    if not 0.0 < variance_kept <= 1.0:
        raise InvalidInputError(f"variance_kept must be in (0, 1], got {variance_kept}")
    if n_fixed < 0:
        raise InvalidInputError(f"n_fixed must be >= 0, got {n_fixed}")
    if not isinstance(source, str):
        raise InvalidInputError(f"source must be a string, got {type(source).__name__}")
    m = len(landmark_sets)
    if m < n_fixed + 2:
        raise InvalidInputError(f"a face prior needs at least {n_fixed + 2} faces, got {m}")
    vectors = np.empty((m, N_LANDMARKS * (N_LANDMARKS + 1) // 2))
    for i, landmarks in enumerate(landmark_sets):
        try:
            p = validate_landmarks(landmarks, N_LANDMARKS)
        except InvalidInputError as exc:
            raise InvalidInputError(f"face {i}: {exc}") from None
        vectors[i] = metric_to_vector(projection_metric(p))
    mean = vectors.mean(axis=0)
    centred = vectors - mean
    components, variance, total = _principal_components(centred, variance_kept, n_fixed)
    coefficients = centred @ components.T
    bandwidths = adaptive_bandwidths(coefficients[:, n_fixed:], gammas)
    return FacePrior(
        source=source,
        n_landmarks=N_LANDMARKS,
        mean=mean,
        components=components,
        coefficients=coefficients,
        explained_variance=variance,
        total_variance=total,
        n_fixed=n_fixed,
        gammas=tuple(float(g) for g in gammas),
        bandwidths=bandwidths,
    )


def load_prior(prior: str | os.PathLike[str] | None = None) -> FacePrior:
    """The face prior in file or model folder ``prior`` (``face prior``'s, an exported model),
    or the bundled one when ``prior`` is None or ``"default"``; read once a process
    (``models.cached``).

    >>> prior = load_prior()                                  # doctest: +SKIP
    """
    from shapemetric import models

    path = models.resolve(prior, "face", "a face prior (shapemetric face prior)")
    if path.is_dir() and (path / "prior.npz").is_file():  # a model folder (bundled, exported)
        path = path / "prior.npz"
    return models.cached(path, FacePrior.load)
