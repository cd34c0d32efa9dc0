"""Headless pictures are real pictures: not blank, coloured by the map."""

import numpy as np
import pytest

from shapemetric import load_shape
from shapemetric.data import BUNNY
from shapemetric.viz.colormap import colour_positions, saliency_colors

pytest.importorskip("pyvista")

from shapemetric.viz.render import render_saliency  # noqa: E402


def test_mesh_render_is_not_blank_and_shows_the_colour_map(tmp_path):
    shape = load_shape(BUNNY)
    values = (shape.vertices[:, 1] - shape.vertices[:, 1].min()) / np.ptp(shape.vertices[:, 1])
    image = render_saliency(tmp_path / "r.png", shape.vertices, shape.faces, values, panel_size=200)
    assert image.shape[1] == 400 and image.shape[0] > 400  # four panels, the colour bar below
    assert (tmp_path / "r.png").stat().st_size > 1000
    bar = image[400:].reshape(-1, 3).astype(int)
    pixels = image[:400].reshape(-1, 3).astype(int)
    background = np.all(pixels == 255, axis=1)
    assert 0.2 < background.mean() < 0.95  # the shape fills part of every picture
    # both ends of the colour map appear: lowest (blue-violet) and highest (yellow) values
    low, high = saliency_colors(np.array([0.0, 1.0]))[:, :3].astype(int)
    shape_pixels = pixels[~background]
    for colour in (low, high):
        assert np.min(np.abs(shape_pixels - colour).sum(axis=1)) < 60
        assert np.min(np.abs(bar - colour).sum(axis=1)) < 30  # the bar shows the whole map
    assert len(np.unique(shape_pixels, axis=0)) > 200  # shaded, not flat


def test_a_map_dominated_by_a_few_peaks_still_shows_its_range_by_default():
    """The default colour scale spans the 2nd to 98th percentile: five huge peaks do not
    leave the rest of the surface at the bottom of the colour map (as [min, max] does)."""
    shape = load_shape(BUNNY)
    values = (shape.vertices[:, 1] - shape.vertices[:, 1].min()) / np.ptp(shape.vertices[:, 1])
    values[:5] = 1000.0
    default = colour_positions(values)
    assert (default >= 0.5).mean() > 0.3
    assert (colour_positions(values, "linear") >= 0.5).mean() < 0.01


def test_point_cloud_render(tmp_path):
    shape = load_shape(BUNNY)
    image = render_saliency(
        tmp_path / "p.png", shape.vertices, None, shape.vertices[:, 0], panel_size=160
    )
    assert np.mean(np.all(image == 255, axis=2)) < 0.97


def test_colours_are_monotone_in_lightness():
    rgb = saliency_colors(np.linspace(0, 1, 50), scale="linear")[:, :3] / 255.0
    lightness = rgb @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(np.diff(lightness) > 0)


def test_rank_scale_shows_the_order_of_a_heavy_tailed_map():
    from shapemetric.viz.colormap import colour_positions

    rng = np.random.default_rng(0)
    values = rng.exponential(size=500) ** 6  # a few peaks, the rest near zero
    linear = colour_positions(values, "linear")
    rank = colour_positions(values, "rank")
    np.testing.assert_allclose(linear, (values - values.min()) / np.ptp(values))
    # rank positions are evenly spread and keep the order
    np.testing.assert_allclose(np.sort(rank), np.linspace(0, 1, 500), atol=1e-12)
    assert np.array_equal(np.argsort(rank), np.argsort(values))
    assert np.median(linear) < 0.01 < 0.4 < np.median(rank)
    # the rank scale does not change under an increasing transform; the linear one does
    np.testing.assert_allclose(colour_positions(np.log(values), "rank"), rank)
    assert not np.allclose(colour_positions(np.log(values), "linear"), linear)
    # equal values share a colour; a constant map is one colour
    tied = colour_positions(np.array([3.0, 1.0, 3.0, 2.0]), "rank")
    assert tied[0] == tied[2] and tied[1] == 0.0 and tied[0] == 1.0
    assert np.all(colour_positions(np.full(4, 2.0), "rank") == 0.0)
    with pytest.raises(ValueError, match="colour scale"):
        colour_positions(values, "log")


def test_rank_scale_render_differs_from_linear(tmp_path):
    shape = load_shape(BUNNY)
    values = np.exp(
        8 * (shape.vertices[:, 1] - shape.vertices[:, 1].max()) / np.ptp(shape.vertices[:, 1])
    )
    linear = render_saliency(
        tmp_path / "l.png", shape.vertices, shape.faces, values, panel_size=120
    )
    rank = render_saliency(
        tmp_path / "r.png", shape.vertices, shape.faces, values, panel_size=120, scale="rank"
    )
    # most of a map dominated by its top is the low colour on the linear scale, not on rank
    low = saliency_colors(np.array([0.0, 1.0]))[0, :3].astype(int)

    def near_low(image):
        pixels = image.reshape(-1, 3).astype(int)
        shape_pixels = pixels[~np.all(pixels == 255, axis=1)]
        return np.mean(np.abs(shape_pixels - low).sum(axis=1) < 80)

    assert near_low(linear) > near_low(rank) + 0.2


@pytest.mark.parametrize(
    ("extent", "up", "toward"),
    [
        ((0.6, 0.3, 1.8), 2, -2),  # a z-up body facing -y: z up, the camera on -y
        ((0.7, 1.7, 0.3), 1, 3),  # a y-up body facing +z (FAUST): the camera on +z
        ((1.0, 0.9, 0.8), 1, 3),  # no clear long axis: y up, the camera on +z
    ],
)
def test_view_axes_put_a_long_axis_up_and_look_along_the_thinnest(extent, up, toward):
    from shapemetric.viz.render import view_axes

    box = np.random.default_rng(0).uniform(-0.5, 0.5, (200, 3)) * np.asarray(extent)
    got_up, got_toward = view_axes(box)
    assert np.array_equal(got_up, np.eye(3)[up])
    assert np.array_equal(got_toward, np.sign(toward) * np.eye(3)[abs(toward) - 1])


def test_colouring_on_the_default_scale_does_not_import_scipy_stats():
    """scipy.stats costs about 0.4 s to import; only the rank scale needs it."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from shapemetric.viz.colormap import saliency_colors\n"
        "saliency_colors(np.arange(10.0))\n"
        "print('scipy.stats' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_colours_are_matplotlibs_exactly():
    from matplotlib import colormaps

    from shapemetric.viz.colormap import colours_at

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-0.2, 1.2, 10_000), [0.0, 1.0, 255 / 256, 1 / 256, np.nan]])
    for name in ("plasma", "viridis"):
        assert np.array_equal(colours_at(x, name), colormaps[name](x))


def test_colour_tables_are_cached_so_a_second_process_needs_no_matplotlib(tmp_path):
    import os
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from shapemetric.viz.colormap import saliency_colors\n"
        "print(saliency_colors(np.linspace(0, 1, 50)).sum(), 'matplotlib' in sys.modules)\n"
    )

    def run(cache):
        env = {**os.environ, "XDG_CACHE_HOME": str(cache)}
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
        )
        return done.stdout.split()

    first, second = run(tmp_path), run(tmp_path)
    assert first[1] == "True" and second[1] == "False" and first[0] == second[0]
    assert list((tmp_path / "shapemetric" / "colormaps").glob("plasma-*.npy"))
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    assert run(blocked) == first  # an unwritable cache: computed again, same colours
