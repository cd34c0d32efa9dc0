"""A trained human prior on disk: a model directory, and the sampling API on top of it.

A model directory holds

- ``config.json``: format name and version, each branch's :class:`BranchConfig`, the pose
  representation, training settings, the steps done and the data provenance;
- ``checkpoint.pt``: network weights, optimiser states and random-generator state (written
  atomically; ``--resume`` continues from it);
- ``losses.csv``: one row per logged step;
- ``topology.npz``: the body faces (bodies are written on this topology);
- ``skeleton.bvh``: the pose skeleton in its rest pose (poses are written on it);
- ``skeleton.npz``: the joints the pose branch models and their joint limits (the range of
  each Euler angle in the training poses), which decoding keeps every sample inside.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import torch

from ..errors import InvalidInputError
from ..files import atomic_path, read_model_config, save_torch
from .branch import Branch, BranchConfig
from .bvh import Skeleton, motion_from_rotations, read_bvh, write_bvh
from .poses import AngleRanges, clamp_to_ranges, decode, joint_orders

FORMAT = "shapemetric-human-prior"
VERSION = 1


@dataclasses.dataclass
class HumanPrior:
    """Shape and/or pose branch plus what is needed to write their samples as files."""

    shape: Branch | None
    pose: Branch | None
    representation: str | None  # pose features: "euler", "expmap" or "rot6d"
    faces: np.ndarray | None  # (F, 3) body topology
    skeleton: Skeleton | None  # pose skeleton
    joint_mask: np.ndarray | None  # (J,) bool: joints the pose branch models
    info: dict = dataclasses.field(default_factory=dict)  # steps, provenance, settings
    limits: AngleRanges | None = None  # joint limits of the moving joints (None: unlimited)

    @property
    def method(self) -> str:
        branch = self.shape or self.pose
        return branch.config.method

    # -- sampling --------------------------------------------------------------------------
    @torch.no_grad()
    def sample_bodies(self, n: int, seed: int = 0, batch: int = 4096) -> np.ndarray:
        """(n, V, 3) float32 body vertices (metres), the same for the same seed."""
        branch = _require(self.shape, "body")
        flat = _sample(branch, n, seed, batch)
        return flat.reshape(n, -1, 3)

    @torch.no_grad()
    def sample_pose_features(
        self, n: int, seed: int = 0, batch: int = 4096, temperature: float = 1.0
    ) -> np.ndarray:
        """(n, D) pose feature vectors in the branch's representation; ``temperature``
        scales the generator's normal draws (1: the prior as trained; above 1 more diverse
        poses, below 1 fewer: the truncation of Brock et al. 2019)."""
        return _sample(_require(self.pose, "pose"), n, seed, batch, temperature)

    def sample_poses(
        self, n: int, seed: int = 0, limits: bool = True, temperature: float = 1.0
    ) -> np.ndarray:
        """(n, J, 3, 3) local joint rotations on the skeleton (root and fixed joints: I);
        ``limits`` False gives the network's poses before the joint limits are applied;
        ``temperature`` as in `sample_pose_features`."""
        features = self.sample_pose_features(n, seed, temperature=temperature)
        return self.rotations_from_features(features, limits)

    def rotations_from_features(self, features: np.ndarray, limits: bool = True) -> np.ndarray:
        """(n, D) pose features -> (n, J, 3, 3) rotations on the whole skeleton, each Euler
        angle clipped into the model's joint limits (when it has them and ``limits``)."""
        moving = decode(features, self.representation, self.skeleton, self.joint_mask)
        if limits and self.limits is not None:
            moving = clamp_to_ranges(self.limits, moving)
        full = np.tile(np.eye(3), (len(features), len(self.joint_mask), 1, 1))
        full[:, self.joint_mask] = moving
        return full


def _require(branch: Branch | None, what: str) -> Branch:
    if branch is None:
        raise InvalidInputError(f"this model has no {what} prior (it was trained without one)")
    return branch


def _sample(branch: Branch, n: int, seed: int, batch: int, temperature: float = 1.0) -> np.ndarray:
    if n <= 0:
        raise InvalidInputError(f"the sample count must be positive, not {n}")
    if not (np.isfinite(temperature) and temperature > 0):
        raise InvalidInputError(f"the temperature must be positive, not {temperature}")
    generator = torch.Generator().manual_seed(seed)
    noise = torch.randn(n, branch.config.noise, generator=generator)  # all at once: the
    device = branch.offset.device  # draws do not depend on the batch size
    if temperature != 1.0:
        noise *= float(temperature)
    branch.eval()
    out = np.empty((n, branch.config.dim), dtype=np.float32)
    for start in range(0, n, batch):
        chunk = noise[start : start + batch].to(device)
        if device.type == "cpu":
            branch.sample(chunk, out=torch.from_numpy(out[start : start + len(chunk)]))
        else:
            out[start : start + len(chunk)] = branch.sample(chunk).cpu().numpy()
    return out


# -- the model directory ---------------------------------------------------------------------
def save_prior(
    directory: Path,
    prior: HumanPrior,
    *,
    optimisers: dict | None = None,
    rng_state: torch.Tensor | None = None,
    losses: list[dict] | None = None,
) -> None:
    """Write (or overwrite) every file of a model directory, each one atomically."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    config = {
        "format": FORMAT,
        "version": VERSION,
        "representation": prior.representation,
        "branches": {
            name: dataclasses.asdict(branch.config)
            for name, branch in (("shape", prior.shape), ("pose", prior.pose))
            if branch is not None
        },
        "info": prior.info,
    }
    state = {
        "shape": prior.shape.state_dict() if prior.shape is not None else None,
        "pose": prior.pose.state_dict() if prior.pose is not None else None,
        "optimisers": optimisers or {},
        "rng_state": rng_state,
    }
    save_torch(state, directory / "checkpoint.pt")
    if prior.faces is not None:
        with atomic_path(directory / "topology.npz") as tmp:
            np.savez(tmp, faces=prior.faces.astype(np.int32))
    if prior.skeleton is not None:
        limits = {}
        if prior.limits is not None:
            limits = {"limit_low": prior.limits.low, "limit_high": prior.limits.high}
        with atomic_path(directory / "skeleton.npz") as tmp:
            np.savez(tmp, joint_mask=prior.joint_mask, **limits)
        write_bvh(directory / "skeleton.bvh", _rest_motion(prior.skeleton))
    if losses is not None:
        with atomic_path(directory / "losses.csv") as tmp:
            _write_losses(tmp, losses)
    with atomic_path(directory / "config.json") as tmp:  # last: a complete directory
        tmp.write_text(json.dumps(config, indent=2) + "\n")


def load_prior(model: str | os.PathLike | None = None) -> HumanPrior:
    """The human prior in folder ``model`` (``human train``'s), or the bundled one when
    ``model`` is None or ``"default"``; read once a process (``models.cached``), on the CPU.

    >>> prior = load_prior()                                  # doctest: +SKIP
    """
    from shapemetric import models

    folder = models.resolve(model, "human", "a human prior folder (shapemetric human train)")
    return models.cached(folder, _read_prior_only)


def _read_prior_only(directory: Path) -> HumanPrior:
    return read_prior(directory)[0]


def read_prior(directory: Path, device: str = "cpu") -> tuple[HumanPrior, dict]:
    """Read a model directory, every time (``load_prior`` reads each once); returns the prior
    and the raw checkpoint (for resuming)."""
    directory = Path(directory)
    config = read_model_config(
        directory, FORMAT, VERSION, "shapemetric human prior", "shapemetric human train"
    )
    try:
        state = torch.load(directory / "checkpoint.pt", map_location=device, weights_only=True)
        branches = {}
        for name, fields in config["branches"].items():
            branch = Branch(BranchConfig(**fields))
            branch.load_state_dict(state[name])
            branches[name] = branch.to(device)
    except (OSError, KeyError, TypeError, RuntimeError, ValueError) as error:
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise InvalidInputError(f"{directory}: damaged model checkpoint ({message})") from None
    faces = skeleton = joint_mask = limits = None
    if "shape" in branches:
        faces = _load_array(directory / "topology.npz", "faces")
    if "pose" in branches:
        skeleton = read_bvh(directory / "skeleton.bvh").skeleton
        joint_mask = _load_array(directory / "skeleton.npz", "joint_mask").astype(bool)
        limits = _load_limits(directory / "skeleton.npz", skeleton, joint_mask)
    prior = HumanPrior(
        shape=branches.get("shape"),
        pose=branches.get("pose"),
        representation=config.get("representation"),
        faces=faces,
        skeleton=skeleton,
        joint_mask=joint_mask,
        info=config.get("info", {}),
        limits=limits,
    )
    return prior, state


def _load_limits(path: Path, skeleton: Skeleton, joint_mask: np.ndarray) -> AngleRanges | None:
    """The joint limits of a model's ``skeleton.npz`` (None for a model saved without them)."""
    with np.load(path) as data:
        if "limit_low" not in data:
            return None
        low, high = data["limit_low"], data["limit_high"]
    joints = np.flatnonzero(joint_mask)
    if low.shape != (len(joints), 3) or high.shape != low.shape:
        raise InvalidInputError(f"{path}: joint limits of {low.shape}, not ({len(joints)}, 3)")
    return AngleRanges(joints, joint_orders(skeleton, joint_mask), low, high)


def read_losses(directory: Path) -> list[dict]:
    """The rows of a model directory's ``losses.csv`` (empty if it has none)."""
    path = Path(directory) / "losses.csv"
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        rows = [
            {k: (float(v) if v not in ("", None) else None) for k, v in row.items()}
            for row in csv.DictReader(handle)
        ]
    for row in rows:
        row["step"] = int(row["step"])
    return rows


def _write_losses(path: Path, losses: list[dict]) -> None:
    fields = ["step"] + sorted({k for row in losses for k in row} - {"step"})
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(losses)


def _load_array(path: Path, key: str) -> np.ndarray:
    try:
        with np.load(path) as data:
            return data[key]
    except (OSError, KeyError, ValueError) as error:
        raise InvalidInputError(f"{path}: missing or unreadable ({error})") from None


def _rest_motion(skeleton: Skeleton):
    """One frame of the skeleton at rest (no rotation, root at the origin)."""
    rotations = np.tile(np.eye(3), (1, len(skeleton.names), 1, 1))
    return motion_from_rotations(skeleton, rotations, np.zeros((1, 3)), frame_time=0.25)
