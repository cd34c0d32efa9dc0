"""Measures of generated samples against real ones (Table 6.1 and coverage).

Samples are rows of (n, D) arrays compared by Euclidean distance: for bodies that is the
Frobenius norm of the vertex-coordinate difference (metres), for poses that of the Euler-angle
difference (radians), as in thesis §6.3.

- nearest-real distance (Table 6.1): generated -> nearest real; small means realistic, but a
  generator that copies its training set scores 0, so it is also taken against held-out data;
- coverage: held-out real -> nearest generated; small means the generator reaches all of them;
- precision / recall for generative models (Kynkäänniemi et al. 2019): the fraction of
  generated samples inside the real k-NN manifold, and of real samples inside the generated.
"""

from __future__ import annotations

import warnings

import numpy as np

from shapemetric.errors import InvalidInputError


def _distance_blocks(a: np.ndarray, b: np.ndarray, block: int = 2048):
    """Yield (start, rows) with rows the (<= block, m) distances from a's rows to b's.

    Double precision, both centred on b's mean first: the norm expansion
    |x|^2 + |y|^2 - 2 x.y then loses little to cancellation.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    centre = b.mean(0)
    b = b - centre
    b_sq = np.einsum("ij,ij->i", b, b)
    for start in range(0, len(a), block):
        chunk = a[start : start + block] - centre
        chunk_sq = np.einsum("ij,ij->i", chunk, chunk)
        sq = chunk_sq[:, None] + b_sq[None, :] - 2.0 * (chunk @ b.T)
        yield start, np.sqrt(np.maximum(sq, 0.0))


def pairwise_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) Euclidean distances between the rows of a (n, D) and b (m, D)."""
    out = np.empty((len(a), len(b)), dtype=np.float64)
    for start, rows in _distance_blocks(a, b):
        out[start : start + len(rows)] = rows
    return out


def nearest_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) distance from each row of a to its nearest row of b (never all n x m at once)."""
    out = np.empty(len(a), dtype=np.float64)
    for start, rows in _distance_blocks(a, b):
        out[start : start + len(rows)] = rows.min(axis=1)
    return out


def summary(values: np.ndarray) -> dict[str, float]:
    """Mean, standard deviation and median of a set of distances."""
    values = np.asarray(values, dtype=np.float64)
    return {
        "mean": float(values.mean()),
        "std": float(values.std()),
        "median": float(np.median(values)),
    }


def precision_recall(real: np.ndarray, generated: np.ndarray, k: int = 3) -> dict[str, float]:
    """Improved precision and recall (Kynkäänniemi et al. 2019) with k-NN balls.

    precision: fraction of generated samples within the k-NN radius of some real sample;
    recall: fraction of real samples within the k-NN radius of some generated sample.
    """
    if min(len(real), len(generated)) <= k:
        raise InvalidInputError(
            f"precision and recall need more than {k} samples and {k} held-out items; "
            "give more samples or a larger held-out set"
        )
    cross = pairwise_distances(generated, real)  # (g, r)
    real_radii = _knn_radius(pairwise_distances(real, real), k)
    generated_radii = _knn_radius(pairwise_distances(generated, generated), k)
    precision = (cross <= real_radii[None, :]).any(axis=1).mean()
    recall = (cross <= generated_radii[:, None]).any(axis=0).mean()
    return {"precision": float(precision), "recall": float(recall), "k": k}


def _knn_radius(self_distances: np.ndarray, k: int) -> np.ndarray:
    """Distance of each sample to its k-th nearest other sample (column 0 is itself)."""
    return np.partition(self_distances, k, axis=1)[:, k]


def generative_report(
    generated: np.ndarray,
    train: np.ndarray,
    heldout: np.ndarray,
    k: int = 3,
    max_pr: int = 2000,
    pr_space: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict:
    """All distance measures of one generator on one kind of data, as a JSON-able dict.

    Precision/recall uses at most ``max_pr`` samples of each set (its cost is quadratic),
    taken in ``pr_space`` = (generated, heldout) features when given (the same samples in
    another space), else in the space of the distances.
    """
    to_heldout = pairwise_distances(generated, heldout)
    pr_generated, pr_heldout = pr_space if pr_space is not None else (generated, heldout)
    pr_real = pr_heldout[:max_pr]
    pr_generated = pr_generated[: len(pr_real)]
    return {
        "samples": int(len(generated)),
        "nearest_train": summary(nearest_distances(generated, train)),
        "nearest_heldout": summary(to_heldout.min(axis=1)),
        "coverage_heldout": summary(to_heldout.min(axis=0)),
        "train_to_heldout": summary(nearest_distances(heldout, train)),
        **precision_recall(pr_real, pr_generated, k=k),
    }


def average_pairwise_distance(joints: np.ndarray, max_n: int = 2000) -> float:
    """APD, the diversity measure of pose priors (e.g. DPoser, NRDF): the mean over pairs of
    poses of the mean Euclidean distance between their corresponding joints.

    joints : (n, J, 3) joint positions (any unit; the result is in it), n >= 2; the first
    ``max_n`` poses are used (the cost is quadratic).
    """
    joints = np.asarray(joints, dtype=np.float64)[:max_n]
    n = len(joints)
    if joints.ndim != 3 or joints.shape[2] != 3 or n < 2:
        raise InvalidInputError(f"APD needs (n >= 2, J, 3) joint positions, got {joints.shape}")
    total = 0.0
    for i in range(n - 1):
        total += np.linalg.norm(joints[i + 1 :] - joints[i], axis=-1).mean(axis=1).sum()
    return float(total / (n * (n - 1) / 2))


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """FID-style Fréchet distance between Gaussians fitted to the rows of a (n, D) and b (m, D):
    ``|mu_a - mu_b|^2 + tr(S_a + S_b - 2 (S_a S_b)^(1/2))``, in squared units of the data."""
    from scipy.linalg import LinAlgWarning, sqrtm

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or min(len(a), len(b)) < 2:
        raise InvalidInputError(
            f"a Fréchet distance needs two (n >= 2, D) sets, got {a.shape} and {b.shape}"
        )
    mu = a.mean(0) - b.mean(0)
    sa, sb = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    with warnings.catch_warnings():
        # coordinates fixed in every pose (the root's) make the covariances singular, which
        # scipy warns of; their square root is still the one the distance needs
        warnings.simplefilter("ignore", LinAlgWarning)
        root = sqrtm(sa @ sb)
    root = np.real(root)
    return float(max(mu @ mu + np.trace(sa + sb - 2.0 * root), 0.0))


def nearest_joint_distances(generated: np.ndarray, real: np.ndarray, block: int = 32) -> np.ndarray:
    """d_NN of the pose-prior literature (e.g. Pose-NDF, NRDF): for each generated pose, the
    mean Euclidean distance between its joints and those of its nearest real pose, (n,).

    generated : (n, J, 3) and real : (m, J, 3) joint positions (any unit; the result is in
    it); the nearest real pose is the one of least mean joint distance.
    """
    generated = np.asarray(generated, dtype=np.float64)
    real = np.asarray(real, dtype=np.float64)
    if (
        generated.ndim != 3
        or real.ndim != 3
        or generated.shape[1:] != real.shape[1:]
        or generated.shape[2] != 3
        or len(real) == 0
    ):
        raise InvalidInputError(
            f"d_NN needs (n, J, 3) and (m >= 1, J, 3) joint positions, got {generated.shape} "
            f"and {real.shape}"
        )
    out = np.empty(len(generated), dtype=np.float64)
    for start in range(0, len(generated), block):
        chunk = generated[start : start + block, None] - real[None]  # (b, m, J, 3)
        out[start : start + block] = np.linalg.norm(chunk, axis=-1).mean(axis=-1).min(axis=1)
    return out


#: folds of the classifier two-sample test's cross-validation
C2ST_FOLDS = 5


def classifier_two_sample_test(
    a: np.ndarray, b: np.ndarray, seed: int = 0, folds: int = C2ST_FOLDS
) -> dict:
    """C2ST (Lopez-Paz and Oquab 2017): how well a classifier tells set ``a`` from set ``b``.

    The rows of a (n, ...) and b (m, ...) are flattened to vectors; as many of each are taken
    (the first min(n, m) of a random order of each, seeded), labelled by set, and a gradient
    boosting classifier (scikit-learn's ``HistGradientBoostingClassifier``, default settings,
    seeded) is scored on each of ``folds`` stratified folds after training on the others.
    Returns ``accuracy`` (the mean held-out accuracy: 0.5 when the sets cannot be told apart,
    1.0 when they always can), the per-fold accuracies and ``n`` (the samples a set). Needs
    scikit-learn (the ``bench`` extra).
    """
    try:
        from sklearn.ensemble import HistGradientBoostingClassifier
        from sklearn.model_selection import StratifiedKFold, cross_val_score
    except ImportError:  # pragma: no cover - depends on the environment
        raise InvalidInputError(
            "the classifier two-sample test needs scikit-learn: pip install scikit-learn"
        ) from None
    a = np.asarray(a, dtype=np.float64).reshape(len(a), -1)
    b = np.asarray(b, dtype=np.float64).reshape(len(b), -1)
    n = min(len(a), len(b))
    if a.shape[1] != b.shape[1] or n < 2 * folds:
        raise InvalidInputError(
            f"a two-sample test needs two sets of equal width and at least {2 * folds} rows "
            f"each, got {a.shape} and {b.shape}"
        )
    rng = np.random.default_rng(seed)
    a, b = a[rng.permutation(len(a))[:n]], b[rng.permutation(len(b))[:n]]
    x = np.concatenate([a, b])
    y = np.repeat([0, 1], n)
    from threadpoolctl import threadpool_limits  # (a dependency of scikit-learn)

    classifier = HistGradientBoostingClassifier(random_state=seed)
    split = StratifiedKFold(folds, shuffle=True, random_state=seed)
    with threadpool_limits(1):  # small data: OpenMP threads only contend on a busy machine
        scores = cross_val_score(classifier, x, y, cv=split)
    return {"accuracy": float(scores.mean()), "folds": [float(s) for s in scores], "n": int(n)}


def set_measures(sets, heldout: np.ndarray, train: np.ndarray) -> dict:
    """The pose-prior literature's protocol on sets of generated poses: for each set (k, J, 3)
    of ``sets``, the Fréchet distance of its joint positions to the ``heldout`` poses (FID),
    its APD and its mean d_NN to the held-out and to the ``train`` poses (each (m, J, 3));
    returns each measure's mean and standard deviation over the sets, and the set count and
    size."""
    values: dict[str, list[float]] = {"fid": [], "apd": [], "dnn_heldout": [], "dnn_train": []}
    flat = lambda j: np.asarray(j).reshape(len(j), -1)  # noqa: E731
    for poses in sets:
        values["fid"].append(frechet_distance(flat(poses), flat(heldout)))
        values["apd"].append(average_pairwise_distance(poses, max_n=len(poses)))
        values["dnn_heldout"].append(float(nearest_joint_distances(poses, heldout).mean()))
        values["dnn_train"].append(float(nearest_joint_distances(poses, train).mean()))
    out: dict = {
        name: {"mean": float(np.mean(v)), "std": float(np.std(v))} for name, v in values.items()
    }
    out["sets"], out["size"] = len(values["fid"]), int(len(sets[0])) if len(sets) else 0
    return out
