"""Reading and writing photos for face beautification (Pillow, imported lazily).

Pixels are (H, W, 3) uint8 RGB arrays, row 0 at the top, with any EXIF orientation already
applied, so that landmarks (x, y) in pixels index ``pixels[y, x]``.
"""

from __future__ import annotations

import io
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path

MAX_PIXELS = 50_000_000
"""Largest image accepted, in pixels (width x height, 50 megapixels), checked on the header
before decoding: a 50 MP RGB image takes 150 MB decoded, and larger files are far more often
decompression bombs than portraits. It is below Pillow's own limit (``MAX_IMAGE_PIXELS``),
whose warning and error `read_image` turns into this one message."""

FORMATS = ("JPEG", "PNG", "WEBP")
"""Formats `write_image` and `encode_image` write."""

PIP_LINE = "pip install 'shapemetric[face]'"
"""The install line named when an optional face dependency is missing."""

_SUFFIXES = {".jpg": "JPEG", ".jpeg": "JPEG", ".png": "PNG", ".webp": "WEBP"}


def _pillow():
    try:
        from PIL import Image, ImageOps
    except ImportError:
        raise ImportError(f"reading and writing photos needs Pillow: {PIP_LINE}") from None
    return Image, ImageOps


@dataclass(frozen=True, eq=False)
class Photo:
    """A decoded photo.

    Attributes
    ----------
    pixels : (H, W, 3) uint8
        RGB, EXIF orientation applied; read-only.
    format : str
        The file's format as Pillow names it ("JPEG", "PNG", "WEBP", ...; a multi-picture
        JPEG, Pillow's "MPO", is "JPEG").
    icc_profile : bytes or None
        The embedded colour profile, written back with the result.
    exif : bytes or None
        The EXIF block with its orientation reset to 1 (the pixels are already upright),
        written back with the result.
    """

    pixels: np.ndarray
    format: str
    icc_profile: bytes | None = None
    exif: bytes | None = None

    def __post_init__(self) -> None:
        pixels = validate_pixels(self.pixels).copy()
        pixels.setflags(write=False)
        object.__setattr__(self, "pixels", pixels)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels, as Pillow orders them."""
        return int(self.pixels.shape[1]), int(self.pixels.shape[0])


def validate_pixels(pixels: object) -> np.ndarray:
    """Check an image array: (H, W, 3) uint8 with H, W >= 1.

    Returns
    -------
    (H, W, 3) uint8, the input itself when it already is a uint8 ndarray.

    Raises
    ------
    InvalidInputError
        Wrong shape or dtype, or zero size.
    """
    a = np.asarray(pixels)
    if a.ndim != 3 or a.shape[2] != 3:
        raise InvalidInputError(f"pixels should have shape (H, W, 3), shape is {a.shape}")
    if a.dtype != np.uint8:
        raise InvalidInputError(f"pixels should be uint8, dtype is {a.dtype}")
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise InvalidInputError(f"image has zero size ({a.shape[1]} x {a.shape[0]} pixels)")
    return a


def _too_many_pixels(name: str, width: int | None = None, height: int | None = None, pixels=None):
    """The one message for an image over `MAX_PIXELS`: its size and the limit."""
    if width is not None and height is not None:
        pixels = width * height
        size = f"{width} x {height} = {pixels / 1e6:.0f} megapixels"
    elif pixels is not None:
        size = f"{pixels / 1e6:.0f} megapixels"
    else:
        size = "more than Pillow's limit"
    return InvalidInputError(
        f"{name}: image has too many pixels ({size}); the limit is {MAX_PIXELS / 1e6:g} megapixels"
    )


def read_image(source: str | os.PathLike[str] | bytes) -> Photo:
    """Decode a photo from a file or from bytes.

    Parameters
    ----------
    source : path-like or bytes
        A file path, or the file's content (e.g. an upload).

    Returns
    -------
    Photo
        RGB pixels (alpha dropped, greyscale and palette expanded), EXIF orientation applied.

    Raises
    ------
    InvalidInputError
        A missing file, not an image, a corrupted or truncated file, zero size, or more than
        `MAX_PIXELS` pixels; one line naming the problem.
    """
    image_mod, image_ops = _pillow()
    from PIL import UnidentifiedImageError

    if isinstance(source, (bytes, bytearray, memoryview)):
        name = "image data"
        stream = io.BytesIO(bytes(source))
    else:
        path = Path(source)
        name = str(path)
        try:
            stream = io.BytesIO(path.read_bytes())
        except FileNotFoundError:
            raise InvalidInputError(f"{name}: file not found") from None
        except OSError as exc:
            raise InvalidInputError(f"{name}: cannot read file ({exc.strerror})") from None
    if stream.getbuffer().nbytes == 0:
        raise InvalidInputError(f"{name}: empty file, not an image")
    try:
        with warnings.catch_warnings():
            # Pillow warns above its own limit, which is above ours: the check below says it
            warnings.simplefilter("ignore", image_mod.DecompressionBombWarning)
            image = image_mod.open(stream)
        with image:
            width, height = image.size
            if width == 0 or height == 0:
                raise InvalidInputError(f"{name}: image has zero size ({width} x {height})")
            if width * height > MAX_PIXELS:
                raise _too_many_pixels(name, width, height)
            fmt = image.format or "unknown"
            fmt = "JPEG" if fmt == "MPO" else fmt  # multi-picture JPEG (many cameras)
            image.load()  # full decode now, so truncated files fail here
            icc = image.info.get("icc_profile")
            exif = image.getexif()
            upright = image_ops.exif_transpose(image)
            pixels = _to_rgb(upright, name)
            if exif:
                exif[_ORIENTATION] = 1
            exif_bytes = exif.tobytes() if exif else None
    except InvalidInputError:
        raise
    except UnidentifiedImageError:
        raise InvalidInputError(f"{name}: not an image (unknown format)") from None
    except (image_mod.DecompressionBombError, image_mod.DecompressionBombWarning) as exc:
        found = re.search(r"\((\d+) pixels\)", str(exc))
        raise _too_many_pixels(name, pixels=int(found.group(1)) if found else None) from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise InvalidInputError(f"{name}: corrupted or truncated image ({exc})") from None
    return Photo(pixels=pixels, format=fmt, icc_profile=icc, exif=exif_bytes)


#: the EXIF tag of the orientation
_ORIENTATION = 0x0112


def _to_rgb(image, name: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB of any Pillow image: 16-bit scaled to 8, transparency refused."""
    if image.mode in ("I;16", "I;16B", "I;16L", "I;16N", "I"):
        deep = np.asarray(image).astype(np.float64)
        top = 65535.0 if image.mode.startswith("I;16") or deep.max() > 255 else 255.0
        grey = np.clip(np.round(deep * (255.0 / top)), 0, 255).astype(np.uint8)
        return np.repeat(grey[:, :, None], 3, axis=2)
    if image.mode in ("RGBA", "LA", "PA") or "transparency" in image.info:
        alpha = np.asarray(image.convert("RGBA"))[:, :, 3]
        if alpha.min() < 255:
            raise InvalidInputError(
                f"{name}: transparent images are not supported; flatten the image first"
            )
    return np.asarray(image.convert("RGB"), dtype=np.uint8)


def _check_format(format: str) -> str:
    fmt = str(format).upper()
    fmt = "JPEG" if fmt == "JPG" else fmt
    if fmt not in FORMATS:
        raise InvalidInputError(f"cannot write format {format!r}; use one of {', '.join(FORMATS)}")
    return fmt


def _save(pixels: np.ndarray, target, fmt: str, like: Photo | None = None) -> None:
    image_mod, _ = _pillow()
    image = image_mod.fromarray(np.ascontiguousarray(validate_pixels(pixels)), mode="RGB")
    options = {"quality": 95} if fmt in ("JPEG", "WEBP") else {}
    if like is not None and like.icc_profile:
        options["icc_profile"] = like.icc_profile
    if like is not None and like.exif and fmt in ("JPEG", "PNG", "WEBP"):
        options["exif"] = like.exif
    image.save(target, format=fmt, **options)


def encode_image(pixels: np.ndarray, format: str = "JPEG") -> bytes:
    """Encode pixels as an image file's bytes.

    Parameters
    ----------
    pixels : (H, W, 3) uint8, RGB
    format : str
        "JPEG" (quality 95), "PNG" or "WEBP" (quality 95); case-insensitive, "JPG" accepted.

    Returns
    -------
    bytes
    """
    fmt = _check_format(format)
    buffer = io.BytesIO()
    _save(pixels, buffer, fmt)
    return buffer.getvalue()


def write_image(
    path: str | os.PathLike[str],
    pixels: np.ndarray,
    format: str | None = None,
    like: Photo | None = None,
) -> None:
    """Write pixels to a file atomically (temporary file beside it, then a rename).

    Parameters
    ----------
    path : path-like
    pixels : (H, W, 3) uint8, RGB
    format : str, optional
        As `encode_image`; from the path's suffix (.jpg, .jpeg, .png, .webp) when omitted.
    like : Photo, optional
        The photo the pixels came from: its colour profile and EXIF are written too.

    Raises
    ------
    InvalidInputError
        Bad pixels, or a format that is neither given nor known from the suffix.
    """
    path = Path(path)
    if format is None:
        suffix = path.suffix.lower()
        if suffix not in _SUFFIXES:
            raise InvalidInputError(
                f"{path}: cannot tell the image format from {suffix!r}; "
                f"use .jpg, .png or .webp, or name the format"
            )
        format = _SUFFIXES[suffix]
    fmt = _check_format(format)
    validate_pixels(pixels)
    with atomic_path(path) as temporary:
        _save(pixels, temporary, fmt, like)
