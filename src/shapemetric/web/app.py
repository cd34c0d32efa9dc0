"""The browser app of thesis chapter 5: upload a photo, beautify it, tune each part.

One page (``static/index.html``) talks to a small JSON/image API. An upload is decoded and
handed to a session (`shapemetric.face.session.FaceSession` unless another factory is given),
which finds the faces and caches the expensive work (landmarks, mean-shift); moving a slider only
asks the session to re-render, which redoes the reshaping and the warp.

Routes
------
``GET /``
    The page.
``GET /static/{path}``
    Files of this package's ``static`` folder, nothing outside it (404).
``POST /api/sessions``
    Multipart form with a ``photo`` file. 201 with ``{"id", "width", "height", "faces":
    [{"box"}], "parts", "format", "timings"}``; 400 for a malformed form, 413 over the size
    limit, 415 for a file that is not a readable image, 422 when no face is found.
``GET /api/sessions/{id}/image?weights={"jawline": 0.5, ...}``
    The beautified photo in the upload's format (JPEG, PNG or WebP; other formats as PNG).
    ``weights`` is a JSON object of part (or alias) names to weights in [0, 1], every part 1
    when omitted; 400 for bad weights, 404 for an unknown session, 422 when the session cannot
    render these weights (its `InvalidInputError`).
``GET /api/sessions/{id}/original``
    The uploaded photo, decoded and re-encoded like the result (EXIF orientation applied).

Errors are JSON ``{"error": "<one line>"}``. Uploads are kept in memory only, never written to
disk, in an LRU of at most ``max_sessions`` sessions; session ids are unguessable
(`secrets.token_urlsafe`).
"""

from __future__ import annotations

import json
import secrets
import threading
from collections import OrderedDict
from collections.abc import AsyncGenerator, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import Photo, encode_image, read_image
from shapemetric.face.parts import PARTS, part_weights

PIP_LINE = "pip install 'shapemetric[web]'"
"""The install line named when the web extra is missing."""

try:
    from starlette.applications import Starlette
    from starlette.concurrency import run_in_threadpool
    from starlette.datastructures import UploadFile
    from starlette.exceptions import HTTPException
    from starlette.formparsers import MultiPartException, MultiPartParser
    from starlette.requests import Request
    from starlette.responses import FileResponse, JSONResponse, Response
    from starlette.routing import Mount, Route
    from starlette.staticfiles import StaticFiles
    from starlette.types import ASGIApp, Message, Receive, Scope, Send
except ImportError:
    raise ImportError(f"the web app needs Starlette and python-multipart: {PIP_LINE}") from None

STATIC_DIR = Path(__file__).resolve().parent / "static"
"""The only folder the app serves files from."""

MEDIA_TYPES = {"JPEG": "image/jpeg", "PNG": "image/png", "WEBP": "image/webp"}
"""Media type of each output format."""

SECURITY_HEADERS = {
    "content-security-policy": (
        "default-src 'self'; img-src 'self' blob: data:; object-src 'none'; base-uri 'none'; "
        "form-action 'none'; frame-ancestors 'none'"
    ),
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
}
"""Headers added to every response: same-origin scripts, styles and requests only."""

SessionFactory = Callable[[Photo, Any], Any]
"""``factory(photo, prior) -> session`` with ``.render(weights) -> (H, W, 3) uint8`` and
``.faces`` (each with a ``box``); raises `InvalidInputError` when no face is found."""


class _TooLarge(Exception):
    """The request body went over the upload limit while streaming."""


class _InMemoryMultiPartParser(MultiPartParser):
    """Starlette's parser, with uploads spooled in memory only (the body size is bounded)."""

    spool_max_size = 2**62


@dataclass(eq=False)
class _Entry:
    """A session with the photo it was made from and its output format."""

    session: Any
    photo: Photo
    format: str
    lock: threading.Lock = field(default_factory=threading.Lock)
    original: bytes | None = None


class _Sessions:
    """A thread-safe LRU of sessions by id."""

    def __init__(self, max_sessions: int) -> None:
        self.max_sessions = max_sessions
        self._entries: OrderedDict[str, _Entry] = OrderedDict()
        self._lock = threading.Lock()

    def add(self, entry: _Entry) -> str:
        session_id = secrets.token_urlsafe(16)
        with self._lock:
            self._entries[session_id] = entry
            while len(self._entries) > self.max_sessions:
                self._entries.popitem(last=False)
        return session_id

    def get(self, session_id: str) -> _Entry | None:
        with self._lock:
            entry = self._entries.get(session_id)
            if entry is not None:
                self._entries.move_to_end(session_id)
            return entry

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)


class _SecurityHeaders:
    """ASGI middleware adding `SECURITY_HEADERS` to every HTTP response."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {name.lower() for name, _ in headers}
                for name, value in SECURITY_HEADERS.items():
                    if name.encode() not in present:
                        headers.append((name.encode(), value.encode()))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


async def _http_error(request: Request, exc: HTTPException) -> JSONResponse:
    """Starlette's own errors (unknown route, wrong method) as JSON, like ours."""
    return _error(exc.status_code, str(exc.detail))


async def _server_error(request: Request, exc: Exception) -> JSONResponse:
    return _error(500, f"internal error ({type(exc).__name__})")


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _image_response(data: bytes, fmt: str) -> Response:
    return Response(data, media_type=MEDIA_TYPES[fmt], headers={"cache-control": "no-store"})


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
    if not isinstance(weights, dict):
        raise InvalidInputError(
            f"weights must be a JSON object of part names to numbers, got {type(weights).__name__}"
        )
    part_weights(weights)
    return {name: float(value) for name, value in weights.items()}


def _box(face: Any) -> list[float]:
    return np.asarray(face.box, dtype=np.float64).ravel().tolist()


def create_app(
    prior: Any,
    session_factory: SessionFactory | None = None,
    max_upload_bytes: int = 20_000_000,
    max_sessions: int = 16,
    max_pixels: int = 25_000_000,
    max_parallel: int = 2,
) -> Starlette:
    """Build the web app.

    Parameters
    ----------
    prior : FacePrior
        Passed to every session.
    session_factory : callable, optional
        ``session_factory(photo, prior) -> session`` (see `SessionFactory`);
        `shapemetric.face.session.FaceSession` by default.
    max_upload_bytes : int
        Largest request body accepted by ``POST /api/sessions``, in bytes (the photo plus a few
        hundred bytes of form framing); checked on Content-Length and while streaming.
    max_sessions : int
        Sessions kept in memory; the least recently used is dropped beyond this.
    max_pixels : int
        Largest photo the app accepts (width x height; 413 beyond), below the command line's
        limit: every session keeps its photo in memory.
    max_parallel : int
        Detections and renders run at once (each takes memory of the order of 20 bytes a
        pixel); further requests wait.

    Returns
    -------
    starlette.applications.Starlette
        With ``app.state.sessions`` the session store.
    """
    if max_upload_bytes < 1:
        raise InvalidInputError(f"max_upload_bytes must be >= 1, got {max_upload_bytes}")
    if max_sessions < 1:
        raise InvalidInputError(f"max_sessions must be >= 1, got {max_sessions}")
    if session_factory is None:
        from shapemetric.face.session import FaceSession

        session_factory = FaceSession
    sessions = _Sessions(max_sessions)
    work = threading.BoundedSemaphore(max_parallel)

    def factory(photo, prior):
        with work:
            return session_factory(photo, prior)

    too_large = f"upload too large; the limit is {max_upload_bytes:,} bytes"

    async def limited_stream(request: Request) -> AsyncGenerator[bytes, None]:
        size = 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > max_upload_bytes:
                raise _TooLarge
            yield chunk

    async def page(request: Request) -> Response:
        return FileResponse(STATIC_DIR / "index.html", headers={"cache-control": "no-cache"})

    async def create_session(request: Request) -> Response:
        length = request.headers.get("content-length", "0")
        if not length.isdigit():
            return _error(400, f"bad Content-Length {length!r}")
        if int(length) > max_upload_bytes:
            return _error(413, too_large)
        if not request.headers.get("content-type", "").startswith("multipart/form-data"):
            return _error(400, "send the photo as multipart/form-data in a field named 'photo'")
        parser = _InMemoryMultiPartParser(
            request.headers, limited_stream(request), max_files=1, max_fields=16
        )
        try:
            form = await parser.parse()
        except _TooLarge:
            return _error(413, too_large)
        except MultiPartException as exc:
            return _error(400, f"malformed form: {exc.message}")
        try:
            upload = form.get("photo")
            if not isinstance(upload, UploadFile):
                return _error(400, "no file in the form field 'photo'")
            data = await upload.read()
        finally:
            await form.close()
        try:
            photo = await run_in_threadpool(read_image, data)
        except InvalidInputError as exc:
            return _error(415, str(exc))
        if photo.pixels.shape[0] * photo.pixels.shape[1] > max_pixels:
            return _error(413, f"photo too large for the app; the limit is {max_pixels:,} pixels")
        try:
            session = await run_in_threadpool(factory, photo, prior)
        except InvalidInputError as exc:
            return _error(422, str(exc))
        fmt = photo.format if photo.format in MEDIA_TYPES else "PNG"
        session_id = sessions.add(_Entry(session=session, photo=photo, format=fmt))
        width, height = photo.size
        body = {
            "id": session_id,
            "width": width,
            "height": height,
            "format": fmt,
            "faces": [{"box": _box(face)} for face in session.faces],
            "parts": list(PARTS),
            "timings": {k: float(v) for k, v in dict(getattr(session, "timings", {})).items()},
        }
        return JSONResponse(body, status_code=201)

    def lookup(request: Request) -> _Entry | None:
        return sessions.get(request.path_params["session_id"])

    async def image(request: Request) -> Response:
        entry = lookup(request)
        if entry is None:
            return _error(404, "unknown or expired session; upload the photo again")
        try:
            weights = parse_weights(request.query_params.get("weights"))
        except InvalidInputError as exc:
            return _error(400, str(exc))

        def render() -> bytes:
            with entry.lock, work:
                pixels = entry.session.render(weights)
            return encode_image(pixels, entry.format)

        try:
            data = await run_in_threadpool(render)
        except InvalidInputError as exc:
            return _error(422, str(exc))
        return _image_response(data, entry.format)

    async def original(request: Request) -> Response:
        entry = lookup(request)
        if entry is None:
            return _error(404, "unknown or expired session; upload the photo again")

        def encode() -> bytes:
            with entry.lock:
                if entry.original is None:
                    entry.original = encode_image(entry.photo.pixels, entry.format)
                return entry.original

        return _image_response(await run_in_threadpool(encode), entry.format)

    app = Starlette(
        routes=[
            Route("/", page, methods=["GET"]),
            Route("/api/sessions", create_session, methods=["POST"]),
            Route("/api/sessions/{session_id}/image", image, methods=["GET"]),
            Route("/api/sessions/{session_id}/original", original, methods=["GET"]),
            Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"),
        ],
        exception_handlers={HTTPException: _http_error, Exception: _server_error},
    )
    app.add_middleware(_SecurityHeaders)
    app.state.sessions = sessions
    return app


def serve(prior: Any, host: str = "127.0.0.1", port: int = 8000, quiet: bool = False) -> None:
    """Run the app with uvicorn until interrupted (Ctrl-C).

    Parameters
    ----------
    prior : FacePrior
    host : str
        Interface to listen on; the default is reachable from this machine only.
    port : int
        1-65535. A port already in use is an ``InvalidInputError``, before anything starts.
    quiet : bool
        Log warnings only, not each request.
    """
    import errno
    import socket

    try:
        import uvicorn
    except ImportError:
        raise ImportError(f"serving the web app needs uvicorn: {PIP_LINE}") from None
    from shapemetric.errors import InvalidInputError

    if not 0 < int(port) < 65536:
        raise InvalidInputError(f"port {port}: a port lies in 1-65535")
    # bind once here, so that a port in use is one line before uvicorn starts (and logs)
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does
        try:
            probe.bind((host, port))
        except OSError as exc:
            in_use = exc.errno == errno.EADDRINUSE
            reason = "already in use" if in_use else (exc.strerror or str(exc))
            raise InvalidInputError(f"cannot listen on {host}:{port}: {reason}") from None
    options = {"log_level": "warning"} if quiet else {}
    if not quiet:
        print(f"shapemetric: serving on http://{host}:{port} (Ctrl-C stops)", flush=True)
    uvicorn.run(create_app(prior), host=host, port=port, **options)


__all__ = ["MEDIA_TYPES", "STATIC_DIR", "create_app", "parse_weights", "serve"]
