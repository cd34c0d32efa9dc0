"""The 3D viewer's page: self-contained (no network), its data exactly the result's, bad input
in one line; and in headless Chromium, it draws, picks a vertex, and links a match."""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import shapemetric
from shapemetric.cli import main
from shapemetric.errors import InvalidInputError
from shapemetric.viz import viewer
from shapemetric.viz.viewer import MeshView, up_axis, viewer_html

BUNNY = Path(shapemetric.__file__).parent / "data" / "bunny.ply"
needs_library = pytest.mark.skipif(
    not (viewer.ASSETS / viewer.LIBRARY[0]).is_file(), reason="three.js not fetched (make viewer)"
)


def _tetrahedron():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return vertices, faces


def _data(html: str) -> dict:
    found = re.search(r'<script type="application/json" id="data">(.*?)</script>', html, re.S)
    return json.loads(found.group(1).replace("<\\/", "</"))


@needs_library
def test_the_page_holds_its_library_and_data_and_fetches_nothing():
    vertices, faces = _tetrahedron()
    values = np.array([0.0, 0.25, 0.5, 1.0])
    html = viewer_html([MeshView("t", vertices, faces, values, points=np.array([3]))])
    assert not re.search(r'(src|href)="(https?:)?//', html)  # no script or style from outside
    assert "fetch(" not in html.split('<script type="module">')[1]
    assert "The MIT License" in html  # three.js' licence kept in the page
    panel = _data(html)["panels"][0]
    decoded = np.frombuffer(base64.b64decode(panel["values"]), "<f4")
    assert np.array_equal(decoded, values.astype(np.float32))
    assert np.array_equal(
        np.frombuffer(base64.b64decode(panel["faces"]), "<u4").reshape(-1, 3), faces
    )
    assert panel["points"] == [3]


def test_a_person_stands_along_its_longest_side_and_other_meshes_along_y():
    rng = np.random.default_rng(0)
    person = rng.normal(size=(500, 3)) * [0.2, 0.15, 0.9]
    assert up_axis(person) == "z"
    assert up_axis(rng.normal(size=(500, 3))) == "y"


@needs_library
@pytest.mark.parametrize(
    "change, message",
    [
        (dict(values=np.zeros(3)), "3 values for 4 vertices"),
        (dict(values=np.array([0, 1, np.nan, 2])), "not finite"),
        (dict(points=np.array([9])), "missing vertex"),
        (dict(faces=np.array([[0, 1, 7]])), "does not have"),
    ],
)
def test_bad_views_are_refused_in_one_line(change, message):
    vertices, faces = _tetrahedron()
    fields = {"name": "t", "vertices": vertices, "faces": faces, **change}
    with pytest.raises(InvalidInputError, match=message):
        viewer_html([MeshView(**fields)])


def test_a_missing_library_says_how_to_fetch_it(monkeypatch, tmp_path):
    monkeypatch.setattr(viewer, "ASSETS", tmp_path)
    vertices, faces = _tetrahedron()
    with pytest.raises(InvalidInputError, match="make viewer"):
        viewer_html([MeshView("t", vertices, faces)])


@needs_library
def test_view_writes_one_page_and_refuses_a_wrong_map(tmp_path, capsys):
    out = tmp_path / "ply"
    assert main(["saliency", str(BUNNY), "-o", str(out) + ".ply", "--quiet", "--samples", "400",
                 "--grid", "48"]) == 0  # fmt: skip
    page = tmp_path / "view.html"
    assert main(["view", str(out) + ".ply", "--html", str(page), "--quiet"]) == 0
    panel = _data(page.read_text())["panels"][0]
    assert "values" in panel and panel["n"] == 1839
    plain = tmp_path / "plain.html"
    assert main(["view", str(BUNNY), "--html", str(plain)]) == 0
    assert "no per-vertex values; shown in one colour" in capsys.readouterr().err
    assert "values" not in _data(plain.read_text())["panels"][0]
    bad = tmp_path / "map.txt"
    bad.write_text("0\n1\n")
    code = main(
        ["view", str(BUNNY), str(BUNNY), "--map", str(bad), "--html", str(tmp_path / "m.html")]
    )
    err = capsys.readouterr().err
    assert code == 2 and "--map" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.html").exists()


CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@needs_library
def test_in_chromium_the_page_draws_picks_and_links_a_match(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    executable = shutil.which("chromium")
    if executable is None:
        pytest.skip("no system Chromium (`chromium` not on PATH; apt-get install chromium)")
    from shapemetric.mesh import load_shape

    bunny = load_shape(BUNNY)
    rotated = bunny.vertices[:, [2, 1, 0]] * [1, 1, -1]  # a turned copy, same vertex order
    page_path = tmp_path / "match.html"
    html = viewer_html(
        [MeshView("source", bunny.vertices, bunny.faces), MeshView("target", rotated, bunny.faces)],
        match=np.arange(len(bunny.vertices)),
    )
    page_path.write_text(html)
    values_path = tmp_path / "values.html"
    peaks = np.zeros(len(bunny.vertices))
    peaks[:5] = 100.0  # a map dominated by a few peaks
    values_path.write_text(viewer_html([MeshView("peaks", bunny.vertices, bunny.faces, peaks)]))
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 900, "height": 600})
        errors = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(page_path.as_uri())
        page.wait_for_function("window.shapemetricReady === true", timeout=30_000)
        assert page.locator("canvas").count() == 2
        page.evaluate("window.shapemetricViewer.pickVertex(1, 42)")
        picked = page.evaluate("window.shapemetricPicked")
        assert picked["vertex"] == 42 and "source vertex 42" in picked["text"]
        page.evaluate("window.shapemetricViewer.pickVertex(0, 7)")
        assert "target vertex 7" in page.evaluate("window.shapemetricPicked")["text"]
        shot = page.locator("canvas").first.screenshot()
        page.goto(values_path.as_uri())
        page.wait_for_function("window.shapemetricReady === true", timeout=30_000)
        assert "percentile" in page.text_content("#bar-scale")
        browser.close()
    assert not errors, errors
    from io import BytesIO

    from PIL import Image

    pixels = np.asarray(Image.open(BytesIO(shot)).convert("RGB"), dtype=np.int16)
    assert (np.abs(pixels - 255).sum(axis=2) > 30).mean() > 0.05  # the mesh is drawn
