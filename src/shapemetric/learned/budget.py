"""How much memory learned work takes, so that work over a user's limit is refused up front.

The two heavy steps hold dense matrices:

* **saliency** (``LearnedMetric.saliency``): each draw's (p, p) float32 pooled metric, built in
  place in two buffers, plus the network's activations and the raw inputs, which grow with the
  points p of a draw, not with the mesh;
* **embedding** (``learned_embedding``, ``match --model``): the (n, n) metric of every vertex
  in float64, its affinity and the dense eigenproblem, several n x n matrices at once.

Each estimate is an upper bound of the extra peak resident memory a step adds to the process,
fitted on measurements (``benchmarks/learned_memory.py`` compares the two); a limit is checked
against the memory the process already holds plus that estimate.
"""

from __future__ import annotations

import os

from shapemetric.errors import InvalidInputError

MB = 1_000_000

#: saliency, bytes: per pair of a draw's points (two float32 buffers), per point of a draw
#: (activations and raw inputs), and fixed
SALIENCY_PER_PAIR = 8
SALIENCY_PER_POINT = 45_000
SALIENCY_FIXED = 200 * MB
#: embedding, bytes: per pair of vertices (about six float64 n x n matrices), per vertex, fixed
EMBEDDING_PER_PAIR = 52
EMBEDDING_PER_VERTEX = 80_000
EMBEDDING_FIXED = 50 * MB


def saliency_bytes(points: int) -> int:
    """Extra peak bytes of learned saliency with draws of ``points`` points (the mesh's own
    size adds little: the draws, not the vertices, hold the dense matrices)."""
    p = int(points)
    return SALIENCY_PER_PAIR * p * p + SALIENCY_PER_POINT * p + SALIENCY_FIXED


def embedding_bytes(vertices: int) -> int:
    """Extra peak bytes of the learned embedding of a mesh of ``vertices`` vertices."""
    n = int(vertices)
    return EMBEDDING_PER_PAIR * n * n + EMBEDDING_PER_VERTEX * n + EMBEDDING_FIXED


def resident_bytes() -> int:
    """Bytes this process holds in memory now (its resident set; 0 where unknown)."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak if os.uname().sysname == "Darwin" else peak * 1024


def check_limit(needed: int, limit_mb: float | None, work: str, advice: str) -> None:
    """Refuse ``work`` (one line) when the memory held now plus ``needed`` bytes exceeds
    ``limit_mb`` megabytes (None: no limit). ``advice``: what makes the work smaller."""
    if limit_mb is None:
        return
    if not limit_mb > 0:
        raise InvalidInputError(
            f"the memory limit should be a number of megabytes > 0, is {limit_mb}"
        )
    held = resident_bytes()
    total = held + int(needed)
    if total > limit_mb * MB:
        raise InvalidInputError(
            f"{work} needs about {total / MB:,.0f} MB ({held / MB:,.0f} MB of it already in "
            f"use), more than the memory limit of {limit_mb:,.0f} MB; {advice}"
        )
