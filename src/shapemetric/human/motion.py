"""Motion through the pose latent space: a smooth path between key poses, without jumps.

Key poses (sampled from the pose prior, or given) are mapped to the pose branch's latent
space (the auto-encoder's code for the latent method; the chart coordinates for the
geometry-space baseline), joined by a natural cubic spline, and decoded. Frames are placed at
equal steps of the path's length measured in joint angles (the largest joint's rotation
between neighbouring points), so the motion has a constant "speed" and no frame jumps.

No jumps means: the largest change of any joint's rotation from one frame to the next stays
within the 99th percentile of real motion capture at the same frame rate
(`MOCAP_STEP_P99_DEG`, measured on the CMU exp-map training clips; see the decisions).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.human.prior import HumanPrior

MOCAP_STEP_P99_DEG = {24.0: 35.67, 30.0: 29.23, 60.0: 17.33, 120.0: 11.07}
"""99th percentile of the largest joint rotation change between neighbouring frames (degrees)
of real CMU motion (exp-map training clips, moving joints, root excluded), by frame rate."""

DEFAULT_FPS = 30.0
KEYS_PER_SECOND = 1.0
"""Sampled key poses a second of motion (default)."""

_DENSE = 16  # path points per frame used to measure the path's length
#: a step between two of the path's dense points larger than this fraction of the bound is a
#: jump of the decoded poses (a joint angle crossing a limit), which no spacing of the frames
#: can smooth: the keys beside it are drawn again
JUMP_FRACTION = 0.5
#: how many times the keys beside jumps are drawn again before the motion is given up
REPLANS = 50


def step_bound(fps: float) -> float:
    """The largest joint-angle change per frame (degrees) allowed at ``fps``: the mocap 99th
    percentile, interpolated log-log between the measured frame rates (clamped outside)."""
    rates = np.array(sorted(MOCAP_STEP_P99_DEG))
    values = np.array([MOCAP_STEP_P99_DEG[r] for r in rates])
    x = np.clip(np.log(fps), np.log(rates[0]), np.log(rates[-1]))
    return float(np.exp(np.interp(x, np.log(rates), np.log(values))))


def frame_steps(rotations: np.ndarray, joints=None) -> np.ndarray:
    """(F-1,) the largest rotation change (degrees) of any joint between neighbouring frames
    of poses (F, J, 3, 3); ``joints`` (indices or a (J,) mask) limits it to some joints."""
    rotations = np.asarray(rotations, dtype=np.float64)
    if joints is not None:
        rotations = rotations[:, joints]
    if len(rotations) < 2:
        return np.zeros(0)
    relative = np.einsum("fjki,fjkl->fjil", rotations[:-1], rotations[1:])
    angle = Rotation.from_matrix(relative.reshape(-1, 3, 3)).magnitude()
    return np.degrees(angle.reshape(len(relative), -1).max(axis=1))


def mocap_step_percentile(poses, q: float = 99.0) -> float:
    """The ``q``-th percentile (degrees) of `frame_steps` over the clips of a `PoseSet` loaded
    at the frame rate in question (moving joints only)."""
    steps = [
        frame_steps(poses.rotations[poses.clip == c], poses.joint_mask)
        for c in np.unique(poses.clip)
    ]
    return float(np.percentile(np.concatenate(steps), q))


@dataclass(frozen=True)
class MotionPath:
    """A motion decoded from the pose latent space.

    Attributes
    ----------
    rotations : (N, J, 3, 3) local joint rotations on the prior's skeleton, one pose a frame.
    fps : frames a second.
    keys : (K, L) the key poses' latent codes; key_frames : (K,) float, where the path passes
        them (frame index; a key past the motion's end has a value > N - 1).
    max_step_deg : the largest joint-angle change between neighbouring frames, degrees.
    bound_deg : the mocap 99th percentile at ``fps`` (`step_bound`), degrees.
    redrawn_keys : how many sampled key poses the ``key_check`` of `animate` refused (each
        drawn again).
    """

    rotations: np.ndarray
    fps: float
    keys: np.ndarray
    key_frames: np.ndarray
    max_step_deg: float
    bound_deg: float
    redrawn_keys: int = 0


def _branch(prior: HumanPrior):
    if prior.pose is None:
        raise InvalidInputError("this model has no pose prior (it was trained without one)")
    return prior.pose


@torch.no_grad()
def encode_poses(prior: HumanPrior, rotations: np.ndarray) -> np.ndarray:
    """(K, J, 3, 3) poses on the prior's skeleton -> (K, L) latent codes."""
    from shapemetric.human.poses import encode

    branch = _branch(prior)
    rotations = np.asarray(rotations, dtype=np.float64)
    features = encode(
        rotations[:, prior.joint_mask], prior.representation, prior.skeleton, prior.joint_mask
    )
    coordinates = branch.coordinates(torch.from_numpy(features.astype(np.float32)))
    if branch.autoencoder is None:
        return coordinates.numpy().astype(np.float64)
    return branch.autoencoder.encode(coordinates).numpy().astype(np.float64)


@torch.no_grad()
def sample_latents(prior: HumanPrior, n: int, seed: int = 0) -> np.ndarray:
    """(n, L) latent codes of ``n`` poses drawn from the prior (as `HumanPrior.sample_poses`)."""
    branch = _branch(prior)
    generator = torch.Generator().manual_seed(int(seed))
    noise = torch.randn(n, branch.config.noise, generator=generator)
    branch.eval()
    return branch.generator(noise).numpy().astype(np.float64)


@torch.no_grad()
def decode_latents(prior: HumanPrior, latents: np.ndarray) -> np.ndarray:
    """(n, L) latent codes -> (n, J, 3, 3) poses on the prior's skeleton."""
    branch = _branch(prior)
    z = torch.from_numpy(np.asarray(latents, dtype=np.float32))
    coordinates = branch.autoencoder.decode(z) if branch.autoencoder is not None else z
    weight = branch.basis.up * branch.scale
    bias = branch.offset + branch.scale * branch.basis.mean
    features = torch.addmm(bias, coordinates, weight).numpy()
    return prior.rotations_from_features(features)


def animate(
    prior: HumanPrior,
    frames: int,
    fps: float = DEFAULT_FPS,
    seed: int = 0,
    keys: int | None = None,
    key_poses: np.ndarray | None = None,
    key_check=None,
) -> MotionPath:
    """A smooth motion of ``frames`` poses through the pose latent space.

    With sampled keys, a key next to a jump of the decoded poses (a joint angle crossing
    a limit: no spacing of the frames smooths it) is drawn again, up to ``REPLANS`` times,
    and the path through the keys is shortened (fewer keys, then a part of the path) until no
    frame-to-frame change exceeds the bound. A motion that cannot be kept within the bound
    (or given key poses with a jump between them) is an InvalidInputError. With a
    ``key_check``, a sampled key pose it refuses is drawn again too (seeded), before the path
    is planned and whenever a key is redrawn for a jump.

    Parameters
    ----------
    prior : a model with a pose prior.
    frames : N >= 2 frames.
    fps : frames a second (sets the jump bound, `step_bound`).
    seed : draws the key poses when ``key_poses`` is None.
    keys : the number of sampled key poses (default: one a second, at least 2).
    key_poses : (K >= 2, J, 3, 3) poses on the prior's skeleton the motion passes through, in
        order; then every key is reached, or InvalidInputError says how many frames it needs.
    key_check : a function of key poses (K, J, 3, 3) returning (K,) bool, False for a pose
        to draw again (e.g. `intersection.key_pose_check`: a body part through another);
        sampled keys only (given ``key_poses`` are the caller's). A key it refuses
        ``REPLANS`` times over is an InvalidInputError.

    """
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 2:
        raise InvalidInputError(f"a motion needs at least 2 frames, not {frames!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"the frame rate must be positive, not {fps}")
    bound = step_bound(fps)
    mask = prior.joint_mask if prior.joint_mask is not None else None
    if key_poses is not None:
        key_poses = np.asarray(key_poses, dtype=np.float64)
        n_joints = prior.skeleton.n_joints if prior.skeleton is not None else None
        if key_poses.ndim != 4 or key_poses.shape[1:] != (n_joints, 3, 3) or len(key_poses) < 2:
            raise InvalidInputError(
                f"key poses should be (K >= 2, {n_joints}, 3, 3) on the model's skeleton, are "
                f"{key_poses.shape}"
            )
        latents = encode_poses(prior, key_poses)
        path = _path(prior, latents, frames, mask)
        needed = int(np.ceil(path[2][-1] / (0.9 * bound))) + 1
        if needed > frames:
            raise InvalidInputError(
                f"{frames} frames at {fps:g} fps are too few to pass through the "
                f"{len(key_poses)} given poses without jumps: give at least {needed} frames"
            )
        if _jump(path, bound) is not None:
            raise InvalidInputError(
                "the given poses cannot be joined without a jump of a joint past its limits; "
                "give poses closer to one another"
            )
        return _frames(prior, latents, frames, fps, bound, mask, path, path[2][-1])
    count = keys if keys is not None else max(2, int(round(frames / fps * KEYS_PER_SECOND)) + 1)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 2:
        raise InvalidInputError(f"a motion needs at least 2 key poses, not {count!r}")
    latents = sample_latents(prior, int(count), seed)
    redrawn = [0]
    if key_check is not None:
        latents = _checked(prior, latents, np.arange(len(latents)), key_check, seed, redrawn)
    budget = 0.9 * bound * (frames - 1)  # margin: the dense measure is a lower bound
    for attempt in range(REPLANS + 1):
        while True:
            path = _path(prior, latents, frames, mask)
            if path[2][-1] <= budget or len(latents) == 2:
                break
            latents = latents[:-1]
        length = min(path[2][-1], budget)
        jump = _jump(path, bound, length)
        if jump is None:
            motion = _frames(prior, latents, frames, fps, bound, mask, path, length)
            if motion.max_step_deg <= bound:
                return dataclasses.replace(motion, redrawn_keys=redrawn[0])
            jump = int(len(latents) - 2)  # (not seen densely): the last segment
        # draw again the key after the jump (seeded: the same seed gives the same motion)
        latents = latents.copy()
        redraw = min(jump + 1, len(latents) - 1)
        latents[redraw] = sample_latents(prior, 1, seed=_replan_seed(seed, attempt))[0]
        if key_check is not None:
            latents = _checked(prior, latents, np.array([redraw]), key_check, seed, redrawn)
    raise InvalidInputError(
        f"no motion of {frames} frames at {fps:g} fps keeps every step within {bound:.1f} "
        f"degrees after {REPLANS} tries (seed {seed}); try another seed or fewer frames"
    )


def _replan_seed(seed: int, attempt: int, salt: int = 7919) -> int:
    """A seed for the ``attempt``-th redrawn key, derived from the motion's seed."""
    return int(np.random.SeedSequence([int(seed), salt, attempt]).generate_state(1)[0])


#: the seeds of keys a key check refuses (apart from those of keys redrawn for jumps)
_CHECK_SALT = 104729


def _checked(prior, latents, index, key_check, seed, redrawn) -> np.ndarray:
    """``latents`` with the keys at ``index`` that ``key_check`` refuses drawn again until it
    accepts them (seeded; ``redrawn[0]`` counts the draws); InvalidInputError after
    ``REPLANS`` draws of one key."""
    latents = latents.copy()
    pending = np.asarray(index)
    for attempt in range(REPLANS + 1):
        accepted = np.asarray(key_check(decode_latents(prior, latents[pending])), dtype=bool)
        if accepted.shape != pending.shape:
            raise InvalidInputError(
                f"the key check gave {accepted.shape} answers for {len(pending)} poses"
            )
        pending = pending[~accepted]
        if pending.size == 0:
            return latents
        if attempt == REPLANS:
            break
        for k, key in enumerate(pending):
            draw = _replan_seed(seed, redrawn[0] + k, _CHECK_SALT)
            latents[key] = sample_latents(prior, 1, seed=draw)[0]
        redrawn[0] += len(pending)
    raise InvalidInputError(
        f"the key check refused {REPLANS} draws of a key pose in a row (seed {seed}); try "
        "another seed"
    )


def _jump(path, bound: float, length: float | None = None) -> int | None:
    """The spline segment (key index) of the first jump of the decoded poses within the first
    ``length`` degrees of the path (all of it when None), or None."""
    u, _, cumulative = path
    steps = np.diff(cumulative)
    if length is not None:
        steps = steps[cumulative[1:] <= length + 1e-9]
    big = np.flatnonzero(steps > JUMP_FRACTION * bound)
    return None if big.size == 0 else int(np.floor(u[big[0]]))


def _path(prior, latents, frames, mask):
    """Dense points of the spline through ``latents``: (parameters, latents, cumulative
    joint-angle length in degrees)."""
    k = len(latents)
    spline = CubicSpline(np.arange(k), latents, bc_type="natural")
    u = np.linspace(0, k - 1, max(_DENSE * frames, 64 * (k - 1)) + 1)
    poses = decode_latents(prior, spline(u))
    length = np.concatenate([[0.0], np.cumsum(frame_steps(poses, mask))])
    return u, spline, length


def _frames(prior, latents, frames, fps, bound, mask, path, length) -> MotionPath:
    u, spline, cumulative = path
    targets = np.linspace(0.0, length, frames)
    parameters = np.interp(targets, cumulative, u)
    rotations = decode_latents(prior, spline(parameters))
    steps = frame_steps(rotations, mask)
    key_length = np.interp(np.arange(len(latents)), u, cumulative)
    scale = (frames - 1) / length if length > 0 else 0.0
    return MotionPath(
        rotations=rotations,
        fps=float(fps),
        keys=latents,
        key_frames=key_length * scale,
        max_step_deg=float(steps.max(initial=0.0)),
        bound_deg=bound,
    )
