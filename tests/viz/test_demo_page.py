"""The demo's index page shows the pictures that exist, each with its line."""

from __future__ import annotations

import numpy as np
from PIL import Image

from shapemetric.viz import demo_page


def test_the_index_shows_existing_pictures_only_with_their_lines(tmp_path):
    Image.new("RGB", (8, 8)).save(tmp_path / "bunny_saliency.png")
    page = demo_page.write_index(tmp_path).read_text()
    assert page.count("<figure>") == 1 and 'src="bunny_saliency.png"' in page
    assert "Chapter-3 saliency" in page and "astronaut" not in page


def test_before_after_puts_the_photos_side_by_side(tmp_path):
    Image.new("RGB", (6, 4), (255, 0, 0)).save(tmp_path / "a.png")
    Image.new("RGB", (6, 4), (0, 0, 255)).save(tmp_path / "b.png")
    demo_page.before_after(tmp_path / "a.png", tmp_path / "b.png", tmp_path / "ab.png")
    sheet = np.asarray(Image.open(tmp_path / "ab.png"))
    assert sheet.shape == (4, 12, 3)
    assert (sheet[:, :6] == [255, 0, 0]).all() and (sheet[:, 6:] == [0, 0, 255]).all()
