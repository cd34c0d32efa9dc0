"""Training the human priors (thesis §6.2.3) into a model directory, with checkpoints."""

from __future__ import annotations

import dataclasses
import hashlib
import time
from pathlib import Path

import numpy as np
import torch

from ..errors import InvalidInputError
from ..progress import progress_bar
from .bodies import BodySet
from .branch import Branch, BranchConfig, BranchTrainer
from .poses import REPRESENTATIONS, PoseSet, joint_angle_ranges, joint_orders
from .prior import HumanPrior, read_losses, read_prior, save_prior


@dataclasses.dataclass
class TrainSettings:
    """What ``shapemetric human train`` controls."""

    steps: int = 20000  # training cycles per branch
    seed: int = 0
    method: str = "latent"  # "latent" (ours, §6.2) or "geometry" (the Fig. 6.4 baseline)
    #: pose features; measured best (docs/decisions/pose-representation.md)
    representation: str = "expmap"
    checkpoint_every: int = 2000
    log_every: int = 50
    device: str = "cpu"
    threads: int = 1  # the networks are small: one thread is fastest, and far more robust
    #                   to a busy machine (measured 20x faster than two under contention)
    shape_latent: int = 16
    pose_latent: int = 32
    # weight of the pose generator's loss from a discriminator on joint positions (latent
    # method; 0: the latent discriminator alone, as in the thesis); measured to help, see
    # docs/decisions/human-training.md
    pose_joint_weight: float = 1.0

    def __post_init__(self):
        if self.steps <= 0:
            raise InvalidInputError(f"--steps must be positive, not {self.steps}")
        if self.representation not in REPRESENTATIONS:
            raise InvalidInputError(
                f"unknown pose representation {self.representation!r}; "
                f"choose from {', '.join(REPRESENTATIONS)}"
            )
        if self.method not in ("latent", "geometry"):
            raise InvalidInputError(f"unknown method {self.method!r}: latent or geometry")


def fingerprint(array: np.ndarray) -> str:
    """A short content hash, so a resumed run can check it sees the same data."""
    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()[:16]


def train(
    directory: Path,
    bodies: BodySet | None,
    poses: PoseSet | None,
    settings: TrainSettings,
    *,
    resume: bool = False,
    progress: bool = True,
) -> HumanPrior:
    """Train (or continue training) the shape and/or pose prior; returns the trained prior.

    Checkpoints go to ``directory`` every ``settings.checkpoint_every`` steps and at the end;
    with ``resume`` the run continues from the directory's checkpoint up to ``settings.steps``.
    """
    if bodies is None and poses is None:
        raise InvalidInputError("give bodies, poses or both to train on")
    threads = torch.get_num_threads()
    torch.set_num_threads(settings.threads)
    try:
        with torch.random.fork_rng(devices=[]):  # seeded here; the caller's RNG is untouched
            return _train(Path(directory), bodies, poses, settings, resume, progress)
    finally:
        torch.set_num_threads(threads)


def _train(directory, bodies, poses, settings, resume, progress) -> HumanPrior:
    torch.manual_seed(settings.seed)
    data: dict[str, torch.Tensor] = {}
    provenance: dict[str, dict] = {}
    if bodies is not None:
        flat = bodies.vertices.reshape(len(bodies.vertices), -1).astype(np.float32)
        data["shape"] = torch.from_numpy(flat)
        provenance["bodies"] = {
            **bodies.provenance,
            "count": len(flat),
            "fingerprint": fingerprint(flat),
        }
    if poses is not None:
        features = poses.features(settings.representation).astype(np.float32)
        data["pose"] = torch.from_numpy(features)
        provenance["poses"] = {
            **poses.source,
            "count": len(features),
            "fingerprint": fingerprint(features),
        }

    if resume:
        prior, state = read_prior(directory, device=settings.device)
        _check_resumable(prior, provenance, settings)
        done = int(prior.info.get("steps", 0))
        losses = read_losses(directory)
        losses = [row for row in losses if row["step"] <= done]
    else:
        if (directory / "config.json").exists():
            raise InvalidInputError(
                f"{directory}: already holds a model; use --resume or another --out"
            )
        prior = _new_prior(bodies, poses, data, settings)
        state, done, losses = None, 0, []
    branches = {name: getattr(prior, name) for name in data}
    for branch in branches.values():
        branch.to(settings.device)
    trainers = {
        name: BranchTrainer(branches[name], data[name].to(settings.device)) for name in branches
    }
    generator = torch.Generator().manual_seed(settings.seed)
    if state is not None:
        for name, trainer in trainers.items():
            trainer.load_state_dict(state["optimisers"][name])
        generator.set_state(state["rng_state"])
    prior.info.update(
        settings=dataclasses.asdict(settings),
        provenance=provenance,
        steps=done,
    )
    for branch in branches.values():
        branch.train()

    def checkpoint(step: int, elapsed: float) -> None:
        prior.info["steps"] = step
        prior.info["train_seconds"] = prior.info.get("train_seconds", 0.0) + elapsed
        save_prior(
            directory,
            prior,
            losses=losses,
            rng_state=generator.get_state(),
            optimisers={name: t.state_dict() for name, t in trainers.items()},
        )

    bar = progress_bar(
        settings.steps - done, f"training {settings.method} priors", progress, unit="cycle"
    )
    started = time.perf_counter()
    for step in range(done + 1, settings.steps + 1):
        row: dict[str, float] = {"step": step}
        for name, trainer in trainers.items():
            for key, value in trainer.step(generator).items():
                row[f"{name}_{key}"] = value
        if step % settings.log_every == 0 or step == settings.steps:
            losses.append(row)
        if step % settings.checkpoint_every == 0 and step != settings.steps:
            now = time.perf_counter()
            checkpoint(step, now - started)
            started = now
        bar.update(1)
    bar.close()
    checkpoint(settings.steps, time.perf_counter() - started)
    for branch in branches.values():
        branch.eval()
    return prior


def _new_prior(bodies, poses, data, settings: TrainSettings) -> HumanPrior:
    branches: dict[str, Branch] = {}
    variance = {}
    for name, tensor in data.items():
        latent = settings.shape_latent if name == "shape" else settings.pose_latent
        joints = {}
        if name == "pose" and settings.method == "latent" and settings.pose_joint_weight:
            joints = dict(
                joint_weight=settings.pose_joint_weight,
                parents=tuple(poses.skeleton.parents),
                moving=tuple(poses.joints),
                representation=settings.representation,
                orders=tuple(joint_orders(poses.skeleton, poses.joint_mask)),
            )
        config = BranchConfig(
            kind=name,
            method=settings.method,
            dim=tensor.shape[1],
            rank=64 if name == "shape" else tensor.shape[1],
            latent=latent,
            noise=latent,
            **joints,
        )
        branches[name] = Branch(config)
        if joints:
            offsets = torch.as_tensor(poses.skeleton.offsets, dtype=torch.float32)
            branches[name].joints.offsets.copy_(offsets)
        variance[name] = branches[name].fit_normalisation(tensor)
    return HumanPrior(
        shape=branches.get("shape"),
        pose=branches.get("pose"),
        representation=settings.representation if poses is not None else None,
        faces=bodies.faces if bodies is not None else None,
        skeleton=poses.skeleton if poses is not None else None,
        joint_mask=poses.joint_mask if poses is not None else None,
        info={"basis_variance_kept": variance},
        limits=joint_angle_ranges(poses) if poses is not None else None,
    )


def _check_resumable(prior: HumanPrior, provenance: dict, settings: TrainSettings) -> None:
    previous = prior.info.get("provenance", {})
    for key, now in provenance.items():
        if previous.get(key, {}).get("fingerprint") != now["fingerprint"]:
            raise InvalidInputError(
                f"--resume: the {key} differ from those the model was trained on"
            )
    if set(previous) != set(provenance):
        raise InvalidInputError(
            "--resume: give the same kinds of data as the first run "
            f"({', '.join(sorted(previous))})"
        )
    old = prior.info.get("settings", {})
    for key in ("method", "representation", "seed"):
        if key in old and old[key] != getattr(settings, key):
            raise InvalidInputError(f"--resume: --{key} was {old[key]!r} in the first run")
    if int(prior.info.get("steps", 0)) >= settings.steps:
        raise InvalidInputError(
            f"--resume: the model already has {prior.info.get('steps')} "
            f"steps; ask for more than that with --steps"
        )
