"""Picture grids of sampled humans: shaded bodies (pyvista, off-screen) and pose skeletons.

Both grids are drawn as an animator reads them: a parallel (orthographic) projection, so every
figure is seen straight on wherever it sits in the grid; one scale for the whole grid (the
tallest figure fills its cell's height, a shorter one looks shorter) and every figure standing
on its row's floor line (its lowest point), centred in its cell. ``view`` picks the front view
(the figure facing the camera), the side view (seen from its right, facing the picture's
right) or both, side by side in each cell on one floor line.
"""

from __future__ import annotations

import os

import numpy as np

from shapemetric.files import atomic_path
from shapemetric.viz.render import _import_pyvista, vtk_cells, write_screenshot

BODY_COLOUR = (0.78, 0.72, 0.66)
BONE_COLOUR = "#3b4cc0"
#: the floor line under each cell's figures: a light grey apart from the figures' colours
FLOOR_COLOUR = (0.8, 0.8, 0.8)

#: what ``view`` may be: the views each draws, left to right in a cell
VIEWS = {"front": ("front",), "side": ("side",), "both": ("front", "side")}
#: room above the tallest figure and below the floor line, in figure heights
TOP_MARGIN, FLOOR_MARGIN = 0.05, 0.06
#: room left and right of a cell's figures, and between its front and side view, in heights
SIDE_MARGIN, VIEW_GAP = 0.06, 0.08
#: the side view of a skeleton draws bones this far (in figure heights) behind its root fainter
FAR_DEPTH = 0.02
#: the aspect (width / height) the whole grid aims at when ``cols`` is not given
GRID_ASPECT = 1.6


def _views(view: str) -> tuple[str, ...]:
    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, not {view!r}")
    return VIEWS[view]


def _grid(count: int, cols: int | None, cell_aspect: float = 0.5) -> tuple[int, int]:
    """(rows, cols) for ``count`` cells of width / height ``cell_aspect``: the given ``cols``,
    else the row count whose grid comes closest to ``GRID_ASPECT``, with its rows as full as
    they can be (12 front views: 2 rows of 6, not 3 rows of 5, 5 and 2)."""
    if cols:
        cols = max(1, min(cols, count))
        return -(-count // cols), cols
    best = None
    for rows in range(1, count + 1):
        cols = -(-count // rows)
        if (rows - 1) * cols >= count:  # a row would be empty
            continue
        misfit = abs(np.log(cols * cell_aspect / rows / GRID_ASPECT))
        if best is None or misfit < best[0] - 1e-9:
            best = (misfit, rows, cols)
    return best[1], best[2]


def _to_y_up(points: np.ndarray, up: int) -> np.ndarray:
    """Rotate z-up points (facing -y, as anny's) to y-up facing +z; y-up points stay."""
    if up == 1:
        return points
    if up != 2:
        raise ValueError(f"up must be 1 (y) or 2 (z), not {up}")
    x, y, z = np.moveaxis(points, -1, 0)
    return np.stack([x, z, -y], axis=-1)


def _turn(points: np.ndarray, view: str) -> np.ndarray:
    """y-up points facing +z as the camera on +z sees them in ``view``: the front view as they
    are; the side view turned a quarter about y, so the figure faces +x (the picture's right)
    and shows its right side (-x) to the camera."""
    if view == "front":
        return points
    x, y, z = np.moveaxis(points, -1, 0)
    return np.stack([z, y, -x], axis=-1)


class _Layout:
    """Where each figure of a grid goes: one scale, one floor line a row, centred in its cell.

    ``figures`` is (n, P, 3) y-up points facing +z. ``place(i, view)`` is the (3,) shift of
    figure i's turned points (`_turn`) in the grid's frame (x right, y up, z toward the
    camera); ``floors`` are the (x0, x1, y) floor segments, one a cell; ``size`` the grid's
    (width, height) in the figures' units."""

    def __init__(self, figures: np.ndarray, views: tuple[str, ...], cols: int | None):
        if len(figures) == 0:
            raise ValueError("no figures to draw")
        self.views = views
        turned = {v: np.stack([_turn(f, v) for f in figures]) for v in views}
        low = {v: turned[v].min(axis=1) for v in views}
        high = {v: turned[v].max(axis=1) for v in views}
        span = high[views[0]][:, 1] - low[views[0]][:, 1]
        height = float(span.max()) if len(span) and span.max() > 0 else 1.0
        self.widths = {v: max(float((high[v][:, 0] - low[v][:, 0]).max()), 1e-6) for v in views}
        inner = sum(self.widths.values()) + VIEW_GAP * height * (len(views) - 1)
        self.cell = (inner + 2 * SIDE_MARGIN * height, height * (1 + TOP_MARGIN + FLOOR_MARGIN))
        self.rows, self.cols = _grid(len(figures), cols, self.cell[0] / self.cell[1])
        self.size = (self.cols * self.cell[0], self.rows * self.cell[1])
        self.height, self.low, self.high = height, low, high
        self.depth = min(float(low[v][:, 2].min()) for v in views)
        inset = 0.5 * SIDE_MARGIN * height
        self.floors = []
        for i in range(len(figures)):
            x0, floor = self._corner(i)
            self.floors.append((x0 + inset, x0 + self.cell[0] - inset, floor))

    def _corner(self, i: int) -> tuple[float, float]:
        """(left edge, floor height) of cell i, rows from the top."""
        row, col = divmod(i, self.cols)
        return col * self.cell[0], (self.rows - 1 - row) * self.cell[1] + FLOOR_MARGIN * self.height

    def place(self, i: int, view: str) -> np.ndarray:
        x0, floor = self._corner(i)
        x = x0 + SIDE_MARGIN * self.height
        for v in self.views[: self.views.index(view)]:
            x += self.widths[v] + VIEW_GAP * self.height
        centre = x + 0.5 * self.widths[view]
        low, high = self.low[view][i], self.high[view][i]
        return np.array([centre - 0.5 * (low[0] + high[0]), floor - low[1], 0.0])


def render_bodies(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    up: int = 1,
    cols: int | None = None,
    panel_size: int = 260,
    view: str = "front",
) -> np.ndarray:
    """Render bodies (n, V, 3) in a grid into one PNG: parallel projection, one scale for all,
    each body on its row's floor line (drawn light grey), centred in its cell.

    ``up`` is the index of the vertical axis of the vertices (their front faces +z when y is
    up, -y when z is up, as anny's). ``view``: ``front``, ``side`` (seen from the body's
    right) or ``both`` (front and side in each cell). A row is ``1.6 * panel_size`` pixels
    high; ``cols``, cells a row (default: a grid about 1.6 times as wide as high, rows full).
    Returns the (H, W, 3) picture.
    """
    pv = _import_pyvista()
    views = _views(view)
    vertices = _to_y_up(np.asarray(vertices, dtype=np.float64), up)
    layout = _Layout(vertices, views, cols)
    pixels = 1.6 * panel_size / layout.cell[1]
    window = [max(1, int(round(side * pixels))) for side in layout.size]
    cells = vtk_cells(faces)
    plotter = pv.Plotter(off_screen=True, window_size=window)
    plotter.set_background("white")
    for i, body in enumerate(vertices):
        for v in views:
            points = _turn(body, v) + layout.place(i, v)
            plotter.add_mesh(
                pv.PolyData(points, cells), color=BODY_COLOUR, smooth_shading=True, specular=0.2
            )
    behind = layout.depth - 0.05 * layout.height
    for x0, x1, floor in layout.floors:
        line = pv.Line((x0, floor, behind), (x1, floor, behind))
        plotter.add_mesh(line, color=FLOOR_COLOUR, line_width=2)
    width, height = layout.size
    camera = plotter.camera
    camera.parallel_projection = True
    camera.focal_point = (width / 2, height / 2, 0.0)
    camera.position = (width / 2, height / 2, 10.0 * max(width, height))
    camera.up = (0.0, 1.0, 0.0)
    camera.parallel_scale = height / 2
    plotter.renderer.ResetCameraClippingRange()
    return write_screenshot(plotter, path)


def render_skeletons(
    path: str | os.PathLike,
    joints: np.ndarray,
    parents: np.ndarray,
    *,
    up: int = 1,
    cols: int | None = None,
    panel_inches: float = 1.8,
    view: str = "front",
) -> np.ndarray:
    """Draw poses as stick figures, laid out as `render_bodies` lays out bodies: joints
    (n, J, 3) with ``parents`` (J,), -1 at the root; ``view`` front, side (bones behind the
    root drawn fainter, so the far limbs read as far) or both. A row is ``1.3 * panel_inches``
    inches high (100 dpi). Returns the (H, W, 3) picture."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    views = _views(view)
    joints = _to_y_up(np.asarray(joints, dtype=np.float64), up)
    parents = np.asarray(parents)
    layout = _Layout(joints, views, cols)
    dpi = 100
    inches = 1.3 * panel_inches / layout.cell[1]
    width, height = layout.size
    figure = Figure(figsize=(width * inches, height * inches), dpi=dpi, facecolor="white")
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_axes((0, 0, 1, 1))
    axes.set_xlim(0, width)
    axes.set_ylim(0, height)
    axes.set_axis_off()
    for x0, x1, floor in layout.floors:
        axes.plot([x0, x1], [floor, floor], color=FLOOR_COLOUR, lw=1.0, zorder=0)
    bones = [(child, parent) for child, parent in enumerate(parents) if parent >= 0]
    for i, pose in enumerate(joints):
        for v in views:
            points = _turn(pose, v) + layout.place(i, v)
            root = points[int(np.flatnonzero(parents < 0)[0]), 2] if (parents < 0).any() else 0
            for child, parent in bones:
                a, b = points[parent], points[child]
                far = v == "side" and (a[2] + b[2]) / 2 < root - FAR_DEPTH * layout.height
                axes.plot(
                    [a[0], b[0]],
                    [a[1], b[1]],
                    color=BONE_COLOUR,
                    alpha=0.4 if far else 1.0,
                    lw=2.0,
                    solid_capstyle="round",
                    zorder=1 if far else 2,
                )
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    from PIL import Image

    with atomic_path(path) as temporary:
        Image.fromarray(image).save(temporary, format="PNG")
    return image
