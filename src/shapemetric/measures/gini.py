"""Lorenz curve and Gini index of a non-negative map (thesis §3.2.4, Fig. 3.3)."""

from __future__ import annotations

import numpy as np


def lorenz_curve(values) -> tuple[np.ndarray, np.ndarray]:
    """The N + 1 points (F_i, L(F_i)) of the Lorenz curve of a non-negative map.

    Parameters
    ----------
    values : (N,) array_like of float >= 0, not all zero.

    Returns
    -------
    fraction : (N + 1,) float, i / N.
    share : (N + 1,) float, share of the total held by the i smallest values.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        raise ValueError("values is empty")
    if not np.all(np.isfinite(v)) or v.min() < 0:
        raise ValueError("values should be finite and non-negative")
    total = v.sum()
    if total == 0:
        raise ValueError("values are all zero")
    share = np.concatenate([[0.0], np.cumsum(np.sort(v)) / total])
    return np.arange(v.size + 1) / v.size, share


def gini_index(values) -> float:
    """One minus twice the area under the Lorenz curve: 0 for a uniform map, 1 - 1/N one-hot."""
    fraction, share = lorenz_curve(values)
    area = np.sum(0.5 * (share[1:] + share[:-1]) * np.diff(fraction))
    return float(1.0 - 2.0 * area)
