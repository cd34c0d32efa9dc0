"""A shape's own reflection: the self-map that reverses its orientation.

A bilaterally symmetric shape (a body) has a self-map closest to an isometry that reverses
its orientation: its left-right mirror image. The matcher uses it twice: to undo a map that
is the mirror image of the truth (``correspond``, step 4) and to send back a limb matched
onto its mirror twin (``swapped_parts``). It is found as the matcher finds any map: sign
hypotheses of the first eigenvectors refined by ZoomOut on the shape's sample, finished,
and kept when they reverse the orientation.
"""

from __future__ import annotations

import itertools

import numpy as np

from shapemetric.matching.functional_maps import nearest_rows
from shapemetric.matching.orientation import Surface, orientation_agreement
from shapemetric.matching.zoomout import Stages, rigid_residual

#: rigid residual (unit-area embeddings, size ``k_orient``) below which a self-map counts as
#: the shape's own reflection: 0.40 to 0.46 for three FAUST people, 1.7 for a bumpy
#: ellipsoid that has no mirror symmetry (``tests/matching/test_meshes.py``)
REFLECTION_RESIDUAL = 1.0


def self_reflection(stages: Stages, surface: Surface, sign_search: int, tries: int, keeps: float):
    """(reflection, loose): the source's own mirror map on its sample (a self-map that
    reverses its orientation, of the least area distortion; (n_source,), defined on the
    sample vertices ``stages.columns``), or None when none of the best sign patterns gives
    one whose rigid residual is below ``REFLECTION_RESIDUAL``; and the same without the
    residual test (None when no self-map reverses the orientation), for a use that tests the
    reflection's effect itself (``swapped_parts``).

    ``stages``: the matcher's (``zoomout.Stages``), whose source and sample are used;
    ``tries``: the best hypotheses finished; ``keeps``: the orientation agreement below
    whose negative a self-map counts as reversing the orientation."""
    source, columns = stages.source, stages.columns
    sign_search = max(sign_search, 1)
    own = Stages(
        source,
        source,
        columns,
        columns,
        stages.k_select,
        stages.k_orient,
        stages.k_final,
        stages.step,
    )
    starts = [
        (
            min(sign_search + stages.step, stages.k_select),
            nearest_rows(source, np.diag(signs), source.basis[columns, :sign_search], columns)[1],
        )
        for signs in itertools.product((1.0, -1.0), repeat=sign_search)
        if min(signs) < 0  # all + is the identity
    ]
    refined, order = own.refine(starts)
    found = []
    for i in order[:tries]:
        sampled = own.finish(refined[i])
        if orientation_agreement(own.upsampled(sampled), surface, surface) < -keeps:
            found.append(sampled)
    if not found:
        return None, None
    plausible = [
        p2p
        for p2p in found
        if rigid_residual(source, source, p2p, columns, stages.k_orient, columns)
        < REFLECTION_RESIDUAL
    ]

    def everywhere(sampled: np.ndarray) -> np.ndarray:
        reflection = np.arange(source.n)
        reflection[columns] = sampled
        return reflection

    loose = everywhere(min(found, key=own.area_distortion))
    if not plausible:
        return None, loose
    return everywhere(min(plausible, key=own.area_distortion)), loose
