"""Reader for iBUG ``.pts`` landmark files (300-W, Helen, AFW annotations)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError


def read_pts(path: str | os.PathLike[str]) -> np.ndarray:
    """Read an iBUG ``.pts`` file.

    The format is ``version: 1``, ``n_points: K``, ``{``, K lines ``x y``, ``}``, with 1-based
    pixel coordinates (the top-left pixel's centre is (1, 1)).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    (K, 2) float64, **0-based** pixel coordinates (x, y) (the file's values minus 1), as numpy
    indexes images.

    Raises
    ------
    InvalidInputError
        A missing or unreadable file, or one not in the format above (the line is named).
    """
    path = Path(path)
    try:
        lines = [ln.strip() for ln in path.read_text(encoding="utf-8").splitlines()]
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"cannot read landmark file {path}: {exc}") from None
    lines = [ln for ln in lines if ln]
    if len(lines) < 4 or not lines[0].startswith("version:"):
        raise InvalidInputError(f"{path}: not an iBUG .pts file (no 'version:' line)")
    head, _, value = lines[1].partition(":")
    try:
        n = int(value)
    except ValueError:
        n = -1
    if head.strip() != "n_points" or n < 1:
        raise InvalidInputError(f"{path}: line 2 should be 'n_points: K', got {lines[1]!r}")
    if lines[2] != "{" or len(lines) < n + 4 or lines[n + 3] != "}":
        raise InvalidInputError(f"{path}: expected '{{', {n} lines 'x y', '}}'")
    points = np.empty((n, 2))
    for i, line in enumerate(lines[3 : n + 3]):
        parts = line.split()
        try:
            if len(parts) != 2:
                raise ValueError
            points[i] = [float(parts[0]), float(parts[1])]
        except ValueError:
            raise InvalidInputError(
                f"{path}: point {i + 1} should be 'x y', got {line!r}"
            ) from None
    if not np.all(np.isfinite(points)):
        raise InvalidInputError(f"{path}: NaN or inf coordinates")
    return points - 1.0
