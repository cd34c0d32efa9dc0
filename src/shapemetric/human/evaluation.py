"""``shapemetric human evaluate``: Table 6.1 and the coverage and plausibility measures.

For each model and each kind of data it draws ``samples`` generated samples and compares them
with the real training data and with held-out real data (`measures.generative_report`), then
checks plausibility: bodies' height, limb proportions and edge-length distortion against the
ranges of the real bodies, poses' Euler joint angles against the ranges seen in the mocap.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InvalidInputError
from .bodies import BodySet
from .measures import generative_report
from .plausibility import (
    body_height,
    body_landmarks,
    body_measures,
    compare_measures,
    edge_length_distortion,
)
from .poses import PoseSet, angles_within, encode, joint_angle_ranges
from .prior import HumanPrior


def pose_vectors(rotations: np.ndarray, poses: PoseSet) -> np.ndarray:
    """(n, J, 3, 3) rotations -> (n, 3 M) Euler angles (radians) of the moving joints: the
    space in which the thesis measures pose distances."""
    return encode(rotations[:, poses.joint_mask], "euler", poses.skeleton, poses.joint_mask)


def evaluate_bodies(
    prior: HumanPrior, train: BodySet, heldout: BodySet, samples: int, seed: int = 0
) -> dict:
    """Distances (metres, Frobenius over all vertices) and plausibility of sampled bodies."""
    if prior.faces is None or not np.array_equal(prior.faces, train.faces):
        raise InvalidInputError("the bodies are on another topology than the model's")
    started = time.perf_counter()
    generated = prior.sample_bodies(samples, seed=seed)
    sampling = time.perf_counter() - started
    flat = lambda v: v.reshape(len(v), -1)  # noqa: E731
    report = generative_report(flat(generated), flat(train.vertices), flat(heldout.vertices))
    report["plausibility"] = body_plausibility(generated[:2000], train, heldout)
    report["sampling_seconds"] = sampling
    return report


def body_plausibility(generated: np.ndarray, train: BodySet, heldout: BodySet) -> dict:
    """Height, limb proportions and edge distortion of generated bodies against the ranges of
    held-out real ones (template: the mean training body). Limb proportions need body
    landmarks; on a topology where none are found only height and distortion are reported."""
    template = train.mean_shape()
    try:
        landmarks = body_landmarks(template)
    except InvalidInputError:

        def measures(v):
            return {
                "height": body_height(v),
                "edge_distortion": edge_length_distortion(v, train.faces, template),
            }
    else:

        def measures(v):
            return body_measures(v, train.faces, template, landmarks)

    return compare_measures(measures(generated), measures(heldout.vertices))


def evaluate_poses(
    prior: HumanPrior, train: PoseSet, heldout: PoseSet, samples: int, seed: int = 0
) -> dict:
    """Distances (radians, Frobenius over Euler angles) and joint-angle plausibility of poses."""
    if (
        prior.skeleton is None
        or not prior.skeleton.same_hierarchy(train.skeleton)
        or not np.array_equal(prior.joint_mask, train.joint_mask)
    ):
        raise InvalidInputError("the poses are on another skeleton than the model's")
    started = time.perf_counter()
    generated = prior.sample_poses(samples, seed=seed)
    sampling = time.perf_counter() - started
    report = generative_report(
        pose_vectors(generated, train),
        pose_vectors(train.rotations, train),
        pose_vectors(heldout.rotations, train),
    )
    ranges = joint_angle_ranges(train)
    report["plausibility"] = {
        "angles_within_mocap_ranges": angles_within(ranges, generated),
        "heldout_angles_within": angles_within(ranges, heldout.rotations),
        "poses_all_angles_within": float(
            (angles_within(ranges, generated, per_pose=True) == 1.0).mean()
        ),
        "heldout_poses_all_angles_within": float(
            (angles_within(ranges, heldout.rotations, per_pose=True) == 1.0).mean()
        ),
    }
    report["sampling_seconds"] = sampling
    return report


def markdown_table(results: dict[str, dict]) -> str:
    """Table 6.1 plus coverage, precision/recall and plausibility, one row per model/kind."""
    lines = [
        "| model | data | samples | to nearest train | to nearest held-out | held-out to "
        "nearest generated | precision | recall | plausible |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, result in results.items():
        for kind in ("bodies", "poses"):
            r = result.get(kind)
            if r is None:
                continue
            lines.append(
                f"| {name} | {kind} | {r['samples']} | {_ms(r['nearest_train'])} | "
                f"{_ms(r['nearest_heldout'])} | {_ms(r['coverage_heldout'])} | "
                f"{r['precision']:.3f} | {r['recall']:.3f} | {_plausible(kind, r)} |"
            )
    return "\n".join(lines) + "\n"


def _ms(s: dict) -> str:
    return f"{s['mean']:.3f} ± {s['std']:.3f}"


def _plausible(kind: str, r: dict) -> str:
    p = r["plausibility"]
    if kind == "poses":
        return (
            f"{p['angles_within_mocap_ranges']:.3f} of joint angles, "
            f"{p['poses_all_angles_within']:.3f} of poses (held-out real: "
            f"{p['heldout_angles_within']:.3f}, {p['heldout_poses_all_angles_within']:.3f})"
        )
    worst = min(p, key=lambda name: p[name]["within"])
    return f"{p[worst]['within']:.3f} on {worst}, the worst measure"
