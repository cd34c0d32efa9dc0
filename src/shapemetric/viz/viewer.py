"""An interactive 3D viewer of results as one self-contained HTML file (three.js, inlined).

A page shows one panel per mesh, side by side, with linked cameras (turn one, all turn):

* **values** (a saliency map, any per-vertex scalar): coloured through the perceptual
  ``plasma`` map with a colour bar that names the scale (``linear`` over [min, max], ``rank``,
  or ``robust``: the 2nd to 98th percentile, so that a few peaks do not darken the rest), a
  switch between the scales, and feature points as markers with a legend;
* **a match** (``source``, ``target`` and the target -> source map): the source coloured by
  position, the target by the colour of its matched source vertex (colour transfer); a vertex
  picked on either mesh shows its image on the other.

Picking a vertex shows its id and value. The page needs no server and no network: the WebGL
library (three.js, MIT, its licence kept in the page) and the data (base64 arrays) are inside
it. The library is fetched at set-up (``make viewer``) into ``viz/assets/``.
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.viz.colormap import COLOUR_SCALES, ROBUST_PERCENTILES

ASSETS = Path(__file__).with_name("assets")
LIBRARY = ("three.module.min.js", "OrbitControls.js")
LICENCE = "THREE-LICENSE.txt"
#: colour scales the page can switch between, the first the default (``viz.colormap``'s)
VIEWER_SCALES = COLOUR_SCALES
#: colours of the colour map's look-up table
LUT_SIZE = 256


@dataclass(frozen=True)
class MeshView:
    """One panel: a triangle mesh, and what it shows.

    ``values`` (V,) float, a scalar per vertex; ``colours`` (V, 3) uint8, fixed colours (a
    match's colour transfer); ``points`` (K,) int, vertex ids marked (feature points); ``up``
    the mesh's up axis ("x", "y" or "z"; None: ``up_axis``'s guess), drawn upright.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    values: np.ndarray | None = None
    colours: np.ndarray | None = None
    points: np.ndarray | None = None
    up: str | None = None


def _b64(array: np.ndarray, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def _check(view: MeshView) -> dict:
    vertices = np.asarray(view.vertices, dtype=np.float64)
    faces = np.asarray(view.faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise InvalidInputError(f"{view.name}: vertices should be (V, 3), are {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InvalidInputError(f"{view.name}: the viewer needs a triangle mesh")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InvalidInputError(f"{view.name}: a face names a vertex the mesh does not have")
    up = view.up or up_axis(vertices)
    if up not in ("x", "y", "z"):
        raise InvalidInputError(f"{view.name}: up should be x, y or z, is {up!r}")
    panel = {
        "name": view.name,
        "up": up,
        "n": len(vertices),
        "vertices": _b64(vertices, "<f4"),
        "faces": _b64(faces, "<u4"),
    }
    if view.values is not None:
        values = np.asarray(view.values, dtype=np.float64).ravel()
        if values.shape != (len(vertices),) or not np.isfinite(values).all():
            raise InvalidInputError(
                f"{view.name}: {values.size} values for {len(vertices)} vertices, or some are "
                "not finite"
            )
        panel["values"] = _b64(values, "<f4")
    if view.colours is not None:
        colours = np.asarray(view.colours)
        if colours.shape != (len(vertices), 3):
            raise InvalidInputError(f"{view.name}: colours should be ({len(vertices)}, 3)")
        panel["colours"] = _b64(colours, "u1")
    if view.points is not None:
        points = np.asarray(view.points, dtype=np.int64).ravel()
        if points.size and (points.min() < 0 or points.max() >= len(vertices)):
            raise InvalidInputError(f"{view.name}: a feature point names a missing vertex")
        panel["points"] = points.tolist()
    return panel


#: a mesh is taken to stand along its longest side when that side is this many times the
#: next (a body); otherwise along y, the convention of most mesh files
STANDING = 1.4


def up_axis(vertices: np.ndarray) -> str:
    """The axis a mesh stands along: its longest side when clearly longest (a person, z up in
    Blender's files), else y."""
    extent = np.ptp(np.asarray(vertices, dtype=np.float64), axis=0)
    order = np.argsort(extent)[::-1]
    if extent[order[0]] > STANDING * extent[order[1]]:
        return "xyz"[order[0]]
    return "y"


def position_colours(vertices: np.ndarray) -> np.ndarray:
    """(V, 3) uint8 colours that vary smoothly over a shape: its position in its bounding box
    (the source colours of a match)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    low, high = vertices.min(0), vertices.max(0)
    unit = (vertices - low) / np.where(high > low, high - low, 1.0)
    return np.round(40 + 200 * unit).astype(np.uint8)


def _lut() -> list[list[int]]:
    from shapemetric.viz.colormap import DEFAULT_COLORMAP, colours_at

    table = colours_at(np.linspace(0.0, 1.0, LUT_SIZE), DEFAULT_COLORMAP)[:, :3]
    return np.round(table * 255).astype(int).tolist()


def _library() -> tuple[str, str, str]:
    missing = [name for name in (*LIBRARY, LICENCE) if not (ASSETS / name).is_file()]
    if missing:
        raise InvalidInputError(
            "the 3D viewer's WebGL library (three.js) is not installed in this copy of "
            "shapemetric: run `make viewer` (it fetches it with npm)"
        )
    three, orbit = ((ASSETS / name).read_text(encoding="utf-8") for name in LIBRARY)
    return three, orbit, (ASSETS / LICENCE).read_text(encoding="utf-8")


def _data_url(source: str) -> str:
    return "data:text/javascript;base64," + base64.b64encode(source.encode("utf-8")).decode()


def viewer_html(
    views: list[MeshView],
    title: str = "shapemetric",
    match: np.ndarray | None = None,
    scale: str = VIEWER_SCALES[0],
    value_label: str = "value",
) -> str:
    """The page (module notes) of ``views``; with ``match`` (n_target,) source vertex ids, the
    two views are a match's source and target."""
    if not views:
        raise InvalidInputError("nothing to show: give at least one mesh")
    if scale not in VIEWER_SCALES:
        raise InvalidInputError(f"colour scale {scale!r}: choose from {', '.join(VIEWER_SCALES)}")
    panels = [_check(v) for v in views]
    data = {
        "title": title,
        "panels": panels,
        "scales": list(VIEWER_SCALES),
        "scale": scale,
        "robust": list(ROBUST_PERCENTILES),
        "lut": _lut(),
        "valueLabel": value_label,
    }
    if match is not None:
        match = np.asarray(match, dtype=np.int64).ravel()
        if len(views) != 2 or match.shape != (panels[1]["n"],):
            raise InvalidInputError(
                "a match shows two meshes, and its map holds one source vertex per target vertex"
            )
        if match.min() < 0 or match.max() >= panels[0]["n"]:
            raise InvalidInputError("the map names a source vertex the source mesh does not have")
        data["match"] = _b64(match, "<u4")
    three, orbit, licence = _library()
    imports = {
        "three": _data_url(three),
        "three/addons/controls/OrbitControls.js": _data_url(orbit),
    }
    page = (Path(__file__).with_name("viewer.html")).read_text(encoding="utf-8")
    payload = json.dumps(data).replace("</", "<\\/")
    return (
        page.replace("__TITLE__", _escape(title))
        .replace("__LICENCE__", _escape(licence))
        .replace("__IMPORTS__", json.dumps({"imports": imports}))
        .replace("__DATA__", payload)
    )


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def write_viewer(path: str | Path, views: list[MeshView], **options) -> Path:
    """Write ``viewer_html(views, **options)`` to ``path`` atomically."""
    from shapemetric.files import atomic_path

    html = viewer_html(views, **options)
    with atomic_path(path) as temporary:
        temporary.write_text(html, encoding="utf-8")
    return Path(path)
