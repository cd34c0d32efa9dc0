"""How far a map can be trusted, from the map and the two shapes alone (no ground truth).

A good map between two surfaces is close to an isometry on the whole: it keeps areas, its
functional map is close to orthogonal, and it keeps the surfaces' orientation. A failed map
breaks at least one of them. ``map_trust`` measures each on the two shapes' embeddings (each
of unit area, mass-orthonormal, as ``meshes.match_meshes`` builds them) at ``TRUST_SIZE``
eigenfunctions, with the point map ``p2p`` (target vertex -> source vertex):

* **area**: the target's vertex areas carried onto the source by the map, against the
  source's own, compared in the first ``k`` eigenfunctions (the area distortion at the scale
  of body parts): ``|Phi_s^T (a' - a_s)|``, 0 for a map that keeps every part's area;
* **commutativity**: the functional map ``C = Phi_t^T B_t Phi_s[p2p]`` (k x k) of an
  isometry commutes with the Laplacians, ``C Lambda_s = Lambda_t C``: the residual
  ``|C Lambda_s - Lambda_t C|_F / (|Lambda_t|_F |C|_F / sqrt(k))``, eigenvalues of the
  unit-area shapes (relative to C's own size, so that a map carrying nothing fails it);
* **orientation**: ``orientation.orientation_agreement`` of the map (+1 keeps, -1 reflects),
  when the surfaces are given;
* **orthogonality** (reported, not scored): ``|C^T C - I|_F / sqrt(k)``, 0 for an
  area-keeping bijection.

The area and commutativity measures become factors ``exp(-(value / scale)^2)`` in [0, 1], the
agreement ``(agreement - floor) / (1 - floor)`` clipped, and the trust is their product, so
that one clear failure is enough to lose it. The scales were set on FAUST training pairs
(people 0-6: whole, matched without the orientation test, and with a part cut off), never on
the test shapes (``docs/decisions/trust.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.matching.embedding import Embedding

#: eigenfunctions the trust measures are taken in (the scale of body parts)
TRUST_SIZE = 20
#: the area distortion at which the area factor is exp(-1)
AREA_SCALE = 0.5
#: the commutativity residual at which the commutativity factor is exp(-1)
COMMUTATIVITY_SCALE = 0.3
#: orientation agreement at and below which the orientation factor is 0 (good maps score
#: 0.8 to 0.9 on FAUST, mirror images as far below 0)
AGREEMENT_FLOOR = 0.0
#: trust below which a user is warned that the map has probably failed
WARN_BELOW = 0.5


@dataclass(frozen=True)
class Trust:
    """A map's trust in [0, 1] and the measures it is made of.

    Attributes
    ----------
    score : float
        The product of the factors; below ``WARN_BELOW`` the map has probably failed.
    area : float
        Area distortion at the scale of ``TRUST_SIZE`` eigenfunctions (0: kept).
    commutativity : float
        ``|C Lambda_s - Lambda_t C|_F / |Lambda_t|_F`` of the map's functional map (0: an
        isometry's).
    orthogonality : float
        ``|C^T C - I|_F / sqrt(k)`` of the map's functional map (0: orthogonal).
    agreement : float or None
        Orientation agreement (+1 keeps the orientation, -1 reflects), None when untested.
    """

    score: float
    area: float
    commutativity: float
    orthogonality: float
    agreement: float | None

    def to_json(self) -> dict:
        return {
            "trust": round(self.score, 4),
            "area_distortion": round(self.area, 4),
            "commutativity_residual": round(self.commutativity, 4),
            "orthogonality_residual": round(self.orthogonality, 4),
            "orientation_agreement": None if self.agreement is None else round(self.agreement, 4),
        }


def _factor(value: float, scale: float) -> float:
    return float(np.exp(-((value / scale) ** 2)))


def map_trust(
    source: Embedding,
    target: Embedding,
    p2p,
    agreement: float | None = None,
    k: int = TRUST_SIZE,
) -> Trust:
    """The trust of map ``p2p`` ((n_target,) source vertex of every target vertex) between two
    shapes' embeddings of unit area (module notes); ``agreement``: its orientation agreement,
    where the surfaces were tested."""
    p2p = np.asarray(p2p)
    if p2p.shape != (target.n,) or not np.issubdtype(p2p.dtype, np.integer):
        raise InvalidInputError(f"the map should be {target.n} integer source vertex ids")
    if p2p.size and (p2p.min() < 0 or p2p.max() >= source.n):
        raise InvalidInputError(f"the map names vertices outside the source's 0-{source.n - 1}")
    k = min(k, source.m, target.m)
    if k < 1:
        raise InvalidInputError("the embeddings need at least one eigenfunction")
    phi_s, phi_t = source.basis[:, :k], target.basis[:, :k]
    mass_s = source.mass / source.mass.sum()
    mass_t = target.mass / target.mass.sum()
    carried = np.bincount(p2p, weights=mass_t, minlength=source.n)
    # each basis taken to unit total mass (times the square root of its area): the
    # coefficients of the area density ratio minus 1 in the source's first k eigenfunctions
    area_s, area_t = source.mass.sum(), target.mass.sum()
    area = float(np.linalg.norm(np.sqrt(area_s) * (phi_s.T @ (carried - mass_s))))
    C = np.sqrt(area_s / area_t) * ((phi_t * target.mass[:, None]).T @ phi_s[p2p])
    orthogonality = float(np.linalg.norm(C.T @ C - np.eye(k)) / np.sqrt(k))
    values_s = source.eigenvalues[:k] * area_s  # as on the shapes scaled to unit area
    values_t = target.eigenvalues[:k] * area_t
    # relative to the map's own size (an orthogonal C has |C|_F = sqrt(k)), so that a map that
    # carries nothing (C near 0: a scrambled map) does not pass for one that commutes
    size = max(float(np.linalg.norm(C)) / np.sqrt(k), np.finfo(float).tiny)
    residual = np.linalg.norm(C * values_s[None, :] - values_t[:, None] * C)
    commutativity = float(residual / (np.linalg.norm(values_t) * size))
    score = _factor(area, AREA_SCALE) * _factor(commutativity, COMMUTATIVITY_SCALE)
    if agreement is not None:
        score *= float(np.clip((agreement - AGREEMENT_FLOOR) / (1 - AGREEMENT_FLOOR), 0, 1))
    return Trust(float(score), area, commutativity, orthogonality, agreement)
