"""``shapemetric match``: a dense correspondence between two shapes (thesis ch. 4, §4.2.3).

Today the embeddings are the spectral baseline (theta = 0: Laplacian eigenvectors); the learned
metric of chapter 4 (``--model``) is not built yet.
"""

from __future__ import annotations

from pathlib import Path


def add_match(commands) -> None:
    p = commands.add_parser(
        "match", help="vertex correspondence between two shapes (spectral embeddings)",
        description="For each TARGET vertex, the SOURCE vertex it corresponds to: spectral "
        "embeddings (m Laplacian eigenvectors), sign-searched and refined by ZoomOut.",
    )
    p.add_argument("source", help="source mesh")
    p.add_argument("target", help="target mesh")
    p.add_argument("-o", "--output", required=True,
                   help="text file: one 0-based source vertex id per target vertex, in order")
    p.add_argument("--m", type=int, default=30, help="embedding size (30, as §4.4.5)")
    p.set_defaults(run=_run_match)


def _run_match(args) -> int:
    import numpy as np

    from shapemetric.cli import _output
    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_path
    from shapemetric.matching.correspond import match
    from shapemetric.matching.embedding import mesh_embedding
    from shapemetric.mesh import load_shape

    inputs = [Path(args.source), Path(args.target)]
    out = _output(args.output, ".txt", "-o", inputs)
    shapes = [load_shape(path) for path in inputs]
    for path, shape in zip(inputs, shapes, strict=True):
        if shape.faces is None:
            raise InvalidInputError(f"{path}: matching needs a triangle mesh, not a point cloud")
    source, target = (mesh_embedding(s.vertices, s.faces, m=args.m) for s in shapes)
    correspondence = match(source, target)
    with atomic_path(out) as tmp:
        np.savetxt(tmp, correspondence, fmt="%d")
    print(f"wrote {len(correspondence)} correspondences to {out}")
    return 0
