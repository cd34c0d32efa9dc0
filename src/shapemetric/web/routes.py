"""The photo and camera routes of the app, as module-level handlers reading the app's state.

Each handler finds what it needs (the prior, the limits, the sessions, the scheduler) in the
`FaceState` that `shapemetric.web.app.create_app` puts at ``app.state.face``. The URLs, status
codes and JSON bodies are those of the web API reference (``docs/reference/api/web.md``).
"""

from __future__ import annotations

import io
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from starlette.concurrency import run_in_threadpool
from starlette.requests import HTTPConnection, Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.websockets import WebSocket

from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import Photo, encode_image, read_image
from shapemetric.face.parts import PARTS
from shapemetric.face.session import PREVIEW_SIDE
from shapemetric.web.camera import CameraFactory, CameraStream, quiet_close
from shapemetric.web.forms import (
    MEDIA_TYPES,
    STATIC_DIR,
    duration,
    error,
    jpeg,
    megabytes,
    parse_face_weights,
    read_upload,
)
from shapemetric.web.limits import session_bytes
from shapemetric.web.scheduler import SKIPPED, Scheduler
from shapemetric.web.sessions import SessionEntry, SessionsFull, SessionStore

SessionFactory = Callable[[Photo, Any], Any]
"""``factory(photo, prior) -> session`` with ``.render(weights) -> (H, W, 3) uint8`` and
``.faces`` (each with a ``box``); raises `InvalidInputError` when no face is found. A session
with ``.preview(weights, side=...)`` answers ``preview=1`` with it (``render`` otherwise).
``weights`` is None, a dict of part weights for every face, or, when a request gives the faces
different weights, a list of them (or None), one per face in the order of ``.faces``
(`shapemetric.web.forms.parse_face_weights`)."""

PREVIEW_JPEG_QUALITY = 90
"""JPEG quality of previews (``preview=1``)."""


@dataclass(eq=False)
class FaceState:
    """What the photo and camera routes read: ``app.state.face`` (the limits are checked by
    `shapemetric.web.app.create_app`)."""

    prior: Any
    session_factory: SessionFactory
    camera_factory: CameraFactory
    sessions: SessionStore
    work: Scheduler
    clock: Callable[[], float]
    max_upload_bytes: int
    max_pixels: int
    max_session_bytes: int
    max_cameras: int
    cameras: set[CameraStream] = field(default_factory=set)
    """The camera connections open now (changed on the event loop only)."""

    @property
    def expired(self) -> str:
        """The 404 message of an unknown or expired session."""
        return (
            f"unknown or expired session (a photo is forgotten "
            f"{duration(self.sessions.idle_seconds)} after its last use); upload the photo again"
        )

    @property
    def camera_busy(self) -> str:
        """The close reason of a camera connection beyond ``max_cameras``."""
        if self.max_cameras == 0:
            return "camera mode is turned off on this server"
        plural = "s" if self.max_cameras != 1 else ""
        return (
            f"the camera is in use: this server beautifies {self.max_cameras} camera "
            f"stream{plural} at once; try again later"
        )


def _state(connection: HTTPConnection) -> FaceState:
    return connection.app.state.face


class _NotAnImage(Exception):
    """`read_image` refused the upload (415); its message."""


def _header_pixels(data: bytes) -> tuple[int, str, tuple[int, int]] | None:
    """Pixels of an image from its header alone, how to say them ("W x H = N megapixels")
    and (W, H) ((0, 0) for an image past twice Pillow's pixel limit, whose size it does not
    give); None when Pillow cannot read a header (`read_image` then names the problem)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as image:
                width, height = image.size
    except Image.DecompressionBombError as exc:  # above twice Pillow's own limit
        found = re.search(r"\((\d+) pixels\)", str(exc))
        pixels = int(found.group(1)) if found else 2 * (Image.MAX_IMAGE_PIXELS or 0) + 1
        return pixels, f"{pixels / 1e6:,.0f} megapixels", (0, 0)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        return None
    pixels = width * height
    return pixels, f"{width} x {height} = {pixels / 1e6:,.0f} megapixels", (width, height)


def _image_response(data: bytes, fmt: str, headers: dict[str, str]) -> Response:
    return Response(
        data, media_type=MEDIA_TYPES[fmt], headers={"cache-control": "no-store", **headers}
    )


def _box(face: Any) -> list[float]:
    return np.asarray(face.box, dtype=np.float64).ravel().tolist()


def _server_timing(queued: float, worked: float) -> dict[str, str]:
    return {"server-timing": f"queue;dur={queued * 1e3:.1f}, work;dur={worked * 1e3:.1f}"}


def _build(state: FaceState, data: bytes, photo: Photo | None) -> tuple[Photo, Any]:
    """Decode an upload (unless done already) and make its session (in a worker thread)."""
    if photo is None:
        try:
            photo = read_image(data)
        except InvalidInputError as exc:
            raise _NotAnImage(str(exc)) from None
    return photo, state.session_factory(photo, state.prior)


async def page(request: Request) -> Response:
    """``GET /``: the page."""
    return FileResponse(STATIC_DIR / "index.html", headers={"cache-control": "no-cache"})


async def create_session(request: Request) -> Response:
    """``POST /api/sessions``: a photo in, its session out (201)."""
    state = _state(request)
    upload = await read_upload(request, state.max_upload_bytes, "photo", "the photo")
    if isinstance(upload, Response):
        return upload
    data = upload.data
    photo = None
    header = _header_pixels(data)
    if header is None:  # not an image as far as Pillow can tell: read_image says why
        try:
            photo = await run_in_threadpool(read_image, data)
        except InvalidInputError as exc:
            return error(415, str(exc))
        height, width = photo.pixels.shape[:2]
        header = (width * height, "", (width, height))
    pixels, size, (width, height) = header
    if pixels > state.max_pixels:
        return error(
            413,
            f"photo too large for the app ({size}); the limit is "
            f"{state.max_pixels / 1e6:g} megapixels",
        )
    needed = session_bytes(width, height) + len(data)  # the session, plus the upload
    if needed > state.max_session_bytes:
        return error(
            413,
            f"photo too large for this server: it needs {megabytes(needed)} of memory and "
            f"the server keeps {megabytes(state.max_session_bytes)} for all photos",
        )
    sessions = state.sessions
    try:
        sessions.reserve(needed)
    except SessionsFull as full:
        return JSONResponse(
            {"error": str(full)},
            status_code=503,
            headers={"retry-after": str(full.retry_after)},
        )
    try:
        (photo, session), queued, worked = await state.work.upload(_build, state, data, photo)
    except _NotAnImage as exc:
        sessions.release(needed)
        return error(415, str(exc))
    except InvalidInputError as exc:
        sessions.release(needed)
        return error(422, str(exc))
    except BaseException:
        sessions.release(needed)
        raise
    fmt = photo.format if photo.format in MEDIA_TYPES else "PNG"
    width, height = photo.size
    entry = SessionEntry(
        session=session,
        photo=photo,
        format=fmt,
        nbytes=session_bytes(width, height),
        last_used=state.clock(),
    )
    session_id = sessions.add(entry, needed)
    body = {
        "id": session_id,
        "width": width,
        "height": height,
        "format": fmt,
        "faces": [{"box": _box(face)} for face in session.faces],
        "parts": list(PARTS),
        "timings": {k: float(v) for k, v in dict(getattr(session, "timings", {})).items()},
    }
    return JSONResponse(body, status_code=201, headers=_server_timing(queued, worked))


async def image(request: Request) -> Response:
    """``GET /api/sessions/{id}/image``: the photo beautified with the request's weights (for
    every face, or per face)."""
    state = _state(request)
    with state.sessions.use(request.path_params["session_id"]) as entry:
        if entry is None:
            return error(404, state.expired)
        try:
            weights = parse_face_weights(
                request.query_params.get("weights"), len(entry.session.faces)
            )
        except InvalidInputError as exc:
            return error(400, str(exc))
        small = request.query_params.get("preview", "0")
        if small not in ("0", "1"):
            return error(400, f"preview must be 0 or 1, got {small!r}")
        preview = getattr(entry.session, "preview", None) if small == "1" else None
        fmt = "JPEG" if small == "1" else entry.format

        def render() -> bytes:
            if small == "0":
                return encode_image(entry.session.render(weights), fmt)
            if preview is None:  # a session without previews: its render, as a preview
                return jpeg(entry.session.render(weights), PREVIEW_JPEG_QUALITY)
            return jpeg(preview(weights, side=PREVIEW_SIDE), PREVIEW_JPEG_QUALITY)

        try:
            data, queued, worked = await state.work.render(entry, render)
        except InvalidInputError as exc:
            return error(422, str(exc))
    if data is SKIPPED:
        return Response(status_code=204, headers=_server_timing(queued, worked))
    return _image_response(data, fmt, _server_timing(queued, worked))


async def original(request: Request) -> Response:
    """``GET /api/sessions/{id}/original``: the uploaded photo, re-encoded."""
    state = _state(request)
    with state.sessions.use(request.path_params["session_id"]) as entry:
        if entry is None:
            return error(404, state.expired)
        data, queued, worked = await state.work.first(
            encode_image, entry.photo.pixels, entry.format
        )
    return _image_response(data, entry.format, _server_timing(queued, worked))


async def camera(websocket: WebSocket) -> None:
    """``WebSocket /api/camera``: one camera connection, while there is room for it."""
    state = _state(websocket)
    await websocket.accept()
    if len(state.cameras) >= state.max_cameras:
        with quiet_close():
            await websocket.close(1013, state.camera_busy)
        return
    stream = CameraStream(websocket, state.work, state.prior, state.camera_factory)
    state.cameras.add(stream)
    try:
        await stream.run()
    finally:
        state.cameras.discard(stream)


__all__ = [
    "PREVIEW_JPEG_QUALITY",
    "FaceState",
    "SessionFactory",
    "camera",
    "create_session",
    "image",
    "original",
    "page",
]
