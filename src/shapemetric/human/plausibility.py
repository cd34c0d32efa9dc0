"""Plausibility of bodies: height, limb proportions and edge-length distortion (numpy only).

For generated-against-real checks: each measure is computed on real and
on generated bodies of one topology, and `within_ranges` gives the fraction of generated
bodies whose value lies inside the range seen in the real data. `plausibility_report` does
all of it.

Bodies are (n, V, 3) arrays in metres, z up (`bodies.UP_AXIS`), left side at +x, in the rest
pose (anny's A-pose). Landmarks are vertex indices chosen once on a template body (the mean
real body, say) by the geometric rules of `body_landmarks`, not hard-coded.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.human.bodies import UP_AXIS

LATERAL_AXIS = 0
"""Index of the left-right axis (x; the body's left at +x)."""

SHOULDER_ANGLE_DEG = 35.0
"""Direction of the shoulder search, degrees from the up axis towards the side (see below)."""

SHOULDER_MIN_OFFSET = 0.07
"""Shoulder candidates lie at least this fraction of the height from the mid-plane."""

PROPORTIONS = ("arm_span", "arm_length", "leg_length", "shoulder_width")
"""Names returned by `limb_proportions`, each divided by the body height."""


def _bodies(vertices, what: str = "vertices") -> np.ndarray:
    """(n, V, 3) floats (float32 kept, to spare memory) from (n, V, 3) or one (V, 3) body."""
    v = np.asarray(vertices)
    if v.dtype not in (np.float32, np.float64):
        v = v.astype(np.float64)
    if v.ndim == 2:
        v = v[None]
    if v.ndim != 3 or v.shape[2] != 3 or v.shape[0] < 1 or v.shape[1] < 1:
        raise InvalidInputError(f"{what} must be (n, V, 3) or (V, 3), got {np.shape(vertices)}")
    return v


def body_height(vertices, up_axis: int = UP_AXIS) -> np.ndarray:
    """(n,) extent of each body along the up axis, metres (top of head to soles in rest pose)."""
    v = _bodies(vertices)
    return np.ptp(v[..., up_axis], axis=1).astype(np.float64)


def body_landmarks(
    template,
    up_axis: int = UP_AXIS,
    lateral_axis: int = LATERAL_AXIS,
) -> dict[str, int]:
    """Landmark vertex indices on a (V, 3) template body in the rest A-pose, chosen by geometry.

    With z the up axis, s the lateral offset from the mid-plane (positive towards each side,
    the body's left at +x) and H the template's height:

    - ``head_top``: the highest vertex;
    - ``sole_L``/``sole_R``: the lowest vertex on each side of the mid-plane;
    - ``fingertip_L``/``fingertip_R``: the vertex farthest out on each side (arms hang out
      and down in the A-pose, so the hand is the lateral extreme);
    - ``crotch``: the lowest vertex on the mid-plane (|s| < 0.001 H; legs lie off it);
    - ``shoulder_L``/``shoulder_R``: among vertices with s > 0.07 H (clear of head and neck),
      the one farthest along the direction 35 degrees from up towards the side: the corner
      where the gentle slope of the neck-to-shoulder line meets the steep arm (acromion).

    The mid-plane is half-way between the lateral extremes.
    """
    t = _bodies(template, "template")
    if t.shape[0] != 1:
        raise InvalidInputError(f"the template must be one (V, 3) body, got {np.shape(template)}")
    t = t[0]
    z, x = t[:, up_axis].astype(np.float64), t[:, lateral_axis].astype(np.float64)
    height = float(np.ptp(z))
    if height <= 0:
        raise InvalidInputError("the template is flat along the up axis")
    x = x - 0.5 * (x.max() + x.min())
    marks = {"head_top": int(np.argmax(z))}
    middle = np.flatnonzero(np.abs(x) < 1e-3 * height)
    if len(middle) == 0:
        raise InvalidInputError("the template has no vertex on its mid-plane (no crotch point)")
    marks["crotch"] = int(middle[np.argmin(z[middle])])
    angle = np.radians(SHOULDER_ANGLE_DEG)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        s = sign * x
        marks[f"fingertip_{side}"] = int(np.argmax(s))
        half = np.flatnonzero(s > 0)
        outer = np.flatnonzero(s > SHOULDER_MIN_OFFSET * height)
        if len(half) == 0 or len(outer) == 0:
            raise InvalidInputError(f"the template has no vertices on its {side} side")
        marks[f"sole_{side}"] = int(half[np.argmin(z[half])])
        reach = z[outer] * np.cos(angle) + s[outer] * np.sin(angle)
        marks[f"shoulder_{side}"] = int(outer[np.argmax(reach)])
    return marks


def limb_proportions(
    vertices,
    landmarks: Mapping[str, int],
    up_axis: int = UP_AXIS,
) -> dict[str, np.ndarray]:
    """Limb lengths over body height, (n,) each, from `body_landmarks` vertex indices.

    - ``arm_length``: shoulder to fingertip, straight line, mean of both sides;
    - ``arm_span``: fingertip-shoulder-shoulder-fingertip path (the span with arms stretched;
      about 1.0 in adults);
    - ``leg_length``: inseam, crotch height above the mean sole height;
    - ``shoulder_width``: shoulder to shoulder (biacromial breadth).
    """
    v = _bodies(vertices)
    nv = v.shape[1]
    names = (
        "head_top",
        "crotch",
        "fingertip_L",
        "fingertip_R",
        "sole_L",
        "sole_R",
        "shoulder_L",
        "shoulder_R",
    )
    missing = [k for k in names if k not in landmarks]
    if missing:
        raise InvalidInputError(f"landmarks lack {', '.join(missing)}")
    idx = {k: int(landmarks[k]) for k in names}
    if any(not 0 <= i < nv for i in idx.values()):
        raise InvalidInputError(f"landmark indices must lie in [0, {nv}) for these bodies")
    p = {k: v[:, i].astype(np.float64) for k, i in idx.items()}
    height = body_height(v, up_axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        arm_l = np.linalg.norm(p["shoulder_L"] - p["fingertip_L"], axis=1)
        arm_r = np.linalg.norm(p["shoulder_R"] - p["fingertip_R"], axis=1)
        shoulders = np.linalg.norm(p["shoulder_L"] - p["shoulder_R"], axis=1)
        sole = 0.5 * (p["sole_L"][:, up_axis] + p["sole_R"][:, up_axis])
        return {
            "arm_span": (arm_l + arm_r + shoulders) / height,
            "arm_length": 0.5 * (arm_l + arm_r) / height,
            "leg_length": (p["crotch"][:, up_axis] - sole) / height,
            "shoulder_width": shoulders / height,
        }


def mesh_edges(faces) -> np.ndarray:
    """(E, 2) int64 unique undirected edges of (F, 3) triangles, each as (low, high)."""
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise InvalidInputError(f"faces must be (F, 3) integers, got {f.shape} {f.dtype}")
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]).astype(np.int64)
    return np.unique(np.sort(e, axis=1), axis=0)


def edge_length_distortion(
    vertices,
    faces,
    template,
    remove_scale: bool = True,
    batch: int = 16,
) -> np.ndarray:
    """(n,) mean absolute log edge-length ratio against the template, dimensionless.

    For each edge e, r_e = log(l_e / l_e_template). With ``remove_scale`` (the default) the
    distortion is mean_e |r_e - mean_e r_e|: the spread of the stretch after removing one
    global scale, so 0 for the template under any rigid motion and uniform scaling; without,
    it is mean_e |r_e| (0 only for rigid motions). Every edge counts once (dense regions, the
    hands and face, weigh more). Template edges of zero length are left out; collapsed edges
    count as 1e-9 of their template length. About 0.01 means 1 % typical relative stretch.
    """
    v = _bodies(vertices)
    t = _bodies(template, "template")
    if t.shape[0] != 1 or t.shape[1] != v.shape[1]:
        raise InvalidInputError(
            f"the template must be one ({v.shape[1]}, 3) body like the vertices, "
            f"got {np.shape(template)}"
        )
    edges = mesh_edges(faces)
    if edges.size == 0 or edges.max() >= v.shape[1]:
        raise InvalidInputError(f"face indices must lie in [0, {v.shape[1]})")
    t = t[0].astype(np.float64)
    reference = np.linalg.norm(t[edges[:, 0]] - t[edges[:, 1]], axis=1)
    keep = reference > 0
    edges, reference = edges[keep], reference[keep]
    if len(edges) == 0:
        raise InvalidInputError("the template's edges all have zero length")
    out = np.empty(len(v))
    for start in range(0, len(v), max(int(batch), 1)):
        chunk = v[start : start + batch]
        # differences in the input precision (exact for close float32 endpoints), sums in float64
        d = (chunk[:, edges[:, 0]] - chunk[:, edges[:, 1]]).astype(np.float64)
        lengths = np.sqrt(np.einsum("bei,bei->be", d, d))
        r = np.log(np.maximum(lengths / reference, 1e-9))
        if remove_scale:
            r = r - r.mean(axis=1, keepdims=True)
        out[start : start + len(chunk)] = np.abs(r).mean(axis=1)
    return out


def measure_ranges(reference_values, percentiles=(0.0, 100.0)) -> np.ndarray:
    """(2,) or (2, k) [low, high] of (m,) or (m, k) reference values at two percentiles.

    Non-finite reference values are ignored.
    """
    r = np.asarray(reference_values, dtype=np.float64)
    if r.ndim not in (1, 2) or r.shape[0] < 1:
        raise InvalidInputError(f"reference values must be (m,) or (m, k), got {r.shape}")
    lo, hi = (float(p) for p in percentiles)
    if not 0.0 <= lo <= hi <= 100.0:
        raise InvalidInputError(
            f"percentiles must satisfy 0 <= low <= high <= 100, got {percentiles}"
        )
    if not np.any(np.isfinite(r), axis=0).all():
        raise InvalidInputError("reference values hold no finite value")
    return np.nanpercentile(np.where(np.isfinite(r), r, np.nan), [lo, hi], axis=0)


def within_ranges(values, reference_values, percentiles=(0.0, 100.0)):
    """Fraction of ``values`` inside the reference range (bounds included).

    ``values`` (n,) or (n, k) and ``reference_values`` (m,) or (m, k) (the same k); the range
    is [min, max] of the reference by default, or the given ``percentiles`` of it, e.g.
    (0.5, 99.5) to ignore the rarest real bodies. NaN or inf values count as outside.
    Returns a float for 1-D input, else a (k,) array.
    """
    x = np.asarray(values, dtype=np.float64)
    bounds = measure_ranges(reference_values, percentiles)
    if x.ndim != bounds.ndim or x.shape[1:] != bounds.shape[1:] or x.shape[0] < 1:
        raise InvalidInputError(
            f"values {x.shape} and reference values {np.shape(reference_values)} must both be "
            f"(n,) or (n, k) with the same k"
        )
    inside = (x >= bounds[0]) & (x <= bounds[1])
    fraction = inside.mean(axis=0)
    return float(fraction) if x.ndim == 1 else fraction


def body_measures(
    vertices,
    faces,
    template,
    landmarks: Mapping[str, int] | None = None,
) -> dict[str, np.ndarray]:
    """All measures, (n,) each: ``height`` (m), the `limb_proportions`, ``edge_distortion``.

    ``landmarks`` default to `body_landmarks` of ``template``.
    """
    if landmarks is None:
        landmarks = body_landmarks(template)
    return {
        "height": body_height(vertices),
        **limb_proportions(vertices, landmarks),
        "edge_distortion": edge_length_distortion(vertices, faces, template),
    }


def plausibility_report(
    generated,
    real,
    faces,
    template=None,
    percentiles=(0.5, 99.5),
) -> dict[str, dict[str, float]]:
    """Per measure: the fraction of generated bodies within the real range, and summaries.

    ``generated`` (n, V, 3) and ``real`` (m, V, 3) bodies on the (F, 3) ``faces``; the
    ``template`` (landmarks and edge reference) defaults to the mean real body. See
    `compare_measures` for the entries; to check several generators against one real set,
    compute the real `body_measures` once and call `compare_measures`.
    """
    real = _bodies(real, "real bodies")
    if template is None:
        template = real.mean(axis=0, dtype=np.float64)
    landmarks = body_landmarks(template)
    return compare_measures(
        body_measures(generated, faces, template, landmarks),
        body_measures(real, faces, template, landmarks),
        percentiles,
    )


def compare_measures(
    generated: Mapping[str, np.ndarray],
    real: Mapping[str, np.ndarray],
    percentiles=(0.5, 99.5),
) -> dict[str, dict[str, float]]:
    """Compare `body_measures` of generated and real bodies, measure by measure.

    Each entry holds ``within`` (fraction of generated bodies inside the real data's
    ``percentiles`` range), ``real_within`` (the same for the real bodies: about 0.99 at the
    default percentiles), ``low``/``high`` (the range) and the generated and real means
    (of the finite values).
    """
    report = {}
    for name in real:
        if name not in generated:
            raise InvalidInputError(f"the generated measures lack {name!r}")
        low, high = measure_ranges(real[name], percentiles)
        report[name] = {
            "within": within_ranges(generated[name], real[name], percentiles),
            "real_within": within_ranges(real[name], real[name], percentiles),
            "low": float(low),
            "high": float(high),
            "generated_mean": _finite_mean(np.asarray(generated[name], dtype=np.float64)),
            "real_mean": _finite_mean(np.asarray(real[name], dtype=np.float64)),
        }
    return report


def _finite_mean(a: np.ndarray) -> float:
    """Mean of the finite entries, NaN when there are none."""
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else float("nan")
