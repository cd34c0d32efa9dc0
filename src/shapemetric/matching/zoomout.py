"""ZoomOut on a sample of two embedded shapes, and the matcher's sampled stages.

ZoomOut (Melzi et al. 2019) alternates a point map and its functional map, one size larger
each step. The matcher runs it on a sample (target ``rows`` onto source ``columns``) and
finishes on every vertex; ``Stages`` holds one pair's sample and sizes, the steps between
them, and the two measures its orientation stage compares candidates by
(``correspond``'s module notes, steps 2-5).
"""

from __future__ import annotations

import numpy as np

from shapemetric.matching.embedding import Embedding
from shapemetric.matching.functional_maps import (
    EXACT_PAIRS,
    map_from_functional,
    nearest,
    nearest_rows,
)

#: ZoomOut steps at the final size on every vertex (``Stages.full_rounds``' default)
FULL_ROUNDS = 2
#: ZoomOut's size increment from the orientation stage's size to the final size
COMPLETION_STEP = 6


def sizes(k_start: int, k_end: int, step: int) -> list[int]:
    """k_start, k_start + step, ..., always ending with k_end (empty if k_start > k_end)."""
    return [*range(k_start, k_end, step), k_end] if k_start <= k_end else []


def even_sample(n: int, size: int) -> np.ndarray:
    """About ``size`` evenly spaced vertex ids of ``n`` (all when ``n <= size``)."""
    return np.unique(np.linspace(0, n - 1, min(size, n)).astype(np.int64))


def sample_weights(target: Embedding, rows: np.ndarray) -> np.ndarray:
    """Inner-product weights of a subsample of target vertices, rescaled to the full area."""
    return target.mass[rows] * (target.mass.sum() / target.mass[rows].sum())


def fit_map(source, target, p2p, rows, k) -> np.ndarray:
    """(k, k) ``C`` with ``Phi_t[rows] C ~ Phi_s[p2p]``: the projection on all vertices,
    weighted least squares on a subsample (exact for an exact map on any subsample)."""
    if len(rows) == target.n:  # every vertex, in any order
        return target.basis[rows, :k].T @ (target.mass[rows, None] * source.basis[p2p, :k])
    phi = target.basis[rows, :k]
    weighted = sample_weights(target, rows)[:, None] * phi
    # normal equations: the weighted sample Gram matrix is close to I, well conditioned
    return np.linalg.solve(weighted.T @ phi, weighted.T @ source.basis[p2p, :k])


def zoomout_sampled(source, target, p2p, k_start, k_end, step=1, rows=None, columns=None):
    """ZoomOut on target vertices ``rows`` (all when None) onto source vertices ``columns``
    (all when None); the final (rows,) map."""
    rows = np.arange(target.n) if rows is None else rows
    for k in sizes(k_start, k_end, step):
        p2p = nearest_rows(
            source, fit_map(source, target, p2p, rows, k), target.basis[rows, :k], columns
        )[1]
    return p2p


def rigid_residual(source, target, p2p, rows, k, columns=None) -> float:
    """Mean squared distance from target rows to the source, aligned by the map's nearest
    orthogonal functional map (k x k): small only for a map close to an isometry."""
    u, _, vt = np.linalg.svd(fit_map(source, target, p2p, rows, k))
    distances = nearest_rows(source, u @ vt, target.basis[rows, :k], columns)[0]
    weights = sample_weights(target, rows)
    return float(weights @ distances**2 / weights.sum())


def zoomout(
    source: Embedding,
    target: Embedding,
    p2p: np.ndarray,
    k_start: int,
    k_end: int | None = None,
    step: int = 1,
) -> np.ndarray:
    """ZoomOut (Melzi et al. 2019): map -> C (size k) -> map, k = k_start, +step, ..., k_end."""
    k_end = min(source.m, target.m) if k_end is None else k_end
    return zoomout_sampled(source, target, np.asarray(p2p, dtype=np.int64), k_start, k_end, step)


class Stages:
    """The matcher's stages for one pair: hypotheses refined at ``k_select`` on the sampled
    target ``rows`` (onto source ``columns``), candidates finished at ``k_orient`` on the
    sample, the chosen one completed to ``k_final`` and carried to every vertex."""

    def __init__(self, source, target, rows, columns, k_select, k_orient, k_final, step):
        self.source, self.target = source, target
        self.rows, self.columns = rows, columns
        self.k_select, self.k_orient, self.k_final, self.step = k_select, k_orient, k_final, step
        self.full_rounds = FULL_ROUNDS
        self._cells = None
        self._upsampled: dict[bytes, np.ndarray] = {}  # sampled map's bytes -> ``upsampled``
        self.operators = None  # (source, target) orientation operators, with surfaces

    def refine(self, starts) -> tuple[list[np.ndarray], list[int]]:
        """ZoomOut of each ``(size, sampled map)`` to ``k_select``; the maps, and their order
        by ``rigid_residual`` (best first)."""
        refined = [
            zoomout_sampled(
                self.source, self.target, p2p, k, self.k_select, self.step, self.rows, self.columns
            )
            for k, p2p in starts
        ]
        if len(refined) == 1:
            return refined, [0]
        residuals = [
            rigid_residual(self.source, self.target, r, self.rows, self.k_select, self.columns)
            for r in refined
        ]
        return refined, [int(i) for i in np.argsort(residuals, kind="stable")]

    def finish(self, sampled: np.ndarray) -> np.ndarray:
        """(rows,) sampled map: ZoomOut from ``k_select`` to ``k_orient`` on the sample."""
        return zoomout_sampled(
            self.source,
            self.target,
            sampled,
            self.k_select + self.step,
            self.k_orient,
            self.step,
            self.rows,
            self.columns,
        )

    def upsampled(self, sampled: np.ndarray) -> np.ndarray:
        """(n_target,) every target vertex onto the source sample, through the sampled map's
        functional map of size ``k_orient`` (kept: each candidate is asked for twice)."""
        key = sampled.tobytes()
        if key not in self._upsampled:
            k = self.k_orient
            C = fit_map(self.source, self.target, sampled, self.rows, k)
            full = nearest_rows(self.source, C, self.target.basis[:, :k], self.columns)[1]
            self._upsampled[key] = full
        return self._upsampled[key]

    def remember(self, sampled: np.ndarray, full: np.ndarray) -> None:
        """Keep ``upsampled(sampled)``, computed in another process."""
        self._upsampled[sampled.tobytes()] = full

    def complete(self, sampled: np.ndarray) -> np.ndarray:
        """(n_target,) map: the sampled map carried to the wider sample at ``k_orient``,
        ZoomOut from ``k_orient`` to ``k_final`` there (by ``COMPLETION_STEP``), then the
        functional map carried to every vertex and ``full_rounds`` ZoomOut steps on all of
        them."""
        source, target = self.source, self.target
        rows, columns = self.wide
        k = self.k_orient
        C = fit_map(source, target, sampled, self.rows, k)
        wide = nearest_rows(source, C, target.basis[rows, :k], columns)[1]
        return self.completed_wide(wide, k + COMPLETION_STEP, COMPLETION_STEP)

    def completed_wide(self, wide: np.ndarray, k_start: int, step: int) -> np.ndarray:
        """(n_target,) map: a map of the wider sample's rows, ZoomOut from ``k_start`` to
        ``k_final`` there (by ``step``), then carried to every vertex as ``complete`` does."""
        source, target = self.source, self.target
        rows, columns = self.wide
        wide = zoomout_sampled(source, target, wide, k_start, self.k_final, step, rows, columns)
        p2p = map_from_functional(source, target, fit_map(source, target, wide, rows, self.k_final))
        rounds = self.full_rounds if source.n * target.n <= EXACT_PAIRS else 0  # large: costly
        for _ in range(rounds):
            p2p = zoomout_sampled(source, target, p2p, self.k_final, self.k_final)
        return p2p

    def commutator(self, sampled: np.ndarray) -> float:
        """The sampled map's functional map's failure to commute with the orientation
        operators, ``sum_f ||C O_s,f - O_t,f C||^2 / sum_f ||O_t,f||^2``; 1 without them."""
        if self.operators is None:
            return 1.0
        source_ops, target_ops = self.operators
        k = source_ops.shape[1]
        C = fit_map(self.source, self.target, sampled, self.rows, k)
        return float(np.sum((C @ source_ops - target_ops @ C) ** 2) / np.sum(target_ops**2))

    def area_distortion(self, sampled: np.ndarray) -> float:
        """In [0, 2]: L1 distance between the areas of the source sample's cells (each source
        vertex joins its nearest sample vertex in the embedding) and the target's areas
        carried over by the upsampled map (both as fractions of their totals); 0 if the map
        preserves area."""
        source, target = self.source, self.target
        if self._cells is None:
            k = self.k_orient
            home = nearest(source.basis[self.columns, :k], source.basis[:, :k])[1]
            self._cells = np.bincount(home, weights=source.mass, minlength=len(self.columns))
            self._cells /= self._cells.sum()
            self._index = np.full(source.n, -1)
            self._index[self.columns] = np.arange(len(self.columns))
        carried = np.bincount(
            self._index[self.upsampled(sampled)],
            weights=target.mass,
            minlength=len(self.columns),
        )
        return float(np.abs(carried / carried.sum() - self._cells).sum())
