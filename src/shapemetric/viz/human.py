"""Picture grids of sampled humans: shaded bodies (pyvista, off-screen) and pose skeletons."""

from __future__ import annotations

import os

import numpy as np

from shapemetric.files import atomic_path
from shapemetric.viz.render import _import_pyvista, vtk_cells, write_screenshot

BODY_COLOUR = (0.78, 0.72, 0.66)
BONE_COLOUR = "#3b4cc0"


def _grid(count: int, cols: int | None) -> tuple[int, int]:
    cols = cols or int(np.ceil(np.sqrt(count * 2)))
    cols = max(1, min(cols, count))
    return int(np.ceil(count / cols)), cols


def _to_y_up(points: np.ndarray, up: int) -> np.ndarray:
    """Rotate z-up points (facing -y, as anny's) to y-up facing +z; y-up points stay."""
    if up == 1:
        return points
    if up != 2:
        raise ValueError(f"up must be 1 (y) or 2 (z), not {up}")
    x, y, z = np.moveaxis(points, -1, 0)
    return np.stack([x, z, -y], axis=-1)


def render_bodies(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    up: int = 1,
    cols: int | None = None,
    panel_size: int = 260,
) -> np.ndarray:
    """Render bodies (n, V, 3) side by side in a grid, front view, into one PNG.

    ``up`` is the index of the vertical axis of the vertices. Returns the (H, W, 3) picture.
    """
    pv = _import_pyvista()
    vertices = _to_y_up(np.asarray(vertices, dtype=np.float64), up)
    rows, cols = _grid(len(vertices), cols)
    extent = np.ptp(vertices.reshape(-1, 3), axis=0)
    step_x, step_y = 1.1 * max(extent[0], extent[2]), 1.1 * extent[1]
    cells = vtk_cells(faces)
    plotter = pv.Plotter(
        off_screen=True, window_size=(cols * panel_size, int(rows * panel_size * 1.6))
    )
    plotter.set_background("white")
    for i, body in enumerate(vertices):
        centre = body.mean(0)
        shift = np.array([(i % cols) * step_x, -(i // cols) * step_y, 0.0]) - centre
        plotter.add_mesh(
            pv.PolyData(body + shift, cells), color=BODY_COLOUR, smooth_shading=True, specular=0.2
        )
    plotter.camera_position = "xy"
    plotter.reset_camera()
    plotter.camera.zoom(1.2)
    return write_screenshot(plotter, path)


def render_skeletons(
    path: str | os.PathLike,
    joints: np.ndarray,
    parents: np.ndarray,
    *,
    up: int = 1,
    cols: int | None = None,
    panel_inches: float = 1.8,
) -> None:
    """Draw poses as stick figures: joints (n, J, 3) with ``parents`` (J,), -1 at the root."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = _to_y_up(np.asarray(joints, dtype=np.float64), up)
    rows, cols = _grid(len(joints), cols)
    figure = plt.figure(figsize=(cols * panel_inches, rows * panel_inches * 1.3))
    half = 0.55 * max(np.ptp(pose, axis=0).max() for pose in joints)
    for i, pose in enumerate(joints):
        axes = figure.add_subplot(rows, cols, i + 1, projection="3d")
        centre = pose.mean(0)
        for child, parent in enumerate(parents):
            if parent >= 0:
                a, b = pose[parent], pose[child]
                # matplotlib's 3-D axes are z-up: draw (x, -z, y) so the skeleton stands
                axes.plot([a[0], b[0]], [-a[2], -b[2]], [a[1], b[1]], color=BONE_COLOUR, lw=1.5)
        axes.set_xlim(centre[0] - half, centre[0] + half)
        axes.set_ylim(-centre[2] - half, -centre[2] + half)
        axes.set_zlim(centre[1] - half, centre[1] + half)
        axes.view_init(elev=10, azim=-90)
        axes.set_axis_off()
    figure.subplots_adjust(0, 0, 1, 1, 0, 0)
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=100, facecolor="white")
    plt.close(figure)
