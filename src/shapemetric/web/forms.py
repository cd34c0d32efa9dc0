"""What the app's pages share: its static folder, error answers, reading an upload."""

from __future__ import annotations

from collections.abc import AsyncGenerator
from dataclasses import dataclass
from pathlib import Path

from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException, MultiPartParser
from starlette.requests import Request
from starlette.responses import JSONResponse, Response

STATIC_DIR = Path(__file__).resolve().parent / "static"
"""The only folder the app serves files from."""


def duration(seconds: float) -> str:
    """A wait as a person reads it: "40 seconds", "about 3 minutes"."""
    if seconds < 90:
        whole = max(1, round(seconds))
        return f"{whole} second{'s' if whole != 1 else ''}"
    return f"about {round(seconds / 60)} minutes"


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


__all__ = ["STATIC_DIR", "Upload", "duration", "error", "read_upload"]
