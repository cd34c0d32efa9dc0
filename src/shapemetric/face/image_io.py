"""Reading and writing photos for face beautification (Pillow, imported lazily).

Pixels are (H, W, 3) uint8 RGB arrays, row 0 at the top, with any EXIF orientation already
applied, so that landmarks (x, y) in pixels index ``pixels[y, x]``.
"""

from __future__ import annotations

import contextlib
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

FORMATS = ("JPEG", "PNG", "WEBP", "GIF", "BMP", "TIFF")
"""Formats `read_image` reads and `write_image` and `encode_image` write."""

SUFFIXES = {
    ".jpg": "JPEG",
    ".jpeg": "JPEG",
    ".png": "PNG",
    ".webp": "WEBP",
    ".gif": "GIF",
    ".bmp": "BMP",
    ".tif": "TIFF",
    ".tiff": "TIFF",
}
"""File name suffix (lower case) -> the format `write_image` writes."""

METADATA_FORMATS = ("JPEG", "PNG", "WEBP", "TIFF")
"""Formats that carry the colour profile and EXIF block written back (GIF and BMP hold
neither)."""

PIP_LINE = "pip install 'shapemetric[face]'"
"""The install line named when an optional face dependency is missing."""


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
    frames : int
        Frames in the file (more than 1 for an animated GIF, whose first frame `pixels` is;
        `read_animation` reads them all).
    quality : int or None
        A JPEG's quality (1-100), estimated from its quantisation tables
        (`jpeg_quality`): the result is written at the same quality, so that an unchanged
        photo keeps its size. None for other formats.
    subsampling : int or None
        A JPEG's chroma subsampling as Pillow numbers it (0: 4:4:4, 1: 4:2:2, 2: 4:2:0), kept.
    greyscale : bool
        The file holds one grey channel; a result whose channels are still equal is written
        grey again.
    """

    pixels: np.ndarray
    format: str
    icc_profile: bytes | None = None
    exif: bytes | None = None
    frames: int = 1
    quality: int | None = None
    subsampling: int | None = None
    greyscale: bool = False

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


def _source(source) -> tuple[str, io.BytesIO]:
    """(name for messages, the bytes) of a path or of bytes."""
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
        except IsADirectoryError:
            raise InvalidInputError(f"{name}: is a folder, not an image") from None
        except OSError as exc:
            raise InvalidInputError(f"{name}: cannot read file ({exc.strerror})") from None
    if stream.getbuffer().nbytes == 0:
        raise InvalidInputError(f"{name}: empty file, not an image")
    return name, stream


@contextlib.contextmanager
def _opened(source, limit: int | None = None):
    """(name, the open Pillow image) of a file or bytes, its size checked against ``limit``
    pixels (`MAX_PIXELS` when None); Pillow's errors turned into one-line `InvalidInputError`."""
    image_mod, _ = _pillow()
    from PIL import UnidentifiedImageError

    name, stream = _source(source)
    try:
        with warnings.catch_warnings():
            # Pillow warns above its own limit, which is above ours: the check below says it
            warnings.simplefilter("ignore", image_mod.DecompressionBombWarning)
            image = image_mod.open(stream)
        with image:
            width, height = image.size
            if width == 0 or height == 0:
                raise InvalidInputError(f"{name}: image has zero size ({width} x {height})")
            if width * height > (MAX_PIXELS if limit is None else limit):
                raise _too_many_pixels(name, width, height)
            yield name, image
    except InvalidInputError:
        raise
    except UnidentifiedImageError:
        raise InvalidInputError(f"{name}: not an image (unknown format)") from None
    except (image_mod.DecompressionBombError, image_mod.DecompressionBombWarning) as exc:
        found = re.search(r"\((\d+) pixels\)", str(exc))
        raise _too_many_pixels(name, pixels=int(found.group(1)) if found else None) from None
    except (OSError, ValueError, SyntaxError, EOFError) as exc:
        raise InvalidInputError(f"{name}: corrupted or truncated image ({exc})") from None


#: the JPEG standard's example luminance quantisation table (ITU-T T.81, Annex K.1), which
#: the IJG library scales by its quality setting
_LUMINANCE = np.array(
    [
        [16, 11, 10, 16, 24, 40, 51, 61],
        [12, 12, 14, 19, 26, 58, 60, 55],
        [14, 13, 16, 24, 40, 57, 69, 56],
        [14, 17, 22, 29, 51, 87, 80, 62],
        [18, 22, 37, 56, 68, 109, 103, 77],
        [24, 35, 55, 64, 81, 104, 113, 92],
        [49, 64, 78, 87, 103, 121, 120, 101],
        [72, 92, 95, 98, 112, 100, 103, 99],
    ]
)
#: quality written for a JPEG whose tables say nothing (none, or not the standard's scaled)
DEFAULT_QUALITY = 95


def _ijg_table(quality: int) -> np.ndarray:
    """The luminance table the IJG library writes at ``quality`` (1-100)."""
    scale = 5000 / quality if quality < 50 else 200 - 2 * quality
    return np.clip((_LUMINANCE * scale + 50) // 100, 1, 255)


def jpeg_quality(tables) -> int | None:
    """The quality (1-100) whose IJG luminance table is closest to a JPEG's first table (64
    values, any order: compared sorted), or None when there are no tables."""
    if not tables:
        return None
    first = np.sort(np.asarray(tables[min(tables)] if isinstance(tables, dict) else tables[0]))
    if first.size != 64:
        return None
    errors = [np.abs(np.sort(_ijg_table(q).ravel()) - first).sum() for q in range(1, 101)]
    return int(np.argmin(errors)) + 1


def _format(image) -> str:
    fmt = image.format or "unknown"
    return "JPEG" if fmt == "MPO" else fmt  # multi-picture JPEG (many cameras)


def read_image(source: str | os.PathLike[str] | bytes) -> Photo:
    """Decode a photo from a file or from bytes.

    Parameters
    ----------
    source : path-like or bytes
        A file path, or the file's content (e.g. an upload): JPEG, PNG, WebP, GIF, BMP, TIFF
        or any other format Pillow reads. Of an animated GIF (or a multi-page TIFF), the first
        frame.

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
    _, image_ops = _pillow()
    with _opened(source) as (name, image):
        fmt = _format(image)
        frames = int(getattr(image, "n_frames", 1) or 1)
        image.load()  # full decode now, so truncated files fail here
        quality = subsampling = None
        if fmt == "JPEG":
            from PIL import JpegImagePlugin

            quality = jpeg_quality(getattr(image, "quantization", None))
            sampling = JpegImagePlugin.get_sampling(image)
            subsampling = sampling if sampling in (0, 1, 2) else None
        greyscale = image.mode in ("L", "1", "I;16", "I;16B", "I;16L", "I;16N", "I")
        icc = image.info.get("icc_profile")
        exif = image.getexif()
        upright = image_ops.exif_transpose(image)
        pixels = _to_rgb(upright, name)
        for tag in _STRUCTURE_TAGS:  # a TIFF's own layout, not the photo's metadata
            exif.pop(tag, None)
        if exif:
            exif[_ORIENTATION] = 1
        exif_bytes = exif.tobytes() if exif else None
    return Photo(
        pixels=pixels,
        format=fmt,
        icc_profile=icc,
        exif=exif_bytes,
        frames=frames,
        quality=quality,
        subsampling=subsampling,
        greyscale=greyscale,
    )


ANIMATED_FORMATS = ("GIF",)
"""Formats `read_animation` reads every frame of and `write_animation` writes."""

MAX_ANIMATION_PIXELS = 4 * MAX_PIXELS
"""Largest animation accepted, in pixels over all its frames (200 megapixels: 600 MB
decoded)."""


@dataclass(frozen=True, eq=False)
class Animation:
    """The frames of an animated image.

    Attributes
    ----------
    frames : tuple of (H, W, 3) uint8
        RGB, each frame as shown (composited over the earlier ones); read-only.
    durations : tuple of int
        How long each frame is shown, milliseconds.
    loop : int or None
        Times the animation repeats (0: for ever); None when the file plays it once.
    format : str
        The file's format ("GIF").
    """

    frames: tuple[np.ndarray, ...]
    durations: tuple[int, ...]
    loop: int | None
    format: str

    def __post_init__(self) -> None:
        frames = []
        for pixels in self.frames:
            frame = validate_pixels(pixels).copy()
            frame.setflags(write=False)
            frames.append(frame)
        if not frames:
            raise InvalidInputError("an animation needs at least one frame")
        if len({f.shape for f in frames}) != 1:
            raise InvalidInputError("the frames of an animation should have one size")
        durations = tuple(int(d) for d in self.durations)
        if len(durations) != len(frames) or any(d < 0 for d in durations):
            raise InvalidInputError(
                f"durations should be {len(frames)} times >= 0 ms, are {durations}"
            )
        object.__setattr__(self, "frames", tuple(frames))
        object.__setattr__(self, "durations", durations)


def read_animation(source: str | os.PathLike[str] | bytes) -> Animation:
    """Decode every frame of an animated GIF (a still image gives one frame).

    Parameters
    ----------
    source : path-like or bytes

    Returns
    -------
    Animation
        Frames as shown, with their durations (GIF frames without one: 100 ms) and loop count.

    Raises
    ------
    InvalidInputError
        As `read_image`; also more than `MAX_ANIMATION_PIXELS` over all frames, or a frame
        with transparent pixels.
    """
    from PIL import ImageSequence

    with _opened(source) as (name, image):
        fmt = _format(image)
        width, height = image.size
        count = int(getattr(image, "n_frames", 1) or 1)
        if width * height * count > MAX_ANIMATION_PIXELS:
            raise InvalidInputError(
                f"{name}: animation has too many pixels ({count} frames of {width} x {height}); "
                f"the limit is {MAX_ANIMATION_PIXELS / 1e6:g} megapixels over all frames"
            )
        loop = image.info.get("loop")
        frames, durations = [], []
        for k, frame in enumerate(ImageSequence.Iterator(image)):
            frame.load()
            frames.append(_to_rgb(frame, f"{name} (frame {k + 1})"))
            durations.append(int(frame.info.get("duration") or 100))
    return Animation(frames=tuple(frames), durations=tuple(durations), loop=loop, format=fmt)


def write_animation(path: str | os.PathLike[str], animation: Animation) -> None:
    """Write an animated GIF atomically (a palette of 256 colours per frame).

    Parameters
    ----------
    path : path-like
        Its suffix should be .gif.
    animation : Animation
        The frames, their durations and the loop count to write.
    """
    image_mod, _ = _pillow()
    path = Path(path)
    if SUFFIXES.get(path.suffix.lower()) not in ANIMATED_FORMATS:
        raise InvalidInputError(f"{path}: an animation is written as .gif")
    images = [image_mod.fromarray(np.ascontiguousarray(f), mode="RGB") for f in animation.frames]
    options = {"loop": animation.loop} if animation.loop is not None else {}
    with atomic_path(path) as temporary:
        images[0].save(
            temporary,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=list(animation.durations),
            **options,
        )


#: the EXIF tag of the orientation
_ORIENTATION = 0x0112

#: TIFF tags of the file's own layout (size, strips, compression, colour map, profile), which a
#: TIFF's EXIF block holds and which say nothing about the pixels once decoded
_STRUCTURE_TAGS = (
    *range(0x0100, 0x0104),  # width, height, bits per sample, compression
    0x0106,  # photometric interpretation
    0x0111,  # strip offsets
    *range(0x0115, 0x0118),  # samples per pixel, rows per strip, strip byte counts
    0x011C,  # planar configuration
    0x013D,  # predictor
    0x0140,  # colour map
    *range(0x0142, 0x0146),  # tiles
    0x0152,  # extra samples
    0x0153,  # sample format
    0x8773,  # the ICC profile (written back on its own)
)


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
    fmt = {"JPG": "JPEG", "TIF": "TIFF"}.get(fmt, fmt)
    if fmt not in FORMATS:
        raise InvalidInputError(f"cannot write format {format!r}; use one of {', '.join(FORMATS)}")
    return fmt


def _save(pixels: np.ndarray, target, fmt: str, like: Photo | None = None) -> None:
    image_mod, _ = _pillow()
    pixels = np.ascontiguousarray(validate_pixels(pixels))
    image = image_mod.fromarray(pixels, mode="RGB")
    options: dict = {"quality": DEFAULT_QUALITY} if fmt in ("JPEG", "WEBP") else {}
    if like is not None and fmt == like.format == "JPEG":  # encoded as the input was
        if like.quality is not None:
            options["quality"] = like.quality
        if like.subsampling is not None:
            options["subsampling"] = like.subsampling
    grey = (pixels[..., 0] == pixels[..., 1]).all() and (pixels[..., 1] == pixels[..., 2]).all()
    if like is not None and like.greyscale and grey and fmt != "GIF":
        image = image.convert("L")  # the channels are equal: exact
    if fmt == "TIFF":
        options["compression"] = "tiff_lzw"
    if like is not None and fmt in METADATA_FORMATS:
        if like.icc_profile:
            options["icc_profile"] = like.icc_profile
        if like.exif:
            options["exif"] = like.exif
    image.save(target, format=fmt, **options)


def encode_image(pixels: np.ndarray, format: str = "JPEG") -> bytes:
    """Encode pixels as an image file's bytes.

    Parameters
    ----------
    pixels : (H, W, 3) uint8, RGB
    format : str
        One of `FORMATS`: "JPEG" (quality 95), "PNG", "WEBP" (quality 95), "GIF" (256
        colours), "BMP" or "TIFF" (LZW-compressed); case-insensitive, "JPG" and "TIF" accepted.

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
        As `encode_image`; from the path's suffix (`SUFFIXES`) when omitted.
    like : Photo, optional
        The photo the pixels came from: its colour profile and EXIF are written too, where
        the format holds them (`METADATA_FORMATS`).

    Raises
    ------
    InvalidInputError
        Bad pixels, or a format that is neither given nor known from the suffix.
    """
    path = Path(path)
    if format is None:
        suffix = path.suffix.lower()
        if suffix not in SUFFIXES:
            raise InvalidInputError(
                f"{path}: cannot tell the image format from {suffix!r}; "
                f"use {', '.join(SUFFIXES)}, or name the format"
            )
        format = SUFFIXES[suffix]
    fmt = _check_format(format)
    validate_pixels(pixels)
    with atomic_path(path) as temporary:
        _save(pixels, temporary, fmt, like)
