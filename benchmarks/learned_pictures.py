"""The README's pictures of the learned metric, from the bundled bunny only.

Run from the repository root after ``make learned-report``::

    python benchmarks/learned_pictures.py [--model ~/.cache/shapemetric/learned/model]

Writes ``docs/images/bunny_learned_saliency.png`` (the learned map, four views, coloured by
rank: the map is heavy-tailed, and on a linear scale its peak leaves the rest dark) and
``docs/images/bunny_learned_matching.png``: the bunny matched to a bent, re-ordered copy of
itself with ``match --model`` (the spectral map refined beside the learned embeddings),
shown as colour transfer (thesis Fig. 4.2). The copy is
bent about the vertical axis by up to 0.8 rad along its length: a deformation that keeps the
surface's intrinsic geometry, as the poses of a body do.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from shapemetric.cli import main

REPO = Path(__file__).resolve().parent.parent
BUNNY = REPO / "src" / "shapemetric" / "data" / "bunny.ply"
IMAGES = REPO / "docs" / "images"
CACHE = Path(os.environ.get("SHAPEMETRIC_CACHE", Path.home() / ".cache" / "shapemetric"))
BEND = 0.8


def bent_copy(vertices: np.ndarray, seed: int = 0):
    """Vertices bent about the y axis (angle growing linearly along x), and a random order."""
    x = vertices[:, 0]
    angle = BEND * (x - x.min()) / np.ptp(x)
    centre = vertices.mean(axis=0)
    local = vertices - centre
    c, s = np.cos(angle), np.sin(angle)
    bent = (
        np.stack(
            [c * local[:, 0] + s * local[:, 2], local[:, 1], -s * local[:, 0] + c * local[:, 2]],
            axis=1,
        )
        + centre
    )
    order = np.random.default_rng(seed).permutation(len(vertices))
    return bent[order], order


def main_(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", default=str(CACHE / "learned" / "model"))
    args = parser.parse_args(argv)
    saliency = IMAGES / "bunny_learned_saliency.png"
    code = main(
        [
            "saliency",
            str(BUNNY),
            "--method",
            "learned",
            "--model",
            args.model,
            "--samples",
            "1839",
            "--render",
            str(saliency),
            "--colour-scale",
            "rank",
            "--quiet",
        ]
    )
    if code:
        return code
    mesh = trimesh.load(BUNNY, process=False)
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    bent, order = bent_copy(vertices)
    with tempfile.TemporaryDirectory() as folder:
        target = Path(folder) / "bent.ply"
        trimesh.Trimesh(bent, np.argsort(order)[faces], process=False).export(target)
        errors = {}
        picture = str(IMAGES / "bunny_learned_matching.png")
        for label, extra in (
            ("spectral + learned", ["--model", args.model, "--render", picture]),
            ("learned alone", ["--model", args.model, "--learned-only"]),
            ("spectral", []),
        ):
            result = Path(folder) / f"map_{label}.txt"
            code = main(["match", str(BUNNY), str(target), "-o", str(result), *extra])
            if code:
                return code
            correspondence = np.loadtxt(result, dtype=int)
            # Euclidean error on the unbent bunny, over its bounding-box diagonal
            miss = np.linalg.norm(vertices[correspondence] - vertices[order], axis=1)
            errors[label] = float(miss.mean() / np.linalg.norm(np.ptp(vertices, axis=0)))
    print(
        f"wrote {saliency} and the matching picture; mean error over the box diagonal: "
        + ", ".join(f"{k} {v:.3f}" for k, v in errors.items())
    )
    return 0


if __name__ == "__main__":
    sys.exit(main_())
