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
    from scipy.linalg import sqrtm

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or min(len(a), len(b)) < 2:
        raise InvalidInputError(
            f"a Fréchet distance needs two (n >= 2, D) sets, got {a.shape} and {b.shape}"
        )
    mu = a.mean(0) - b.mean(0)
    sa, sb = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    root = sqrtm(sa @ sb)
    root = np.real(root)
    return float(max(mu @ mu + np.trace(sa + sb - 2.0 * root), 0.0))
