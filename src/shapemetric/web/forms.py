"""What the app's pages share: its static folder, error answers, reading an upload, the part
weights of a request (for every face, or per face) and the encoding of the images sent back."""

from __future__ import annotations

import io
import json
from collections.abc import AsyncGenerator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException, MultiPartParser
from starlette.requests import Request
from starlette.responses import JSONResponse, Response

from shapemetric.errors import InvalidInputError
from shapemetric.face.parts import part_weights

STATIC_DIR = Path(__file__).resolve().parent / "static"
"""The only folder the app serves files from."""

MEDIA_TYPES = {"JPEG": "image/jpeg", "PNG": "image/png", "WEBP": "image/webp"}
"""Media type of each output format."""


def duration(seconds: float) -> str:
    """A wait as a person reads it: "40 seconds", "about 3 minutes"."""
    if seconds < 90:
        whole = max(1, round(seconds))
        return f"{whole} second{'s' if whole != 1 else ''}"
    return f"about {round(seconds / 60)} minutes"


def megabytes(nbytes: float) -> str:
    """Memory as a person reads it: "1,000 MB"."""
    return f"{nbytes / 1e6:,.0f} MB"


class _TooLarge(Exception):
    """The request body went over the upload limit while streaming."""


class _InMemoryMultiPartParser(MultiPartParser):
    """Starlette's parser, with uploads spooled in memory only (the body size is bounded)."""

    spool_max_size = 2**62


def error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


@dataclass(frozen=True)
class Upload:
    """The file of a multipart form (`read_upload`): its bytes, its file name and the form's
    text fields."""

    data: bytes
    filename: str
    fields: dict[str, str]


async def _limited_stream(request: Request, limit: int) -> AsyncGenerator[bytes, None]:
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise _TooLarge
        yield chunk


async def read_upload(request: Request, limit: int, name: str, what: str) -> Upload | Response:
    """The file in the form field ``name`` of a multipart request of at most ``limit`` bytes
    (checked on Content-Length and while streaming), kept in memory; or the 400/413 error
    response, ``what`` naming the file in it ("the photo")."""
    length = request.headers.get("content-length", "0")
    if not length.isdigit():
        return error(400, f"bad Content-Length {length!r}")
    too_large = f"upload too large; the limit is {limit:,} bytes"
    if int(length) > limit:
        return error(413, too_large)
    if not request.headers.get("content-type", "").startswith("multipart/form-data"):
        return error(400, f"send {what} as multipart/form-data in a field named {name!r}")
    parser = _InMemoryMultiPartParser(
        request.headers, _limited_stream(request, limit), max_files=1, max_fields=16
    )
    try:
        form = await parser.parse()
    except _TooLarge:
        return error(413, too_large)
    except MultiPartException as exc:
        return error(400, f"malformed form: {exc.message}")
    try:
        upload = form.get(name)
        if not isinstance(upload, UploadFile):
            return error(400, f"no file in the form field {name!r}")
        fields = {key: value for key, value in form.multi_items() if isinstance(value, str)}
        return Upload(await upload.read(), upload.filename or "", fields)
    finally:
        await form.close()


def parse_weights(text: str | None) -> dict[str, float] | None:
    """Parse and validate the ``weights`` query parameter.

    Parameters
    ----------
    text : str or None
        A JSON object of part or alias names (see `shapemetric.face.parts`) to numbers in
        [0, 1]; None or empty for the default (every part fully beautified).

    Returns
    -------
    dict of str to float, or None.

    Raises
    ------
    InvalidInputError
        Not JSON, not an object, an unknown part, or a weight that is not a number in [0, 1].
    """
    if text is None or text == "":
        return None
    try:
        weights = json.loads(text)
    except ValueError:
        raise InvalidInputError("weights must be a JSON object of part names to numbers") from None
    return checked_weights(weights)


def checked_weights(weights: Any) -> dict[str, float] | None:
    """`parse_weights` of a parsed JSON value (None: the default)."""
    if weights is None:
        return None
    if not isinstance(weights, dict):
        raise InvalidInputError(
            f"weights must be a JSON object of part names to numbers, got {type(weights).__name__}"
        )
    part_weights(weights)
    return {name: float(value) for name, value in weights.items()}


FACE_ENTRY = '{"face": index, "weights": {part: weight, ...}}'
"""One entry of the per-face form of the ``weights`` parameter, as error messages name it."""

FACES_FORM = f'{{"faces": [{FACE_ENTRY}, ...]}}'
"""The per-face form of the ``weights`` parameter, as error messages name it."""


def parse_face_weights(
    text: str | None, n_faces: int
) -> dict[str, float] | list[dict[str, float] | None] | None:
    """Parse and validate the ``weights`` query parameter, in either of its two forms.

    Parameters
    ----------
    text : str or None
        A JSON object of part names to weights for every face (`parse_weights`), or the
        per-face form ``{"faces": [{"face": i, "weights": {...}}, ...], "weights": {...}}``:
        each entry of ``faces`` gives the weights of face ``i`` (0-based, in the order of the
        session's faces; its position in the list when ``face`` is left out), the top-level
        ``weights`` those of every face not listed (every part 1 when omitted). None or empty
        for the default (every part of every face fully beautified).
    n_faces : int
        How many faces the session has.

    Returns
    -------
    None or a dict (the same weights for every face: also the per-face form when it gives
    every face the same), or a list of ``n_faces`` dicts or None (each face its own; None
    is every part 1).

    Raises
    ------
    InvalidInputError
        Bad JSON, bad weights (`parse_weights`), an entry or key the form does not have, a
        face given twice, or a face index out of range (``no face 2: the photo has 2 faces``).
    """
    if text is None or text == "":
        return None
    try:
        value = json.loads(text)
    except ValueError:
        raise InvalidInputError("weights must be a JSON object of part names to numbers") from None
    if not isinstance(value, dict) or "faces" not in value:
        return checked_weights(value)
    from shapemetric.face.render import weights_by_face

    extra = sorted(set(value) - {"faces", "weights"})
    if extra:
        raise InvalidInputError(f"unknown key {extra[0]!r} in per-face weights: {FACES_FORM}")
    entries = value["faces"]
    if not isinstance(entries, list):
        raise InvalidInputError(f"faces must be a list: {FACES_FORM}")
    default = checked_weights(value.get("weights"))
    given: dict[int, dict[str, float] | None] = {}
    for position, entry in enumerate(entries):
        if not isinstance(entry, dict) or set(entry) - {"face", "weights"}:
            raise InvalidInputError(f"each entry of faces must be {FACE_ENTRY}")
        index = entry.get("face", position)
        if isinstance(index, bool) or not isinstance(index, int):
            raise InvalidInputError(f"a face index must be a whole number, got {index!r}")
        if index in given:
            raise InvalidInputError(f"face {index} is given twice")
        try:
            given[index] = checked_weights(entry.get("weights"))
        except InvalidInputError as exc:
            raise InvalidInputError(f"face {index}: {exc}") from None
    per_face = weights_by_face(given, n_faces, default)
    if all(w == per_face[0] for w in per_face):
        return per_face[0]
    return per_face


def jpeg(pixels: np.ndarray, quality: int) -> bytes:
    """Pixels as a JPEG (a camera frame, a preview): faster than `encode_image`'s quality."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(pixels)).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()


__all__ = [
    "MEDIA_TYPES",
    "STATIC_DIR",
    "Upload",
    "checked_weights",
    "duration",
    "error",
    "jpeg",
    "megabytes",
    "parse_face_weights",
    "parse_weights",
    "read_upload",
]
