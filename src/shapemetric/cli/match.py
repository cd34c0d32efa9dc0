"""``shapemetric match``: dense correspondence between two meshes (thesis ch. 4).

Embeddings are the spectral baseline (Laplacian eigenvectors) and, with ``--model``, the
saliency-induced embeddings of a learned metric (eq. 4.2), used beside the spectral ones as in
the thesis' §4.4.5 (``--learned-only``: alone).
"""

from __future__ import annotations

import json
from pathlib import Path

from shapemetric.cli import _common as common


def configure(verb: str, p) -> None:
    p.description = (
        "For each TARGET vertex, the SOURCE vertex it corresponds to: spectral embeddings (m "
        "Laplacian eigenvectors), sign-searched, told from mirror images by the surfaces' "
        "orientation and refined by ZoomOut; with --model, then refined in the spectral and the "
        "learned metric's saliency-induced embeddings together. Existing output files are "
        "overwritten."
    )
    p.add_argument("source", help="source mesh")
    p.add_argument("target", help="target mesh")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        help="text file: one 0-based source vertex id per target vertex, in order",
    )
    common.add_matching_options(p)
    p.add_argument("--render", help="PNG: the map as colour transfer, source beside target")
    common.add_json(p)
    common.add_quiet(p)
    p.set_defaults(run=run)


def run(args) -> int:
    import time

    import numpy as np

    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_path
    from shapemetric.matching.correspond import match
    from shapemetric.matching.embedding import mesh_embedding
    from shapemetric.mesh import load_shape

    started = time.perf_counter()
    inputs = [Path(args.source), Path(args.target)]
    out = common.output(args.output, ".txt", "-o", inputs)
    picture = common.output(args.render, ".png", "--render", inputs)
    common.check_renderer(picture)
    learned = common.learned_embedder(args)
    shapes = [load_shape(path) for path in inputs]
    for path, shape in zip(inputs, shapes, strict=True):
        if shape.faces is None:
            raise InvalidInputError(f"{path}: matching needs a triangle mesh, not a point cloud")
        common.check_dimension(args.m, path, len(shape.vertices))
    if args.learned_only:
        source, target = (learned(s, alone=True) for s in shapes)
    else:
        source, target = (mesh_embedding(s.vertices, s.faces, m=args.m) for s in shapes)
    options = {}
    if learned is not None and not args.learned_only:
        options.update(
            source_extra=learned(shapes[0], alone=False),
            target_extra=learned(shapes[1], alone=False),
            extra_weight=args.weight,
        )
    if not args.intrinsic:
        from shapemetric.matching.orientation import surface

        for key, path, shape in zip(
            ("source_surface", "target_surface"), inputs, shapes, strict=True
        ):
            try:
                options[key] = surface(shape.vertices, shape.faces)
            except InvalidInputError as error:
                raise InvalidInputError(f"{path}: {error} (match with --intrinsic)") from None
    correspondence = match(source, target, **options)
    with atomic_path(out) as tmp:
        np.savetxt(tmp, correspondence, fmt="%d")
    if picture is not None:
        from shapemetric.viz.render import render_correspondence

        render_correspondence(
            picture,
            (shapes[0].vertices, shapes[0].faces),
            (shapes[1].vertices, shapes[1].faces),
            correspondence,
        )
    seconds = time.perf_counter() - started
    if args.json:
        summary = {
            "source": str(inputs[0]),
            "target": str(inputs[1]),
            "n_source_vertices": len(shapes[0].vertices),
            "n_target_vertices": len(shapes[1].vertices),
            "embedding": "learned" if args.learned_only else "spectral",
            "learned_beside": learned is not None and not args.learned_only,
            "m": args.m,
            "seconds": round(seconds, 3),
            "outputs": {k: str(v) for k, v in (("map", out), ("render", picture)) if v},
        }
        common.emit(json.dumps(summary))
    common.note(args, f"wrote {len(correspondence)} correspondences to {out} ({seconds:.1f} s)")
    return 0
