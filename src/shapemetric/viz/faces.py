"""Pictures of detected faces: each face's box and its 68 landmarks drawn on the photo."""

from __future__ import annotations

import os

import numpy as np

#: colours of the box and of the points (RGB)
BOX_COLOUR = (255, 196, 0)
POINT_COLOUR = (0, 230, 118)


def draw_landmarks(path: str | os.PathLike, pixels: np.ndarray, faces) -> None:
    """Write a PNG of ``pixels`` with every face's box and landmarks.

    Parameters
    ----------
    path : output .png, written atomically.
    pixels : (h, w, 3) uint8 RGB photo.
    faces : iterable of (box, landmarks): box (left, top, right, bottom) and landmarks
        (68, 2) float, both in pixels.
    """
    from PIL import Image, ImageDraw

    from shapemetric.files import atomic_path

    image = Image.fromarray(np.asarray(pixels, dtype=np.uint8)).convert("RGB")
    draw = ImageDraw.Draw(image)
    size = max(image.size)
    width = max(1, round(size / 400))
    radius = max(1.5, size / 300)
    for box, landmarks in faces:
        left, top, right, bottom = (float(v) for v in box)
        draw.rectangle((left, top, right, bottom), outline=BOX_COLOUR, width=width)
        for x, y in np.asarray(landmarks, dtype=np.float64):
            draw.ellipse((x - radius, y - radius, x + radius, y + radius), fill=POINT_COLOUR)
    with atomic_path(path) as temporary:
        image.save(temporary, format="PNG")
