"""Human picture grids as an animator judges them: figures that fill their cells, on one floor
line, one scale for the grid, front and side views; the same input gives the same picture."""

import numpy as np
import pytest

from shapemetric.viz.human import _grid, render_bodies, render_skeletons

pytest.importorskip("pyvista")


def _humanoid(height: float = 1.75):
    """A blocky person, y up, facing +z, arms down and out (an A-pose), feet forward:
    (V, 3), (F, 3). Wide from the front (arms), thin from the side (torso 0.24 deep)."""
    import pyvista as pv

    h = height
    parts = [
        pv.Box((-0.17, 0.17, 0.48, 0.82, -0.12, 0.12)),  # torso
        pv.Sphere(radius=0.07, center=(0, 0.92, 0)),  # head
        pv.Box((-0.15, -0.03, 0.0, 0.48, -0.08, 0.08)),  # legs
        pv.Box((0.03, 0.15, 0.0, 0.48, -0.08, 0.08)),
        pv.Box((-0.15, -0.03, 0.0, 0.04, 0.08, 0.2)),  # feet, toward +z
        pv.Box((0.03, 0.15, 0.0, 0.04, 0.08, 0.2)),
    ]
    for side in (-1, 1):  # arms, 40 degrees out from the body
        arm = pv.Box((-0.03, 0.03, -0.36, 0.0, -0.03, 0.03))
        arm = arm.rotate_z(side * 40, inplace=False).translate((side * 0.19, 0.80, 0))
        parts.append(arm)
    vertices, faces = [], []
    count = 0
    for part in parts:
        part = part.triangulate()
        vertices.append(np.asarray(part.points) * h)
        faces.append(part.faces.reshape(-1, 4)[:, 1:] + count)
        count += part.n_points
    return np.vstack(vertices), np.vstack(faces)


def _bodies(heights, seed=0):
    """Humanoids of these heights, each somewhere else in space (placement must not matter)."""
    rng = np.random.default_rng(seed)
    shapes = [_humanoid(h) for h in heights]
    faces = shapes[0][1]
    vertices = np.stack([v + rng.uniform(-2, 2, 3) for v, _ in shapes])
    return vertices, faces


def _silhouette(image):
    """Figure pixels: not the white background, not the light grey floor line."""
    image = image.astype(int)
    ink = np.any(image < 250, axis=2)
    grey = (np.ptp(image, axis=2) <= 3) & (image.min(axis=2) >= 195)
    return ink & ~grey


def _boxes(image, rows, cols):
    """Per cell (row-major): (top, bottom, left, right) of its figure pixels in the picture,
    and the cell's (height, width)."""
    mask = _silhouette(image)
    height, width = mask.shape[0] / rows, mask.shape[1] / cols
    boxes = []
    for cell in range(rows * cols):
        r, c = divmod(cell, cols)
        y0, x0 = int(round(r * height)), int(round(c * width))
        part = mask[y0 : int(round((r + 1) * height)), x0 : int(round((c + 1) * width))]
        ys, xs = np.nonzero(part)
        boxes.append((y0 + ys.min(), y0 + ys.max(), x0 + xs.min(), x0 + xs.max()))
    return np.array(boxes), (height, width)


def _blobs(row_mask):
    """(start, end) column runs of a 1-D mask: the figures side by side in one cell."""
    padded = np.concatenate([[False], row_mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(int)))
    return edges.reshape(-1, 2)


HEIGHTS = (1.72, 1.80, 1.60, 1.66)


def test_bodies_fill_their_cells_stand_on_one_floor_and_share_one_scale(tmp_path):
    vertices, faces = _bodies(HEIGHTS)
    image = render_bodies(tmp_path / "b.png", vertices, faces, cols=2, panel_size=120)
    assert (tmp_path / "b.png").stat().st_size > 1000
    boxes, (cell_h, cell_w) = _boxes(image, rows=2, cols=2)
    tall = boxes[:, 1] - boxes[:, 0] + 1
    assert (tall >= 0.7 * cell_h).all(), (tall, cell_h)
    assert tall.max() >= 0.85 * cell_h  # the tallest fills its cell
    # one scale: pixel heights in proportion to the bodies' heights
    np.testing.assert_allclose(tall / tall.max(), np.array(HEIGHTS) / max(HEIGHTS), atol=0.02)
    # one floor line: each figure's lowest pixel on the same row of its cell
    floors = boxes[:, 1] - np.repeat([0, 1], 2) * cell_h
    assert np.ptp(floors) <= 2, floors
    # centred in their cells, which hold the figures side to side
    centres = (boxes[:, 2] + boxes[:, 3]) / 2 - np.tile([0, 1], 2) * cell_w
    assert np.abs(centres - cell_w / 2).max() <= 3
    assert ((boxes[:, 3] - boxes[:, 2]) >= 0.8 * cell_w).any()


def test_the_floor_line_is_drawn_under_the_feet(tmp_path):
    vertices, faces = _bodies(HEIGHTS[:2])
    image = render_bodies(tmp_path / "b.png", vertices, faces, panel_size=120).astype(int)
    boxes, _ = _boxes(image, rows=1, cols=2)
    grey = (np.ptp(image, axis=2) <= 3) & (image.min(axis=2) >= 195) & (image.min(axis=2) < 250)
    rows = np.flatnonzero(grey.mean(axis=1) > 0.5)  # rows mostly floor line
    assert len(rows) and np.abs(rows - boxes[:, 1].max()).min() <= 2


def test_the_side_view_of_a_standing_body_is_narrower_and_faces_right(tmp_path):
    vertices, faces = _bodies(HEIGHTS)
    front = render_bodies(tmp_path / "f.png", vertices, faces, cols=4, panel_size=120)
    side = render_bodies(tmp_path / "s.png", vertices, faces, cols=4, panel_size=120, view="side")
    assert not np.array_equal(front, side)
    f_boxes, _ = _boxes(front, 1, 4)
    s_boxes, _ = _boxes(side, 1, 4)
    f_width, s_width = f_boxes[:, 3] - f_boxes[:, 2], s_boxes[:, 3] - s_boxes[:, 2]
    f_tall, s_tall = f_boxes[:, 1] - f_boxes[:, 0], s_boxes[:, 1] - s_boxes[:, 0]
    # same scale and height (a turn about the vertical), but the side is far narrower
    np.testing.assert_allclose(s_tall, f_tall, atol=2)
    assert (s_width < 0.5 * f_width).all(), (s_width, f_width)
    assert side.shape[1] < front.shape[1]  # narrower cells: the grid uses the space
    # facing the picture's right: the feet reach right of the torso, not left of it
    mask = _silhouette(side)
    for top, bottom, left, right in s_boxes:
        tall = bottom - top
        feet = np.flatnonzero(mask[bottom - int(0.02 * tall) : bottom + 1, left : right + 1].any(0))
        chest = np.flatnonzero(mask[top + int(0.3 * tall), left : right + 1])
        assert feet.max() > chest.max() + 5 and feet.min() >= chest.min() - 2


def test_both_views_stand_side_by_side_in_each_cell_on_one_floor(tmp_path):
    vertices, faces = _bodies(HEIGHTS[:2])
    image = render_bodies(tmp_path / "fs.png", vertices, faces, panel_size=120, view="both")
    mask = _silhouette(image)
    boxes, (cell_h, cell_w) = _boxes(image, rows=1, cols=2)
    for cell in range(2):
        x0, x1 = int(round(cell * cell_w)), int(round((cell + 1) * cell_w))
        part = mask[:, x0:x1]
        runs = _blobs(part.any(axis=0))
        assert len(runs) == 2, runs  # front, then side
        (a0, a1), (b0, b1) = runs
        assert (b1 - b0) < 0.5 * (a1 - a0)
        lowest = [np.flatnonzero(part[:, s:e].any(axis=1)).max() for s, e in runs]
        assert abs(lowest[0] - lowest[1]) <= 2  # one floor for both views
        assert boxes[cell, 1] - boxes[cell, 0] >= 0.7 * cell_h


def test_z_up_bodies_are_drawn_standing(tmp_path):
    """anny's bodies are z up, facing -y: ``up=2`` stands them up as a y-up body."""
    vertices, faces = _bodies(HEIGHTS[:2])
    x, y, z = np.moveaxis(vertices, -1, 0)
    z_up = np.stack([x, -z, y], axis=-1)
    a = render_bodies(tmp_path / "a.png", vertices, faces, panel_size=100)
    b = render_bodies(tmp_path / "b.png", z_up, faces, up=2, panel_size=100)
    assert a.shape == b.shape
    assert (_silhouette(a) != _silhouette(b)).mean() < 0.005


def test_the_same_bodies_give_the_same_picture(tmp_path):
    vertices, faces = _bodies(HEIGHTS[:3])
    first = render_bodies(tmp_path / "1.png", vertices, faces, panel_size=100, view="both")
    second = render_bodies(tmp_path / "2.png", vertices, faces, panel_size=100, view="both")
    assert np.array_equal(first, second)


def test_a_view_not_known_is_an_error(tmp_path):
    vertices, faces = _bodies(HEIGHTS[:1])
    with pytest.raises(ValueError, match="view"):
        render_bodies(tmp_path / "b.png", vertices, faces, view="top")
    assert not (tmp_path / "b.png").exists()


def test_grids_fill_their_rows():
    assert _grid(12, None, 0.6) == (2, 6)  # 12 front views: 2 rows of 6, not 5, 5 and 2
    assert _grid(12, None, 1.1) == (3, 4)  # front and side in each cell
    assert _grid(2, None, 0.6) == (1, 2)
    for count in range(1, 30):
        for aspect in (0.3, 0.6, 1.2):
            rows, cols = _grid(count, None, aspect)
            assert rows * cols >= count > (rows - 1) * cols
    assert _grid(12, 5) == (3, 5)  # cols given


# a stick figure (y up, facing +z): hips, spine, head, arms out to the sides, legs
PARENTS = np.array([-1, 0, 1, 1, 3, 1, 5, 0, 7, 0, 9])
REST = np.array(
    [
        [0.0, 0.95, 0.0],  # 0 hips (root)
        [0.0, 1.45, 0.0],  # 1 chest
        [0.0, 1.70, 0.02],  # 2 head
        [0.20, 1.40, 0.0],  # 3 left shoulder
        [0.55, 1.10, 0.0],  # 4 left hand
        [-0.20, 1.40, 0.0],  # 5 right shoulder
        [-0.55, 1.10, 0.0],  # 6 right hand
        [0.10, 0.45, 0.0],  # 7 left knee
        [0.12, 0.0, 0.05],  # 8 left foot
        [-0.10, 0.45, 0.0],  # 9 right knee
        [-0.12, 0.0, 0.05],  # 10 right foot
    ]
)


def _poses():
    """Four stick figures: the rest pose, shrunk, one knee forward, raised off the floor."""
    poses = np.stack([REST, 0.9 * REST, REST.copy(), REST + [0.3, 0.5, -0.2]])
    poses[2, 9] += [0, 0.05, 0.25]  # the right knee forward
    return poses


def test_skeletons_fill_their_cells_on_one_floor_and_one_scale(tmp_path):
    image = render_skeletons(tmp_path / "k.png", _poses(), PARENTS, cols=4)
    assert (tmp_path / "k.png").stat().st_size > 500
    boxes, (cell_h, cell_w) = _boxes(image, rows=1, cols=4)
    tall = boxes[:, 1] - boxes[:, 0]
    assert (tall >= 0.7 * cell_h).all(), (tall, cell_h)
    assert abs(tall[1] / tall[0] - 0.9) < 0.03  # one scale
    assert np.ptp(boxes[:, 1]) <= 2  # one floor, the raised figure dropped onto it
    assert image.shape[0] == pytest.approx(1.3 * 1.8 * 100, abs=2)


def test_the_side_view_of_a_skeleton_is_narrower_and_both_shows_two(tmp_path):
    poses = _poses()
    front = render_skeletons(tmp_path / "f.png", poses, PARENTS, cols=4)
    side = render_skeletons(tmp_path / "s.png", poses, PARENTS, cols=4, view="side")
    f_boxes, _ = _boxes(front, 1, 4)
    s_boxes, _ = _boxes(side, 1, 4)
    assert ((s_boxes[:, 3] - s_boxes[:, 2]) < 0.5 * (f_boxes[:, 3] - f_boxes[:, 2])).all()
    # the knee drawn forward shows in the side view only: it reaches further right
    assert (s_boxes[2, 3] - s_boxes[2, 2]) > (s_boxes[0, 3] - s_boxes[0, 2]) + 5
    both = render_skeletons(tmp_path / "b.png", poses[:1], PARENTS, view="both")
    runs = _blobs(_silhouette(both).any(axis=0))
    assert len(runs) == 2 and (runs[1, 1] - runs[1, 0]) < (runs[0, 1] - runs[0, 0])
    again = render_skeletons(tmp_path / "b2.png", poses[:1], PARENTS, view="both")
    assert np.array_equal(both, again)


def test_sample_render_draws_the_view_asked_for(tmp_path):
    """`human sample --render --view`: the bundled model's bodies and poses, front or side;
    the side view of the same samples is narrower, on the same floor."""
    pytest.importorskip("torch")
    from PIL import Image

    from shapemetric.cli import main

    pictures = {}
    for view in ("front", "side"):
        out, picture = tmp_path / view, tmp_path / f"{view}.png"
        args = ["human", "sample", "--n", "3", "-o", str(out), "--quiet", "--seed", "4"]
        assert main([*args, "--render", str(picture), "--view", view]) == 0
        bodies = np.asarray(Image.open(picture).convert("RGB"))
        poses = np.asarray(Image.open(tmp_path / f"{view}_poses.png").convert("RGB"))
        pictures[view] = _boxes(bodies, 1, 3), _boxes(poses, 1, 3)
    for kind in range(2):  # bodies, poses
        (front, (cell_h, _)), (side, _) = pictures["front"][kind], pictures["side"][kind]
        assert ((front[:, 1] - front[:, 0]) >= 0.7 * cell_h).all()
        assert np.ptp(front[:, 1]) <= 2 and np.ptp(side[:, 1]) <= 2
        assert ((side[:, 3] - side[:, 2]) < 0.8 * (front[:, 3] - front[:, 2])).all()


def test_sample_posed_render_both_views(tmp_path):
    """`human sample --posed --render --view both`: each posed body front and side."""
    pytest.importorskip("torch")
    from tests.human.conftest import _anny_is_quick

    if not _anny_is_quick():
        pytest.skip("anny is not cached here (minutes to build)")
    from PIL import Image

    from shapemetric.cli import main

    picture = tmp_path / "posed.png"
    args = ["human", "sample", "--n", "2", "-o", str(tmp_path / "s"), "--posed", "--quiet"]
    assert main([*args, "--render", str(picture), "--view", "both"]) == 0
    image = np.asarray(Image.open(picture).convert("RGB"))
    boxes, (cell_h, cell_w) = _boxes(image, 1, 2)
    assert ((boxes[:, 1] - boxes[:, 0]) >= 0.7 * cell_h).all()
    assert np.ptp(boxes[:, 1]) <= 2
    mask = _silhouette(image)
    for cell in range(2):
        part = mask[:, int(round(cell * cell_w)) : int(round((cell + 1) * cell_w))]
        assert len(_blobs(part.any(axis=0))) >= 2  # a front and a side view
