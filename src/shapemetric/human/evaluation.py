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
    classifier_two_sample_test,
    frechet_distance,
    generative_report,
    nearest_joint_distances,
    precision_recall,
    set_measures,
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
    prior: HumanPrior,
    train: PoseSet,
    heldout: PoseSet,
    samples: int,
    seed: int = 0,
    temperature: float = 1.0,
    sets: int = 0,
    set_size: int | None = None,
) -> dict:
    """Distances (radians, Frobenius over Euler angles), precision/recall (joint positions)
    and joint-angle plausibility of sampled poses; with ``sets`` > 0 also the realism
    measures of the pose-prior literature.

    Precision and recall are taken on joint positions, not Euler angles: CMU's shoulder and
    thumb angles span the whole circle, and Euler angles jump by 2 pi there, so two nearly
    equal poses can lie far apart. They are measured against the held-out poses and, as
    Kynkäänniemi et al. do, against the training poses the prior learns (as many, evenly
    spaced), since held-out clips may hold other activities than the training clips.
    ``temperature`` scales the generator's draws (`HumanPrior.sample_poses`).

    With ``sets`` > 0, ``realism`` holds `evaluate_realism` over ``sets`` sets of
    ``set_size`` (default `REALISM_SET_SIZE`) poses drawn with ``seed``, and
    ``reference["realism"]`` `real_realism`'s row of real poses; the classifier two-sample
    test is left out (None) where scikit-learn is not installed.
    """
    _check_skeleton(prior, train)
    started = time.perf_counter()
    generated = prior.sample_poses(samples, seed=seed, temperature=temperature)
    sampling = time.perf_counter() - started
    raw = prior.sample_poses(min(samples, 2000), seed=seed, limits=False, temperature=temperature)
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
    if sets:
        size = REALISM_SET_SIZE if set_size is None else set_size
        repeats = C2ST_REPEATS if _has_scikit_learn() else 0
        report["realism"] = evaluate_realism(
            prior, train, heldout, sets, size, repeats, seed=seed, temperature=temperature
        )
        report["reference"]["realism"] = real_realism(train, heldout, sets, size, repeats, seed)
    if temperature != 1.0:
        report["temperature"] = temperature
    return report


def _has_scikit_learn() -> bool:
    from importlib.util import find_spec

    return find_spec("sklearn") is not None


def _check_skeleton(prior: HumanPrior, poses: PoseSet) -> None:
    if (
        prior.skeleton is None
        or not prior.skeleton.same_hierarchy(poses.skeleton)
        or not np.array_equal(prior.joint_mask, poses.joint_mask)
    ):
        raise InvalidInputError("the poses are on another skeleton than the model's")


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


#: the pose-prior literature's protocol (Pose-NDF, NRDF, DPoser): sets of generated poses
REALISM_SETS = 20
REALISM_SET_SIZE = 500
#: repeats of the classifier two-sample test (each on another generated set)
C2ST_REPEATS = 5
#: the sampling temperatures `choose_temperature` tries
TEMPERATURES = tuple(round(0.8 + 0.05 * i, 2) for i in range(15))  # 0.8 .. 1.5


def _set_seed(seed: int, index: int) -> int:
    """The seed of the ``index``-th set drawn with ``seed``."""
    return int(np.random.SeedSequence([int(seed), 4099, int(index)]).generate_state(1)[0])


def evaluate_realism(
    prior: HumanPrior,
    train: PoseSet,
    heldout: PoseSet,
    sets: int = REALISM_SETS,
    size: int = REALISM_SET_SIZE,
    repeats: int = C2ST_REPEATS,
    seed: int = 1,
    temperature: float = 1.0,
) -> dict:
    """Realism of sampled poses as the field measures it, on joint positions.

    - ``sets``: `measures.set_measures` over ``sets`` sets of ``size`` poses, each drawn with
      its own seed: FID to the held-out poses, APD, and d_NN to the held-out and to the
      training poses (mean and standard deviation over the sets);
    - ``c2st``: `measures.classifier_two_sample_test` of the first ``repeats`` sets against
      the held-out poses (as many of each as there are held-out poses) and against the
      training poses (``size`` of each); each value's mean and standard deviation over the
      repeats (0.5: a classifier cannot tell the poses from real ones). None with
      ``repeats`` 0 (the test needs scikit-learn).
    """
    _check_skeleton(prior, train)
    if sets < 1 or size < 2:
        raise InvalidInputError(f"realism needs at least 1 set of 2 poses, not {sets} of {size}")
    drawn = [
        joint_positions(
            prior.sample_poses(size, seed=_set_seed(seed, k), temperature=temperature), train
        )
        for k in range(sets)
    ]
    train_joints = joint_positions(train.rotations, train)
    heldout_joints = joint_positions(heldout.rotations, train)
    vs_heldout = [
        classifier_two_sample_test(poses, heldout_joints, seed=seed + r)["accuracy"]
        for r, poses in enumerate(drawn[:repeats])
    ]
    vs_train = [
        classifier_two_sample_test(poses, train_joints, seed=seed + r)["accuracy"]
        for r, poses in enumerate(drawn[:repeats])
    ]
    return {
        "temperature": temperature,
        "sets": set_measures(drawn, heldout_joints, train_joints),
        "c2st": _c2st(vs_heldout, vs_train),
    }


def _c2st(vs_heldout: list, vs_train: list) -> dict | None:
    if not vs_heldout:
        return None
    return {"heldout": _mean_sd(vs_heldout), "train": _mean_sd(vs_train)}


def real_realism(
    train: PoseSet,
    heldout: PoseSet,
    sets: int = REALISM_SETS,
    size: int = REALISM_SET_SIZE,
    repeats: int = C2ST_REPEATS,
    seed: int = 1,
) -> dict:
    """`evaluate_realism`'s measures for real poses, the row a prior is read against: sets of
    ``size`` training poses (each without repeats, seeded) in place of generated ones, against
    the held-out poses (FID, APD, d_NN to the held-out poses; the C2ST of training against
    held-out poses); d_NN to the training poses is that of the held-out poses (the training
    poses' own would be 0), and the C2ST against the training poses is that of two disjoint
    sets of ``size`` training poses (as real as the training poses can be: 0.5 expected)."""
    train_joints = joint_positions(train.rotations, train)
    heldout_joints = joint_positions(heldout.rotations, train)
    size = min(size, len(train_joints) // 2)
    drawn = [
        train_joints[np.random.default_rng(_set_seed(seed, k)).permutation(len(train_joints))]
        for k in range(sets)
    ]
    measured = set_measures([d[:size] for d in drawn], heldout_joints, train_joints)
    to_train = nearest_joint_distances(heldout_joints, train_joints)
    measured["dnn_train"] = {"mean": float(to_train.mean()), "std": float(to_train.std())}
    measured["dnn_train_of"] = "the held-out poses"
    vs_heldout = [
        classifier_two_sample_test(d[:size], heldout_joints, seed=seed + r)["accuracy"]
        for r, d in enumerate(drawn[:repeats])
    ]
    vs_train = [
        classifier_two_sample_test(d[:size], d[size : 2 * size], seed=seed + r)["accuracy"]
        for r, d in enumerate(drawn[:repeats])
    ]
    return {"sets": measured, "c2st": _c2st(vs_heldout, vs_train)}


def choose_temperature(
    prior: HumanPrior,
    train: PoseSet,
    temperatures=TEMPERATURES,
    samples: int = 2000,
    seed: int = 0,
) -> dict:
    """The sampling temperature chosen on the training poses alone: the one whose poses are
    as diverse as the training poses (the APD of ``samples`` poses nearest the training
    poses' APD). Also gives, for each temperature, the APD and precision and recall against
    the training poses (as many as there are, at most ``samples``), to read what the
    choice costs in precision."""
    _check_skeleton(prior, train)
    train_joints = joint_positions(train.rotations, train)
    target = average_pairwise_distance(train_joints, max_n=samples)
    real = train_joints.reshape(len(train_joints), -1)[:samples]
    rows = []
    for t in temperatures:
        joints = joint_positions(prior.sample_poses(samples, seed=seed, temperature=t), train)
        pr = precision_recall(real, joints.reshape(len(joints), -1)[: len(real)])
        rows.append(
            {
                "temperature": float(t),
                "apd": average_pairwise_distance(joints, max_n=samples),
                "train_precision": pr["precision"],
                "train_recall": pr["recall"],
            }
        )
    best = min(rows, key=lambda r: abs(r["apd"] - target))
    return {"temperature": best["temperature"], "train_apd": target, "candidates": rows}


def _mean_sd(values) -> dict:
    return {"mean": float(np.mean(values)), "std": float(np.std(values)), "n": len(values)}


#: why the share of poses with every joint angle in range is not read as realism
ANGLES_NOTE = (
    "The share of poses with every joint angle inside the training poses' ranges is no longer "
    "read as realism (the JSON keeps it): decoding clips every angle into those ranges, so it "
    "measures the clipping and rates generated poses above real held-out ones."
)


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
        "and against as many training poses; the real row: the held-out poses' APD, the "
        "training poses as the generated set against the held-out ones, and the held-out "
        "poses as the generated set against the training ones):",
        "",
        "| model | APD | FID | precision | recall | precision (train) | recall (train) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in poses.items():
        rows.append(
            f"| {name} | {r['apd']:.3f} | {r['fid']:.3f} | {r['precision']:.3f} | "
            f"{r['recall']:.3f} | {_value(r, 'train_precision')} | "
            f"{_value(r, 'train_recall')} |"
        )
    ref = next(iter(poses.values()))["reference"]
    rows.append(
        f"| real | {ref['apd']:.3f} | {ref['fid']:.3f} | {ref['precision']:.3f} | "
        f"{ref['recall']:.3f} | {_value(ref, 'train_precision')} | "
        f"{_value(ref, 'train_recall')} |"
    )
    rows += ["", ANGLES_NOTE]
    realism = {name: r["realism"] for name, r in poses.items() if "realism" in r}
    if realism:
        real = next(iter(poses.values()))["reference"]["realism"]
        rows += [
            "",
            "Realism as the pose-prior literature measures it (joint positions):",
            "",
            realism_table(realism, real).rstrip("\n"),
        ]
    return table + "\n".join(rows) + "\n"


def realism_table(rows: dict[str, dict], real: dict) -> str:
    """The realism measures of `evaluate_realism` (one row a model) and `real_realism`."""
    first = next(iter(rows.values()), real)
    sets, size = first["sets"]["sets"], first["sets"]["size"]
    repeats = first["c2st"]["heldout"]["n"] if first["c2st"] else 0
    c2st_over = f"C2ST: over the first {repeats}" if repeats else "C2ST: not measured here"
    lines = [
        f"Each value is the mean ± standard deviation over {sets} sets of {size} poses "
        f"({c2st_over}). C2ST: the held-out accuracy of a gradient-boosting "
        "classifier telling the set from real poses (5-fold cross-validation; 0.5: it cannot "
        "tell them apart), against the held-out poses (as many of each as there are held-out "
        "poses) and against the training poses. FID: to the held-out poses, squared skeleton "
        "units; APD and d_NN (each pose's mean joint distance to its nearest real pose) in "
        "skeleton units. The real row: sets of training poses in place of generated ones "
        "(against the held-out poses; against the training poses, two disjoint sets of "
        "training poses, and for d_NN the held-out poses).",
        "",
        "| model | C2ST vs held-out | C2ST vs training | FID | APD | d_NN to held-out | "
        "d_NN to training |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in [*rows.items(), ("real", real)]:
        c, m = r["c2st"], r["sets"]
        to_train = _ms(m["dnn_train"])
        if "dnn_train_of" in m:  # one set of real poses, not sets: no spread over sets
            to_train = f"{m['dnn_train']['mean']:.3f} ({m['dnn_train_of']})"
        c2st = f"{_ms(c['heldout'])} | {_ms(c['train'])}" if c else "not measured | not measured"
        lines.append(
            f"| {name} | {c2st} | {_ms(m['fid'], 1)} | "
            f"{_ms(m['apd'])} | {_ms(m['dnn_heldout'])} | {to_train} |"
        )
    return "\n".join(lines) + "\n"


def _value(r: dict, key: str) -> str:
    return f"{r[key]:.3f}" if key in r else "not measured"


def _ms(s: dict, digits: int = 3) -> str:
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def _plausible(kind: str, r: dict) -> str:
    p = r["plausibility"]
    if kind == "poses":
        return "not read as realism (see below)"
    worst = min(p, key=lambda name: p[name]["within"])
    return f"{p[worst]['within']:.3f} on {worst}, the worst measure"
