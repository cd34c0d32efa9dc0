"""``shapemetric view``: turn a result around in 3D, in the browser, or share it as one file."""

from __future__ import annotations

from pathlib import Path

from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts


def configure(verb: str, p) -> None:
    from shapemetric.viz.viewer import VIEWER_SCALES

    p.description = (
        "An interactive 3D view of results: per-vertex values (as `saliency -o` writes them, "
        "in the PLY's quality property, or --values) with a colour bar and a switch of colour "
        "scale, feature points (--points, as `features` writes them), several results side by "
        "side with linked cameras; or, with --map, a match of two meshes shown as colour "
        "transfer, a vertex picked on one shown on the other. The page is one self-contained "
        "HTML file (no server, no network): --html writes it; without --html it is written to "
        "a temporary file and opened in the browser. " + common.FILE_RULE
    )
    p.add_argument("meshes", nargs="+", metavar="MESH", help="result PLY files, or SOURCE TARGET")
    p.add_argument("--map", metavar="MAP.txt", help="a match: one source vertex per target vertex")
    p.add_argument("--values", metavar="VALUES.npy", help="values of the (one) mesh, one a vertex")
    p.add_argument("--points", metavar="POINTS.json", help="feature points of the (one) mesh")
    p.add_argument(
        "--colour-scale",
        choices=VIEWER_SCALES,
        default=VIEWER_SCALES[0],
        help="the scale the page opens with (it can switch): robust spans the 2nd to 98th "
        "percentile, linear [min, max], rank the order",
    )
    p.add_argument("--html", metavar="OUT.html", help="write the page here instead of opening it")
    opts.add_json(p)
    opts.add_quiet(p)
    p.set_defaults(run=run)


def _values(path: Path, n: int):
    """The PLY's per-vertex ``quality`` values, or None when it has none."""
    import numpy as np

    if path.suffix.lower() != ".ply":
        return None
    from plyfile import PlyData

    try:
        vertex = PlyData.read(str(path))["vertex"]
    except Exception:  # not a PLY plyfile reads; the mesh loader said what it is
        return None
    if "quality" not in vertex.data.dtype.names:
        return None
    values = np.asarray(vertex["quality"], dtype=np.float64)
    return values if values.shape == (n,) else None


def _points(path: Path, n: int):
    import json

    from shapemetric.errors import InvalidInputError

    try:
        document = json.loads(path.read_text())
        points = [int(p["vertex"]) for p in document["points"]]
    except (OSError, ValueError, KeyError, TypeError):
        raise InvalidInputError(
            f"--points {path}: not a feature-point file (JSON with points[].vertex, as "
            "`shapemetric features` writes)"
        ) from None
    if any(not 0 <= v < n for v in points):
        raise InvalidInputError(f"--points {path}: a point names a vertex the mesh does not have")
    return points


def _read_map(path: Path, n_target: int, n_source: int):
    """A map file as `match -o` writes it: one 0-based source vertex id per target vertex."""
    import numpy as np

    from shapemetric.errors import InvalidInputError

    try:
        values = np.loadtxt(path, dtype=np.float64, ndmin=1)
    except (OSError, ValueError):
        raise InvalidInputError(
            f"--map {path}: not a map file (one source vertex id a line, as `match` writes)"
        ) from None
    if values.shape != (n_target,) or not np.all(values == np.round(values)):
        raise InvalidInputError(
            f"--map {path}: {values.size} entries; the target has {n_target} vertices, one whole "
            "source vertex id each"
        )
    ids = values.astype(np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= n_source):
        raise InvalidInputError(f"--map {path}: ids outside the source's 0-{n_source - 1}")
    return ids


def run(args) -> int:
    import json
    import tempfile

    import numpy as np

    from shapemetric.errors import InvalidInputError
    from shapemetric.mesh import load_shape
    from shapemetric.viz.viewer import MeshView, write_viewer

    paths = [Path(m) for m in args.meshes]
    out = common.output(args.html, ".html", "--html", paths)
    if (args.values or args.points) and len(paths) != 1:
        raise InvalidInputError("--values and --points describe one mesh: give one MESH")
    if args.map and len(paths) != 2:
        raise InvalidInputError("--map shows a match: give SOURCE and TARGET")
    shapes = [load_shape(p) for p in paths]
    for path, shape in zip(paths, shapes, strict=True):
        if shape.faces is None:
            raise InvalidInputError(f"{path}: the viewer needs a triangle mesh, not a point cloud")
    views, match = [], None
    if args.map:
        match = _read_map(Path(args.map), len(shapes[1].vertices), len(shapes[0].vertices))
        views = [MeshView(f"source: {paths[0].name}", shapes[0].vertices, shapes[0].faces)]
        views.append(MeshView(f"target: {paths[1].name}", shapes[1].vertices, shapes[1].faces))
    else:
        for path, shape in zip(paths, shapes, strict=True):
            n = len(shape.vertices)
            values = _values(path, n)
            if args.values:
                values = np.load(args.values, allow_pickle=False)
                if np.shape(values) != (n,):
                    raise InvalidInputError(
                        f"--values {args.values}: {np.size(values)} values but {path} has {n} "
                        "vertices"
                    )
            points = _points(Path(args.points), n) if args.points else None
            if values is None:
                common.note(args, f"{path}: no per-vertex values; shown in one colour")
            views.append(MeshView(path.name, shape.vertices, shape.faces, values, points=points))
    title = " | ".join(v.name for v in views)
    target = out
    if target is None:
        target = Path(tempfile.mkdtemp(prefix="shapemetric-view-")) / f"{paths[0].stem}.html"
    write_viewer(target, views, title=title, match=match, scale=args.colour_scale)
    if args.json:
        common.emit(json.dumps({"html": str(target), "meshes": [str(p) for p in paths]}))
    if out is None:
        import webbrowser

        opened = webbrowser.open(target.resolve().as_uri())
        common.note(args, f"{'opened' if opened else 'open'} {target} in a browser")
    else:
        common.note(args, f"wrote {target}")
    return 0
