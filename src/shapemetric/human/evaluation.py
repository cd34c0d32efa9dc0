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
from .kinematics import forward_kinematics
from .measures import (
    average_pairwise_distance,
    frechet_distance,
    generative_report,
    precision_recall,
)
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


def joint_positions(rotations: np.ndarray, poses: PoseSet) -> np.ndarray:
    """(n, J, 3) rotations -> (n, J, 3) joint positions on the pose set's skeleton, root at the
    origin, in the skeleton's units (the CMU exp-map skeleton's: 1/0.45 inch)."""
    return forward_kinematics(poses.skeleton.offsets, poses.skeleton.parents, rotations)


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
    """Distances (radians, Frobenius over Euler angles), precision/recall (joint positions)
    and joint-angle plausibility of sampled poses.

    Precision and recall are taken on joint positions, not Euler angles: CMU's shoulder and
    thumb angles span the whole circle, and Euler angles jump by 2 pi there, so two nearly
    equal poses can lie far apart. They are measured against the held-out poses and, as
    Kynkäänniemi et al. do, against the training poses the prior learns (as many, evenly
    spaced), since held-out clips may hold other activities than the training clips.
    """
    if (
        prior.skeleton is None
        or not prior.skeleton.same_hierarchy(train.skeleton)
        or not np.array_equal(prior.joint_mask, train.joint_mask)
    ):
        raise InvalidInputError("the poses are on another skeleton than the model's")
    started = time.perf_counter()
    generated = prior.sample_poses(samples, seed=seed)
    sampling = time.perf_counter() - started
    raw = prior.sample_poses(min(samples, 2000), seed=seed, limits=False)
    flat = lambda j: j.reshape(len(j), -1)  # noqa: E731
    generated_joints = joint_positions(generated, train)
    train_joints = joint_positions(train.rotations, train)
    heldout_joints = joint_positions(heldout.rotations, train)
    report = generative_report(
        pose_vectors(generated, train),
        pose_vectors(train.rotations, train),
        pose_vectors(heldout.rotations, train),
        pr_space=(flat(generated_joints), flat(heldout_joints)),
    )
    report["pr_space"] = "joint positions"
    picks = train_picks(train, heldout)
    to_train = precision_recall(flat(train_joints[picks]), flat(generated_joints[: len(picks)]))
    report["train_precision"], report["train_recall"] = to_train["precision"], to_train["recall"]
    ranges = joint_angle_ranges(train)
    all_within = lambda r: float((angles_within(ranges, r, per_pose=True) == 1.0).mean())  # noqa: E731
    report["plausibility"] = {
        "angles_within_mocap_ranges": angles_within(ranges, generated),
        "heldout_angles_within": angles_within(ranges, heldout.rotations),
        "poses_all_angles_within": all_within(generated),
        "heldout_poses_all_angles_within": all_within(heldout.rotations),
        "before_limits_angles_within": angles_within(ranges, raw),
        "before_limits_poses_all_angles_within": all_within(raw),
    }
    report["apd"] = average_pairwise_distance(generated_joints)
    report["fid"] = frechet_distance(flat(generated_joints), flat(heldout_joints))
    report["joint_unit"] = "skeleton units (CMU: 1/0.45 inch)"
    report["reference"] = real_reference(train, heldout, train_joints, heldout_joints, ranges)
    report["sampling_seconds"] = sampling
    return report


def train_picks(train: PoseSet, heldout: PoseSet, max_pr: int = 2000) -> np.ndarray:
    """Indices of evenly spaced training poses, as many as the held-out poses precision and
    recall use: the real set of the measures taken against the training poses."""
    n = min(len(train), len(heldout), max_pr)
    return np.linspace(0, len(train) - 1, n).astype(int)


def real_reference(train: PoseSet, heldout: PoseSet, train_joints, heldout_joints, ranges):
    """The same measures for real poses, the row a generator is read against: the held-out
    poses' own APD and plausibility; against the held-out poses, the training poses taken as
    the 'generated' set (precision/recall, Fréchet distance), and against the training poses,
    the held-out poses."""
    flat = lambda j: j.reshape(len(j), -1)  # noqa: E731
    picks = train_picks(train, heldout)
    pr_real = flat(heldout_joints)[: len(picks)]
    pr = precision_recall(pr_real, flat(train_joints[picks]))
    to_train = precision_recall(flat(train_joints[picks]), pr_real)
    return {
        "samples": int(len(heldout)),
        "apd": average_pairwise_distance(heldout_joints),
        "fid": frechet_distance(flat(train_joints), flat(heldout_joints)),
        "precision": pr["precision"],
        "recall": pr["recall"],
        "train_precision": to_train["precision"],
        "train_recall": to_train["recall"],
        "poses_all_angles_within": float(
            (angles_within(ranges, heldout.rotations, per_pose=True) == 1.0).mean()
        ),
    }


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
    table = "\n".join(lines) + "\n"
    poses = {name: r["poses"] for name, r in results.items() if "apd" in r.get("poses", {})}
    if not poses:
        return table
    rows = [
        "",
        "Poses against real motion capture (APD: mean joint distance between pairs of poses, "
        "diversity; FID: Fréchet distance of joint positions to the held-out poses, squared "
        "skeleton units; precision and recall on joint positions, against the held-out poses "
        "and against as many training poses; the real row: the held-out poses' APD and angles, "
        "the training poses as the generated set against the held-out ones, and the held-out "
        "poses as the generated set against the training ones; angles in range: every Euler "
        "angle inside the training poses' range, after the model's joint limits and before):",
        "",
        "| model | APD | FID | precision | recall | precision (train) | recall (train) | "
        "poses with all angles in range (before limits) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in poses.items():
        p = r["plausibility"]
        before = p.get("before_limits_poses_all_angles_within")
        before = "" if before is None else f" ({before:.3f})"
        rows.append(
            f"| {name} | {r['apd']:.3f} | {r['fid']:.3f} | {r['precision']:.3f} | "
            f"{r['recall']:.3f} | {_value(r, 'train_precision')} | "
            f"{_value(r, 'train_recall')} | {p['poses_all_angles_within']:.3f}{before} |"
        )
    ref = next(iter(poses.values()))["reference"]
    rows.append(
        f"| real | {ref['apd']:.3f} | {ref['fid']:.3f} | {ref['precision']:.3f} | "
        f"{ref['recall']:.3f} | {_value(ref, 'train_precision')} | "
        f"{_value(ref, 'train_recall')} | {ref['poses_all_angles_within']:.3f} |"
    )
    return table + "\n".join(rows) + "\n"


def _value(r: dict, key: str) -> str:
    return f"{r[key]:.3f}" if key in r else "not measured"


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
