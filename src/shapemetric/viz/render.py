"""Headless pictures of a saliency map: VTK off-screen rendering through pyvista."""

from __future__ import annotations

import os

import numpy as np

from shapemetric.files import atomic_path
from shapemetric.viz.colormap import (
    DEFAULT_COLORMAP,
    DEFAULT_SCALE,
    ROBUST_PERCENTILES,
    colour_positions,
    scale_range,
)

#: camera azimuths (degrees about the up axis y) of the panels, left to right, top to bottom
VIEW_AZIMUTHS = (0.0, 90.0, 180.0, 270.0)

INSTALL_HINT = "pip install 'shapemetric[render]'"

#: feature-point markers: a green that stands apart from every colour of ``plasma``
MARKER_COLOUR = (0.1, 0.85, 0.3)


def _import_pyvista():
    try:
        import pyvista
        import vtk
    except ImportError:
        raise ImportError(f"rendering needs pyvista: {INSTALL_HINT}") from None
    vtk.vtkObject.GlobalWarningDisplayOff()
    vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_OFF)
    pyvista.OFF_SCREEN = True
    return pyvista


def vtk_cells(faces: np.ndarray) -> np.ndarray:
    """(F, 3) triangles -> VTK's flat cell array (3, i, j, k, 3, ...), int64."""
    faces = np.asarray(faces)
    return np.hstack([np.full((len(faces), 1), 3), faces]).astype(np.int64).ravel()


def write_screenshot(plotter, path: str | os.PathLike) -> np.ndarray:
    """Render ``plotter`` into a PNG at ``path`` atomically, close it; (H, W, 3) uint8."""
    with atomic_path(path) as temporary:
        image = plotter.screenshot(str(temporary), return_img=True)
    plotter.close()
    return image


def render_saliency(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray | None,
    values: np.ndarray,
    colormap: str = DEFAULT_COLORMAP,
    panel_size: int = 480,
    markers: np.ndarray | None = None,
    scale: str = DEFAULT_SCALE,
    label: str = "saliency",
) -> np.ndarray:
    """Render the coloured shape from four sides into one PNG, with a colour bar that says
    what the colours mean (``label``, the scale and its end values), written atomically.

    Parameters
    ----------
    path : output .png
    vertices : (V, 3) float; faces : (F, 3) int or None (points are drawn as spheres).
    values : (V,) float, coloured with ``colormap`` by ``scale`` (``robust``: the 2nd to
        98th percentile; ``linear``: [min, max]; ``rank``: by rank;
        ``viz.colormap.colour_positions``).
    panel_size : int, pixels per panel side.
    markers : (k, 3) float, optional
        Points to mark with small green spheres (feature points), same units as vertices.

    Returns
    -------
    (H, W, 3) uint8, the picture written.
    """
    pv = _import_pyvista()
    vertices = np.asarray(vertices, dtype=np.float64)
    if faces is None:
        data = pv.PolyData(vertices)
    else:
        data = pv.PolyData(vertices, vtk_cells(faces))
    data.point_data["saliency"] = colour_positions(values, scale)
    rows, cols = 2, 2
    plotter = pv.Plotter(
        off_screen=True,
        shape=(rows, cols),
        window_size=(cols * panel_size, rows * panel_size),
        border=False,
    )
    center = vertices.mean(axis=0)
    radius = np.linalg.norm(vertices - center, axis=1).max()
    marker_glyphs = None
    if markers is not None and len(markers):
        marker_glyphs = pv.PolyData(np.asarray(markers, dtype=np.float64)).glyph(
            geom=pv.Sphere(radius=0.025 * radius), scale=False, orient=False
        )
    clim = (0.0, 1.0)
    for panel, azimuth in enumerate(VIEW_AZIMUTHS):
        plotter.subplot(panel // cols, panel % cols)
        plotter.set_background("white")
        plotter.add_mesh(
            data.copy(),
            scalars="saliency",
            cmap=colormap,
            clim=clim,
            show_scalar_bar=False,
            smooth_shading=faces is not None,
            point_size=6.0,
            render_points_as_spheres=faces is None,
        )
        if marker_glyphs is not None:
            plotter.add_mesh(marker_glyphs.copy(), color=MARKER_COLOUR, smooth_shading=True)
        angle = np.radians(azimuth)
        direction = np.array([np.sin(angle), 0.25, np.cos(angle)])
        direction /= np.linalg.norm(direction)
        plotter.camera.focal_point = center
        plotter.camera.position = center + 3.2 * radius * direction
        plotter.camera.up = (0.0, 1.0, 0.0)
        plotter.reset_camera()
        plotter.camera.zoom(1.15)
    return _with_colour_bar(plotter, path, values, scale, colormap, label)


#: panels a row of ``render_views`` holds before it starts another
VIEWS_PER_ROW = 4
#: the half-height a ``render_views`` panel shows, in view radii (room for its title)
VIEW_MARGIN = 1.12


def render_views(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray,
    values: np.ndarray,
    views,
    colormap: str = DEFAULT_COLORMAP,
    panel_size: int = 480,
    scale: str = DEFAULT_SCALE,
    label: str = "saliency",
    titles: list[str] | None = None,
) -> np.ndarray:
    """The coloured mesh seen by given cameras, one panel each (left to right, at most
    ``VIEWS_PER_ROW`` a row), with ``render_saliency``'s colour bar, into one PNG written
    atomically.

    Parameters
    ----------
    views : cameras with ``position``, ``focal_point``, ``up`` ((3,) input units) and
        ``radius`` (the half-height a parallel projection shows), such as
        ``saliency.viewpoint.View``; drawn with a parallel projection.
    titles : one line per panel, optional.

    Returns
    -------
    (H, W, 3) uint8, the picture written.
    """
    pv = _import_pyvista()
    views = list(views)
    if not views:
        raise ValueError("no views to render")
    vertices = np.asarray(vertices, dtype=np.float64)
    data = pv.PolyData(vertices, vtk_cells(faces))
    data.point_data["saliency"] = colour_positions(values, scale)
    cols = min(len(views), VIEWS_PER_ROW)
    rows = -(-len(views) // cols)
    plotter = pv.Plotter(
        off_screen=True,
        shape=(rows, cols),
        window_size=(cols * panel_size, rows * panel_size),
        border=False,
    )
    for panel, view in enumerate(views):
        plotter.subplot(panel // cols, panel % cols)
        plotter.set_background("white")
        plotter.add_mesh(
            data.copy(),
            scalars="saliency",
            cmap=colormap,
            clim=(0.0, 1.0),
            show_scalar_bar=False,
            smooth_shading=True,
        )
        if titles is not None:
            plotter.add_text(
                titles[panel], position=(12, panel_size - 30), font_size=10, color="black"
            )
        camera = plotter.camera
        camera.parallel_projection = True
        camera.focal_point = tuple(float(x) for x in view.focal_point)
        camera.position = tuple(float(x) for x in view.position)
        camera.up = tuple(float(x) for x in view.up)
        camera.parallel_scale = VIEW_MARGIN * float(view.radius)
        plotter.renderer.ResetCameraClippingRange()
    for row in range(rows):  # empty panels of a last row left white
        for col in range(cols):
            if row * cols + col >= len(views):
                plotter.subplot(row, col)
                plotter.set_background("white")
    return _with_colour_bar(plotter, path, values, scale, colormap, label)


def _with_colour_bar(plotter, path, values, scale, colormap, label) -> np.ndarray:
    """(H, W, 3) uint8: the plotter's picture (then closed) over its colour bar, written to
    ``path`` as PNG."""
    from PIL import Image

    picture = plotter.screenshot(return_img=True)
    plotter.close()
    bar = colour_bar(picture.shape[1], values, scale, colormap, label)
    image = np.vstack([picture[..., :3], bar])
    with atomic_path(path) as temporary:
        Image.fromarray(image).save(temporary, format="PNG")
    return image


def colour_bar(width: int, values, scale: str, colormap: str, label: str) -> np.ndarray:
    """(H, width, 3) uint8: a horizontal colour bar, its end values and what they mean."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    low, high = scale_range(values, scale)
    dpi = 100
    figure = Figure(figsize=(width / dpi, 0.9), dpi=dpi)
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_axes((0.2, 0.38, 0.6, 0.24))
    axes.imshow(np.linspace(0, 1, 256)[None, :], aspect="auto", cmap=colormap)
    axes.set_yticks([])
    axes.set_xticks([0, 255])
    if scale == "rank":
        axes.set_xticklabels(["lowest", "highest"], fontsize=9)
        what = f"{label}, by rank"
    else:
        axes.set_xticklabels([f"{low:.3g}", f"{high:.3g}"], fontsize=9)
        low_rank, high_rank = (_ordinal(p) for p in ROBUST_PERCENTILES)
        what = f"{label}, {low_rank} to {high_rank} percentile"
        if scale == "linear":
            what = f"{label}, min to max"
    axes.set_title(what, fontsize=9)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _ordinal(number: float) -> str:
    """2 -> '2nd', 98 -> '98th', 2.5 -> '2.5th'."""
    text = f"{number:g}"
    if not text.isdigit():
        return f"{text}th"
    value = int(text)
    if value % 100 in (11, 12, 13):
        return f"{text}th"
    return text + {1: "st", 2: "nd", 3: "rd"}.get(value % 10, "th")


def correspondence_colours(vertices: np.ndarray) -> np.ndarray:
    """(V, 3) float RGB in [0, 1]: each coordinate rescaled over the shape's box."""
    vertices = np.asarray(vertices, dtype=np.float64)
    low, span = vertices.min(axis=0), np.ptp(vertices, axis=0)
    return (vertices - low) / np.where(span > 0, span, 1.0)


#: an extent this many times the next one makes its axis the picture's up (else y is up)
ELONGATED = 1.3


def view_axes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(up, toward the camera) unit axes for a picture of a mesh whose up axis is not known:
    y up and the camera on +z, unless one coordinate axis is clearly the longest (a standing
    body, z-up or y-up); then that axis is up and the camera looks along the thinnest one
    (on the side that makes the remaining axis point right: +z for y up, -y for z up, the
    front views of the OpenGL and Blender conventions)."""
    extent = np.ptp(np.asarray(vertices, dtype=np.float64), axis=0)
    order = np.argsort(-extent, kind="stable")
    up, toward = 1, 2
    if extent[order[0]] >= ELONGATED * max(extent[order[1]], 1e-12):
        up, toward = int(order[0]), int(order[2])
    right = 3 - up - toward
    axes = np.eye(3)
    return axes[up], np.cross(axes[right], axes[up])


def render_correspondence(
    path: str | os.PathLike,
    source: tuple[np.ndarray, np.ndarray],
    target: tuple[np.ndarray, np.ndarray],
    correspondence: np.ndarray,
    panel_size: int = 480,
) -> np.ndarray:
    """A map as colour transfer (thesis Fig. 4.2): the source coloured by position, each
    target vertex with the colour of its source vertex; the same view of both side by side
    (``view_axes`` of the source), one PNG.

    Parameters
    ----------
    source, target : (vertices (V, 3), faces (F, 3)) of each mesh.
    correspondence : (V_target,) int, the source vertex of each target vertex.

    Returns
    -------
    (H, W, 3) uint8, the picture written.
    """
    pv = _import_pyvista()
    colours = correspondence_colours(source[0])
    up, toward = view_axes(np.asarray(source[0]))
    plotter = pv.Plotter(
        off_screen=True, shape=(1, 2), window_size=(2 * panel_size, panel_size), border=False
    )
    for panel, ((vertices, faces), rgb) in enumerate(
        [(source, colours), (target, colours[np.asarray(correspondence)])]
    ):
        vertices = np.asarray(vertices, dtype=np.float64)
        data = pv.PolyData(vertices, vtk_cells(faces))
        data.point_data["rgb"] = (255 * rgb).astype(np.uint8)
        plotter.subplot(0, panel)
        plotter.set_background("white")
        plotter.add_mesh(data, scalars="rgb", rgb=True, smooth_shading=True)
        center = vertices.mean(axis=0)
        radius = np.linalg.norm(vertices - center, axis=1).max()
        plotter.camera.focal_point = center
        plotter.camera.position = center + 3.2 * radius * (toward + 0.1 * up)
        plotter.camera.up = tuple(up)
        plotter.reset_camera()
        plotter.camera.zoom(1.1)
    return write_screenshot(plotter, path)
