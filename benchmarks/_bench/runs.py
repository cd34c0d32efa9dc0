"""What the timing and picture scripts share: a command timed as a user runs it, and a
contact sheet of equal tiles."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import numpy as np


def timed(argv: list[str], env: dict | None = None) -> tuple[float, str]:
    """(wall seconds, stdout) of ``argv`` run in a new process; a failed run stops the
    script with the command and the last line of its stderr."""
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, env=env)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        last = done.stderr.strip().splitlines()[-1:]
        raise SystemExit(f"{' '.join(map(str, argv))} failed: {' '.join(last)}")
    return seconds, done.stdout


def write_sheet(tiles: list[np.ndarray], per_row: int, path: Path) -> None:
    """Equal (h, w, 3) uint8 RGB tiles, ``per_row`` to a row (the last padded with black),
    written as one image (its format from ``path``'s suffix)."""
    import cv2

    tiles = list(tiles)
    while len(tiles) % per_row:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i : i + per_row]) for i in range(0, len(tiles), per_row)]
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.vstack(rows)[..., ::-1])
