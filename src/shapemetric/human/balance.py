"""Standing a pose without root rotation up as its subject stood: the centre of mass over the feet.

The pose prior learns poses with the root's rotation excluded (`poses`), so a sampled pose
has its pelvis level, as in CMU's rest pose; the subjects' pelvis was not. Put on a body as
it is, a pose whose legs are flexed at the hips (one leg forward, a step, a lunge) stands
with its feet in front of it and leans back. `balance_roots` gives each pose the root tilt
that puts its centre of mass above its support, as a person standing still carries it:

- the **centre of mass** is the mass-weighted mean of the body segments' midpoints, with the
  segment masses of de Leva (1996, "Adjustments to Zatsiorsky-Seluyanov's segment inertia
  parameters", male values: head and neck 6.94 %, trunk 43.46 %, upper arm 2.71 %, forearm
  1.62 %, hand 0.61 %, thigh 14.16 %, shank 4.33 %, foot 1.37 % of the body's mass) and
  CMU's joints at their ends (`SEGMENTS`);
- the **support** is the middle of each foot that is down (midway from the ankle to the toe
  base, the ball of the foot), averaged over the feet down: a foot is down when its lowest
  point (ankle, toe base or toe tip) is within `CONTACT` (a fraction of the leg's rest
  length) of the lowest of both feet, so both feet when both are down, one when the other
  is lifted;
- the root is turned by the smallest rotation taking the support-to-centre direction to the
  vertical (its axis horizontal, so the heading is kept), and that is repeated `ITERATIONS`
  times, since turning the body changes which foot is lowest.

Checked on real clips of the CMU exp-map set, whose root tilt is known (heading removed),
with the skeleton's lean (hips to neck, from the vertical, in the sagittal plane): on the
training clips the balanced lean is within 1.4 degrees of the recorded one for half of the
frames (3.4 with the root level) and within 7.3 for 90 % (10.5); `FOOT_MIDDLE` and `CONTACT`
were chosen there, among ankle-to-toe-base fractions 0 to 0.6 and contact fractions 0.13
and 0.2. The recorded subjects lean forward a median 6.8 degrees of CMU's rest skeleton, the
balanced ones 5.8. ``docs/decisions/human-retargeting.md`` has the held-out figures and the
alternatives tried.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.human.bvh import Skeleton
from shapemetric.human.kinematics import end_site_positions, global_transforms

#: (from, to, fraction of the body's mass): body segments between CMU joints ("end:J": the
#: End Site after joint J), each with its mass at its midpoint (module notes)
SEGMENTS: tuple[tuple[str, str, float], ...] = (
    ("Neck", "end:Head", 0.0694),
    ("Hips", "Neck", 0.4346),
    *(
        segment
        for side in ("Left", "Right")
        for segment in (
            (f"{side}Arm", f"{side}ForeArm", 0.0271),
            (f"{side}ForeArm", f"{side}Hand", 0.0162),
            (f"{side}Hand", f"{side}FingerBase", 0.0061),
            (f"{side}UpLeg", f"{side}Leg", 0.1416),
            (f"{side}Leg", f"{side}Foot", 0.0433),
            (f"{side}Foot", f"end:{side}ToeBase", 0.0137),
        )
    ),
)
#: the points of each foot that can touch the floor: ankle, toe base, toe tip
FOOT_POINTS = tuple(
    (f"{side}Foot", f"{side}ToeBase", f"end:{side}ToeBase") for side in ("Left", "Right")
)
#: a foot is down when its lowest point is within this (times the leg's rest length, hip to
#: ankle) of the lowest foot's
CONTACT = 0.2
#: where on a foot that is down the weight bears: this fraction of the way from the ankle to
#: the toe base
FOOT_MIDDLE = 0.5
#: turns of the root (each re-reads which foot is lowest)
ITERATIONS = 3


class _Points:
    """Joint and End Site positions of posed frames, by CMU name."""

    def __init__(self, skeleton: Skeleton, rotations: np.ndarray):
        g, t = global_transforms(skeleton.offsets, skeleton.parents, rotations)
        ends = end_site_positions(g, t, skeleton.end_sites)
        self._joints = {name: t[:, j] for j, name in enumerate(skeleton.names)}
        with_site = [j for j, site in enumerate(skeleton.end_sites) if site is not None]
        self._ends = {skeleton.names[j]: ends[:, k] for k, j in enumerate(with_site)}

    def __getitem__(self, name: str) -> np.ndarray:
        if name.startswith("end:"):
            return self._ends[name[4:]]
        return self._joints[name]


def _check(skeleton: Skeleton) -> None:
    names = set(skeleton.names)
    pairs = zip(skeleton.names, skeleton.end_sites, strict=True)
    ends = {name for name, site in pairs if site is not None}
    wanted = {p for a, b, _ in SEGMENTS for p in (a, b)} | {p for f in FOOT_POINTS for p in f}
    lacking = sorted(
        p for p in wanted if (p[4:] not in ends if p.startswith("end:") else p not in names)
    )
    if lacking:
        raise InvalidInputError(
            f"the skeleton cannot be balanced: it lacks {', '.join(lacking)} (CMU names)"
        )


def skeleton_up(skeleton: Skeleton) -> np.ndarray:
    """(3,) the source skeleton's up, in its axes: hips to head in its rest pose, snapped to
    the nearest axis when within 10 degrees of one (BVH axes are axis-aligned)."""
    rest = _Points(skeleton, np.tile(np.eye(3), (1, skeleton.n_joints, 1, 1)))
    up = (rest["Head"] - rest["Hips"])[0]
    up = up / np.linalg.norm(up)
    axis = np.zeros(3)
    k = int(np.argmax(np.abs(up)))
    axis[k] = np.sign(up[k])
    return axis if up @ axis > np.cos(np.radians(10)) else up


def centre_of_mass(skeleton: Skeleton, rotations) -> np.ndarray:
    """(F, 3) centres of mass (`SEGMENTS`) of poses (F, J, 3, 3), in the skeleton's units."""
    _check(skeleton)
    at = _Points(skeleton, np.asarray(rotations, dtype=np.float64))
    return sum(w * (at[a] + at[b]) / 2 for a, b, w in SEGMENTS) / sum(w for *_, w in SEGMENTS)


def support_centre(skeleton: Skeleton, rotations, up=None) -> np.ndarray:
    """(F, 3) where poses (F, J, 3, 3) bear their weight: the mean of the middles of the feet
    that are down (module notes), in the skeleton's units; ``up`` (3,) its up axis."""
    _check(skeleton)
    up = skeleton_up(skeleton) if up is None else np.asarray(up, dtype=np.float64)
    rest = _Points(skeleton, np.tile(np.eye(3), (1, skeleton.n_joints, 1, 1)))
    leg = float(np.linalg.norm(rest["LeftFoot"] - rest["LeftUpLeg"]))
    at = _Points(skeleton, np.asarray(rotations, dtype=np.float64))
    feet = np.stack([np.stack([at[p] for p in foot], 1) for foot in FOOT_POINTS], 1)  # F,2,3,3
    lowest = (feet @ up).min(axis=2)  # (F, 2) each foot's lowest point
    down = lowest < lowest.min(axis=1, keepdims=True) + CONTACT * leg
    middle = feet[:, :, 0] + FOOT_MIDDLE * (feet[:, :, 1] - feet[:, :, 0])
    return (middle * down[..., None]).sum(1) / down.sum(1, keepdims=True)


def balance_roots(skeleton: Skeleton, rotations) -> np.ndarray:
    """Poses (F, J, 3, 3) with the root's rotation replaced by the tilt that puts each pose's
    centre of mass above its support (module notes); a copy, the heading level as CMU's rest.
    Only the root's rotation changes: a root translation is the caller's."""
    rotations = np.array(rotations, dtype=np.float64)
    if rotations.ndim != 4 or rotations.shape[1:] != (skeleton.n_joints, 3, 3):
        raise InvalidInputError(
            f"poses should be (F, {skeleton.n_joints}, 3, 3) rotations, are {rotations.shape}"
        )
    _check(skeleton)
    up = skeleton_up(skeleton)
    rotations[:, 0] = np.eye(3)
    for _ in range(ITERATIONS):
        v = centre_of_mass(skeleton, rotations) - support_centre(skeleton, rotations, up)
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        axis = np.cross(v, up)
        sine = np.linalg.norm(axis, axis=1)
        angle = np.arctan2(sine, v @ up)
        turn = Rotation.from_rotvec(axis / np.maximum(sine, 1e-12)[:, None] * angle[:, None])
        rotations[:, 0] = (turn * Rotation.from_matrix(rotations[:, 0])).as_matrix()
    return rotations
