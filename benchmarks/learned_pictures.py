"""The README's pictures of the learned metric, from the bundled bunny only.

Run from the repository root after ``make learned-report`` (``make learned-pictures``)::

    python benchmarks/learned_pictures.py [--model benchmarks/out/learned-metric/model]

Writes ``docs/images/bunny_learned_saliency.png`` (the learned map, four views, coloured by
rank: the map is heavy-tailed, and on a linear scale its peak leaves the rest dark) and
``docs/images/bunny_learned_matching.png``: the bunny matched to a bent, re-ordered copy of
itself as ``shapemetric match --model`` matches (the spectral map refined beside the learned
embeddings), shown as colour transfer (thesis Fig. 4.2). The copy is bent about the vertical
axis by up to 0.8 rad along its length: a deformation that keeps the surface's intrinsic
geometry, as the poses of a body do. All through the library: ``saliency.methods``,
``matching``, ``learned.embedding`` and ``viz.render``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from _bench import pages
from _bench.learned import MODEL

REPO = Path(__file__).resolve().parent.parent
BUNNY = REPO / "src" / "shapemetric" / "data" / "bunny.ply"
IMAGES = REPO / "docs" / "images"
BEND = 0.8
#: points of each draw of the learned saliency (the bunny's vertices, in one draw)
SALIENCY_POINTS = 1839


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


def correspondences(source, target, learned) -> dict:
    """label -> the source vertex of each target vertex, as ``shapemetric match`` maps them
    (told from mirror images by the surfaces' orientation): with the learned embeddings
    beside the spectral ones (``--model``), alone (``--learned-only``) and spectral only."""
    from shapemetric.learned.embedding import ALONE_THETA, LEARNED_THETA, learned_embedding
    from shapemetric.matching.correspond import match
    from shapemetric.matching.embedding import DEFAULT_DIMENSION
    from shapemetric.matching.meshes import match_meshes
    from shapemetric.matching.orientation import surface
    from shapemetric.mesh import validate_shape

    def beside(vertices, faces):
        shape = validate_shape(vertices, faces)
        return learned_embedding(shape, learned, LEARNED_THETA, DEFAULT_DIMENSION)

    meshes = (source.vertices, source.faces, target.vertices, target.faces)
    oriented = {
        "source_surface": surface(source.vertices, source.faces),
        "target_surface": surface(target.vertices, target.faces),
    }
    alone = [
        learned_embedding(s, learned, ALONE_THETA, DEFAULT_DIMENSION) for s in (source, target)
    ]
    return {
        "spectral + learned": match_meshes(*meshes, second=beside).map,
        "learned alone": match(*alone, **oriented),
        "spectral": match_meshes(*meshes).map,
    }


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument(
        "--model", type=Path, default=MODEL, help="the model folder (default %(default)s)"
    )
    args = parser.parse_args(argv)
    from shapemetric.learned.store import load_model
    from shapemetric.mesh import load_shape, validate_shape
    from shapemetric.saliency.methods import saliency_map
    from shapemetric.viz.render import render_correspondence, render_saliency

    learned = load_model(args.model)
    bunny = load_shape(BUNNY)
    saliency = IMAGES / "bunny_learned_saliency.png"
    values = saliency_map(bunny, "learned", model=learned, points=SALIENCY_POINTS).values
    render_saliency(saliency, bunny.vertices, bunny.faces, values, scale="rank")

    bent, order = bent_copy(bunny.vertices)
    target = validate_shape(bent, np.argsort(order)[bunny.faces])
    maps = correspondences(bunny, target, learned)
    picture = IMAGES / "bunny_learned_matching.png"
    render_correspondence(
        picture,
        (bunny.vertices, bunny.faces),
        (target.vertices, target.faces),
        maps["spectral + learned"],
    )
    # Euclidean error on the unbent bunny, over its bounding-box diagonal
    diagonal = np.linalg.norm(np.ptp(bunny.vertices, axis=0))
    errors = {
        label: float(np.linalg.norm(bunny.vertices[p] - bunny.vertices[order], axis=1).mean())
        / diagonal
        for label, p in maps.items()
    }
    print(
        f"wrote {saliency} and {picture}; mean error over the box diagonal: "
        + ", ".join(f"{k} {v:.3f}" for k, v in errors.items())
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
