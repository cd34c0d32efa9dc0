"""The browser app of thesis chapter 5: upload a photo, beautify it, tune each part.

One page (``static/index.html``) talks to a small JSON/image API. An upload is decoded and
handed to a session (`shapemetric.face.session.FaceSession` unless another factory is given),
which finds the faces and caches the expensive work (landmarks, mean-shift); moving a slider only
asks the session to re-render, which redoes the reshaping and the warp.

Routes
------
``GET /``
    The page.
``GET /meshes``, ``/api/meshes...``
    The mesh page: a mesh's saliency map, computed in the background (`shapemetric.web.meshes`).
``GET /static/{path}``
    Files of this package's ``static`` folder, nothing outside it (404).
``POST /api/sessions``
    Multipart form with a ``photo`` file. 201 with ``{"id", "width", "height", "faces":
    [{"box"}], "parts", "format", "timings"}``; 400 for a malformed form; 413 over the upload
    limit in bytes, or over the pixel limit (read from the image's header, before anything is
    decoded), or for a photo that needs more memory than the server keeps for all sessions;
    415 for a file that is not a readable image; 422 when no face is found; 503 with a
    ``Retry-After`` (seconds) when the memory for sessions is full.
``GET /api/sessions/{id}/image?weights={"jawline": 0.5, ...}&preview=1``
    The beautified photo in the upload's format (JPEG, PNG or WebP; other formats as PNG).
    ``weights`` is a JSON object of part (or alias) names to weights in [0, 1], every part 1
    when omitted. ``preview=1``: a copy reduced to a longer side of `PREVIEW_SIDE` pixels
    (the session's ``preview``, several times cheaper), for a slider being moved, always as a
    JPEG (`PREVIEW_JPEG_QUALITY`; it is shown, not downloaded, and PNG or WebP would take
    longer to encode than to render); ``preview=0`` or omitted: the full-resolution photo.
    204 (no body) when a newer request for the same session arrived while this one was still
    waiting: this one is skipped and the newer one answered. 400 for bad weights or a bad
    ``preview``, 404 for an unknown or expired session, 422 when the session cannot render
    these weights (its `InvalidInputError`).
``GET /api/sessions/{id}/original``
    The uploaded photo, decoded and re-encoded like the result (EXIF orientation applied).
``WebSocket /api/camera``
    Live camera mode: the client sends frames as binary messages (each a JPEG, PNG or WebP
    image of at most `CAMERA_MAX_PIXELS` pixels and `CAMERA_MAX_FRAME_BYTES` bytes) and, at any
    time, the part weights as a text message ``{"weights": {...}}`` (as the ``weights``
    parameter above). For each frame it beautifies, the server answers with a text message
    ``{"frame", "faces", "reshaped", "weights", "dropped", "queue_ms", "work_ms"}`` (``weights``:
    those the frame was beautified with, null for the default) followed by a binary message,
    the beautified frame as a JPEG. Frames are followed from one to the next by a
    `shapemetric.face.video.VideoBeautifier` (one per connection: its faces are tracked and
    smoothed, each face's target is computed once). The server works on one frame of a
    connection at a time and keeps only the newest one that arrived meanwhile (``dropped``
    counts the others); a client should send its next frame when it has the last answer.
    At most ``max_cameras`` connections at once: one more is accepted and closed at once with
    code 1013 (try again later) and the reason. A bad message closes the connection with a
    code and a one-line reason: 1003 (not an image), 1007 (bad weights), 1009 (frame too
    large); no frame for `CAMERA_IDLE_SECONDS` closes it with 1000; 1011 when the server
    cannot beautify frames (the face extra is missing).

Errors are JSON ``{"error": "<one line>"}``. Session ids are unguessable
(`secrets.token_urlsafe`).

Under load
----------
Uploads are kept in memory only, never written to disk. Each session is counted at
`session_bytes` (its decoded photo plus a fixed overhead) and all of them together at most at
``max_session_bytes``. A session expires after ``idle_seconds`` without a request, and only
then: a session in use is never dropped to make room. An upload that does not fit is refused
with 503 and a ``Retry-After`` of the time until enough sessions could have expired.

The expensive work (decoding an upload, finding its faces and running the mean-shift, i.e.
building the session; rendering and encoding) runs at most ``workers`` jobs at once, of which
at most ``workers - 1`` (at least 1) build sessions: renders of existing sessions go ahead of
new uploads, and with two workers or more one is always left for them. A session renders one
request at a time, and of those waiting behind it only the newest is kept. Camera frames run
after the renders waiting and before uploads, at most ``max(1, workers - 1)`` of them at once
(so with two workers or more, one is never taken by cameras), one per connection at a time.
Work that runs answers with a ``Server-Timing`` header: ``queue`` (waiting for a worker) and
``work``, in milliseconds.
"""

from __future__ import annotations

import asyncio
import io
import json
import math
import re
import secrets
import sys
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face import image_io
from shapemetric.face.image_io import Photo, encode_image, read_image
from shapemetric.face.parts import PARTS, part_weights
from shapemetric.web.limits import (
    CAMERA_IDLE_SECONDS,
    CAMERA_MAX_FRAME_BYTES,
    CAMERA_MAX_PIXELS,
    IDLE_SECONDS,
    MAX_CAMERAS,
    MAX_PIXELS,
    MAX_SESSION_BYTES,
    MAX_UPLOAD_BYTES,
    PREVIEW_SIDE,
    WORKERS,
    session_bytes,
)

PIP_LINE = "pip install 'shapemetric[web]'"
"""The install line named when the web extra is missing."""

try:
    from starlette.applications import Starlette
    from starlette.concurrency import run_in_threadpool
    from starlette.exceptions import HTTPException
    from starlette.requests import Request
    from starlette.responses import FileResponse, JSONResponse, Response
    from starlette.routing import Mount, Route, WebSocketRoute
    from starlette.staticfiles import StaticFiles
    from starlette.types import ASGIApp, Message, Receive, Scope, Send
    from starlette.websockets import WebSocket, WebSocketDisconnect
except ImportError:
    raise ImportError(f"the web app needs Starlette and python-multipart: {PIP_LINE}") from None

from shapemetric.web.forms import STATIC_DIR, read_upload  # noqa: E402
from shapemetric.web.forms import duration as _duration  # noqa: E402
from shapemetric.web.forms import error as _error  # noqa: E402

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
``.faces`` (each with a ``box``); raises `InvalidInputError` when no face is found. A session
with ``.preview(weights, side=...)`` answers ``preview=1`` with it (``render`` otherwise)."""

CameraFactory = Callable[[Any], Any]
"""``factory(prior) -> beautifier`` for one camera connection, with
``.process(pixels, t) -> result`` (``result.pixels`` (H, W, 3) uint8, ``result.faces``,
``result.reshaped``) and ``.set_weights(weights)``, as `shapemetric.face.video.VideoBeautifier`;
called in a worker thread at the connection's first frame."""

CAMERA_JPEG_QUALITY = 85
"""JPEG quality of the beautified camera frames sent back."""

PREVIEW_JPEG_QUALITY = 90
"""JPEG quality of previews (``preview=1``)."""


def _megabytes(nbytes: float) -> str:
    return f"{nbytes / 1e6:,.0f} MB"


class _NotAnImage(Exception):
    """`read_image` refused the upload (415); its message."""


class _Full(Exception):
    """No room for another session: the message and the seconds until there may be."""

    def __init__(self, message: str, retry_after: int) -> None:
        super().__init__(message)
        self.retry_after = retry_after


@dataclass(eq=False)
class _Ticket:
    """One job's place in the queue; `future` is resolved on its event loop: True to run,
    False when a newer render of the same session superseded it."""

    future: asyncio.Future
    loop: asyncio.AbstractEventLoop
    upload: bool = False
    camera: bool = False
    queued_at: float = field(default_factory=time.perf_counter)
    granted: bool = False
    dropped: bool = False


@dataclass(eq=False)
class _Entry:
    """A session with the photo it was made from, its output format and its bookkeeping."""

    session: Any
    photo: Photo
    format: str
    nbytes: int
    last_used: float
    active: int = 0  # requests of this session being answered now
    waiting: _Ticket | None = None  # its newest render waiting for a worker
    rendering: bool = False


class _Sessions:
    """Sessions by id, bounded by the bytes they hold; a session expires only when idle.

    ``clock() -> seconds`` (monotonic) is injectable for tests.
    """

    def __init__(self, max_bytes: int, idle_seconds: float, clock: Callable[[], float]) -> None:
        self.max_bytes = max_bytes
        self.idle_seconds = idle_seconds
        self._clock = clock
        self._entries: dict[str, _Entry] = {}
        self._reserved = 0
        self._lock = threading.Lock()

    def _expire(self, now: float) -> None:
        for session_id, entry in list(self._entries.items()):
            if entry.active == 0 and now - entry.last_used > self.idle_seconds:
                del self._entries[session_id]

    def _used(self) -> int:
        return self._reserved + sum(e.nbytes for e in self._entries.values())

    @property
    def used_bytes(self) -> int:
        """Bytes counted now: the sessions, and uploads being turned into sessions."""
        with self._lock:
            self._expire(self._clock())
            return self._used()

    def reserve(self, nbytes: int) -> None:
        """Count ``nbytes`` for an upload in progress; `_Full` when they do not fit."""
        with self._lock:
            now = self._clock()
            self._expire(now)
            used = self._used()
            if used + nbytes <= self.max_bytes:
                self._reserved += nbytes
                return
            # the earliest time enough idle sessions can have expired (a full idle period when
            # what holds the memory is in use or still being built)
            need, freed, wait = used + nbytes - self.max_bytes, 0, self.idle_seconds
            for entry in sorted(self._entries.values(), key=lambda e: e.last_used):
                if entry.active == 0:
                    freed += entry.nbytes
                    if freed >= need:
                        wait = entry.last_used + self.idle_seconds - now
                        break
            retry_after = math.floor(max(wait, 0.0)) + 1  # expiry needs strictly longer
        raise _Full(
            f"the server is full: the photos it holds take {_megabytes(used)} of its "
            f"{_megabytes(self.max_bytes)}; try again in {_duration(retry_after)}",
            retry_after,
        )

    def release(self, nbytes: int) -> None:
        """Give back what `reserve` counted for an upload that did not become a session."""
        with self._lock:
            self._reserved -= nbytes

    def add(self, entry: _Entry, reserved: int) -> str:
        """Store a session in place of the ``reserved`` bytes of its upload; its new id."""
        session_id = secrets.token_urlsafe(16)
        with self._lock:
            self._reserved -= reserved
            entry.last_used = self._clock()
            self._entries[session_id] = entry
        return session_id

    def get(self, session_id: str) -> _Entry | None:
        """The session with this id, None when unknown or expired (this is not a use)."""
        with self._lock:
            self._expire(self._clock())
            return self._entries.get(session_id)

    @contextmanager
    def use(self, session_id: str) -> Iterator[_Entry | None]:
        """The session for a request: never expired while it lasts, idle from its end."""
        with self._lock:
            now = self._clock()
            self._expire(now)
            entry = self._entries.get(session_id)
            if entry is not None:
                entry.active += 1
                entry.last_used = now
        try:
            yield entry
        finally:
            if entry is not None:
                with self._lock:
                    entry.active -= 1
                    entry.last_used = self._clock()

    def __len__(self) -> int:
        with self._lock:
            self._expire(self._clock())
            return len(self._entries)


SKIPPED = object()
"""What `_Work.render` gives for a render superseded while it waited."""


def _resolve(future: asyncio.Future, value: bool) -> None:
    if not future.done():
        future.set_result(value)


class _Work:
    """The bounded pool of expensive work: at most ``workers`` jobs at once, renders first.

    Jobs run in a pool of ``workers`` threads once admitted here. Renders (and encoding originals)
    are admitted first, then camera frames, then uploads; at most ``max(1, workers - 1)``
    uploads run at once, and as many camera frames. A session renders one request at a time;
    a newer request for it replaces the one waiting (which is answered `SKIPPED`), and sessions
    with a render waiting take turns.
    """

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.max_uploads = max(1, workers - 1)
        self.max_camera_frames = max(1, workers - 1)
        self.skipped = 0
        self._running = 0
        self._running_uploads = 0
        self._running_cameras = 0
        self._first: deque[_Entry | _Ticket] = deque()
        self._cameras: deque[_Ticket] = deque()
        self._uploads: deque[_Ticket] = deque()
        self._queued: set[_Ticket] = set()
        self._lock = threading.Lock()
        # threads of its own, as many as may run: fewer threads, fewer malloc arenas holding
        # freed photos (Starlette's pool has 40)
        self._threads = ThreadPoolExecutor(workers, thread_name_prefix="shapemetric-web")

    @property
    def waiting(self) -> int:
        """Jobs waiting for a worker now."""
        with self._lock:
            return len(self._queued)

    @property
    def running(self) -> int:
        """Jobs running now."""
        with self._lock:
            return self._running

    def _ticket(self, upload: bool = False, camera: bool = False) -> _Ticket:
        loop = asyncio.get_running_loop()
        ticket = _Ticket(future=loop.create_future(), loop=loop, upload=upload, camera=camera)
        self._queued.add(ticket)
        return ticket

    def _grant(self, ticket: _Ticket, value: bool) -> None:
        ticket.loop.call_soon_threadsafe(_resolve, ticket.future, value)

    def _dispatch(self) -> None:
        """Start what may start (holding the lock)."""
        while self._running < self.workers:
            ticket = None
            while self._first and ticket is None:
                item = self._first.popleft()
                if isinstance(item, _Ticket):
                    ticket = None if item.dropped else item
                elif item.waiting is not None and not item.rendering:
                    ticket, item.waiting, item.rendering = item.waiting, None, True
            if ticket is None and self._running_cameras < self.max_camera_frames:
                while self._cameras and ticket is None:
                    item = self._cameras.popleft()
                    ticket = None if item.dropped else item
                if ticket is not None:
                    self._running_cameras += 1
            if ticket is None and self._running_uploads < self.max_uploads:
                while self._uploads and ticket is None:
                    item = self._uploads.popleft()
                    ticket = None if item.dropped else item
                if ticket is not None:
                    self._running_uploads += 1
            if ticket is None:
                return
            ticket.granted = True
            self._queued.discard(ticket)
            self._running += 1
            self._grant(ticket, True)

    def _finish(self, ticket: _Ticket, entry: _Entry | None) -> None:
        """A job ended (holding the lock)."""
        self._running -= 1
        if ticket.upload:
            self._running_uploads -= 1
        if ticket.camera:
            self._running_cameras -= 1
        if entry is not None:
            entry.rendering = False
            if entry.waiting is not None:
                self._first.append(entry)
        self._dispatch()

    async def _run(self, ticket: _Ticket, entry: _Entry | None, fn, *args):
        try:
            granted = await ticket.future
        except asyncio.CancelledError:
            with self._lock:
                if ticket.granted:
                    self._finish(ticket, entry)
                else:
                    ticket.dropped = True
                    self._queued.discard(ticket)
                    if entry is not None and entry.waiting is ticket:
                        entry.waiting = None
            raise
        if not granted:
            return SKIPPED, time.perf_counter() - ticket.queued_at, 0.0
        started = time.perf_counter()
        job = asyncio.get_running_loop().run_in_executor(self._threads, partial(fn, *args))
        try:
            result = await asyncio.shield(job)
        except asyncio.CancelledError:  # the request is gone; the job ends in its own time
            job.add_done_callback(lambda done: self._ended(done, ticket, entry))
            raise
        except BaseException:
            self._ended(job, ticket, entry)
            raise
        self._ended(job, ticket, entry)
        return result, started - ticket.queued_at, time.perf_counter() - started

    def _ended(self, job: asyncio.Future, ticket: _Ticket, entry: _Entry | None) -> None:
        if not job.cancelled():
            job.exception()  # retrieved: a request that went away has no one to tell
        with self._lock:
            self._finish(ticket, entry)

    async def upload(self, fn, *args) -> tuple[Any, float, float]:
        """Run ``fn(*args)`` as an upload; (its result, seconds queued, seconds run)."""
        with self._lock:
            ticket = self._ticket(upload=True)
            self._uploads.append(ticket)
            self._dispatch()
        return await self._run(ticket, None, fn, *args)

    async def camera(self, fn, *args) -> tuple[Any, float, float]:
        """Run ``fn(*args)`` as a camera frame (after renders, before uploads)."""
        with self._lock:
            ticket = self._ticket(camera=True)
            self._cameras.append(ticket)
            self._dispatch()
        return await self._run(ticket, None, fn, *args)

    async def first(self, fn, *args) -> tuple[Any, float, float]:
        """Run ``fn(*args)`` ahead of uploads (short work for an existing session)."""
        with self._lock:
            ticket = self._ticket()
            self._first.append(ticket)
            self._dispatch()
        return await self._run(ticket, None, fn, *args)

    async def render(self, entry: _Entry, fn, *args) -> tuple[Any, float, float]:
        """Run ``fn(*args)`` as the session's render, or give `SKIPPED` if superseded."""
        with self._lock:
            ticket = self._ticket()
            previous, entry.waiting = entry.waiting, ticket
            if previous is not None:
                previous.dropped = True
                self._queued.discard(previous)
                self.skipped += 1
                self._grant(previous, False)
            elif not entry.rendering:
                self._first.append(entry)
            self._dispatch()
        return await self._run(ticket, entry, fn, *args)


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


def _image_response(data: bytes, fmt: str, headers: dict[str, str]) -> Response:
    return Response(
        data, media_type=MEDIA_TYPES[fmt], headers={"cache-control": "no-store", **headers}
    )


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
    return _checked_weights(weights)


def _checked_weights(weights: Any) -> dict[str, float] | None:
    """`parse_weights` of a parsed JSON value (None: the default)."""
    if weights is None:
        return None
    if not isinstance(weights, dict):
        raise InvalidInputError(
            f"weights must be a JSON object of part names to numbers, got {type(weights).__name__}"
        )
    part_weights(weights)
    return {name: float(value) for name, value in weights.items()}


class _CameraClosed(Exception):
    """Close a camera connection with this code and one-line reason."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        # a close frame holds at most 123 bytes of reason
        self.reason = reason.encode()[:123].decode(errors="ignore")


def _camera_weights(text: str) -> dict[str, float] | None:
    """The weights of a camera connection's text message ``{"weights": {...}}``."""
    try:
        message = json.loads(text)
    except ValueError:
        message = None
    if not isinstance(message, dict) or set(message) != {"weights"}:
        raise _CameraClosed(1007, 'a text message must be {"weights": {part: weight, ...}}')
    try:
        return _checked_weights(message["weights"])
    except InvalidInputError as exc:
        raise _CameraClosed(1007, str(exc)) from None


class _FrameTooLarge(ValueError):
    """A camera frame over `CAMERA_MAX_PIXELS`."""


def _decode_frame(data: bytes) -> np.ndarray:
    """Decode one camera frame.

    Parameters
    ----------
    data : bytes
        A JPEG, PNG or WebP image of at most `CAMERA_MAX_PIXELS` pixels.

    Returns
    -------
    (H, W, 3) uint8, RGB.

    Raises
    ------
    ValueError
        Not such an image, or too large; the message says which.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as image:
                if image.format not in MEDIA_TYPES:
                    raise ValueError(
                        f"a camera frame must be a JPEG, PNG or WebP image, not {image.format}"
                    )
                width, height = image.size
                if width * height > CAMERA_MAX_PIXELS:
                    raise _FrameTooLarge(
                        f"camera frame too large ({width} x {height}); the limit is "
                        f"{CAMERA_MAX_PIXELS:,} pixels (1280 x 720)"
                    )
                return np.asarray(image.convert("RGB"))
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, SyntaxError):
        raise ValueError("a camera frame must be a JPEG, PNG or WebP image") from None


def _jpeg(pixels: np.ndarray, quality: int) -> bytes:
    """Pixels as a JPEG (a camera frame, a preview): faster than `encode_image`'s quality."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(pixels)).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()


class _CameraStream:
    """One camera connection: frames in, beautified frames out, the newest frame only.

    A task receives the messages as they come; `run` works on one frame at a time in the pool.
    Frames kept: the one being worked on (or about to be) and the newest that came after it; a
    frame that arrives when one is already waiting replaces it (`dropped` counts those).
    Weights apply from the next frame worked on.
    """

    def __init__(self, websocket: WebSocket, work: _Work, prior: Any, factory) -> None:
        self.websocket = websocket
        self.work = work
        self.prior = prior
        self.factory = factory
        self.beautifier = None
        self.pending: deque[tuple[bytes, float]] = deque()  # frames kept, oldest first
        self.busy = False  # a frame is being worked on (or was taken to be)
        self.weights: dict[str, float] | None = None
        self.applied: dict[str, float] | None = None
        self.frames = 0
        self.dropped = 0
        self.closing: _CameraClosed | None = None
        self.gone = False
        self.wake = asyncio.Event()

    async def _receive(self) -> None:
        try:
            while True:
                message = await self.websocket.receive()
                if message["type"] == "websocket.disconnect":
                    self.gone = True
                    return
                data, text = message.get("bytes"), message.get("text")
                if data is not None:
                    if len(data) > CAMERA_MAX_FRAME_BYTES:
                        raise _CameraClosed(
                            1009,
                            f"camera frame too large ({len(data):,} bytes); the limit is "
                            f"{CAMERA_MAX_FRAME_BYTES:,} bytes",
                        )
                    if len(self.pending) >= (1 if self.busy else 2):
                        self.pending.pop()
                        self.dropped += 1
                    self.pending.append((data, time.monotonic()))
                    self.wake.set()
                elif text is not None:
                    self.weights = _camera_weights(text)
        except _CameraClosed as closed:
            self.closing = closed
        except (WebSocketDisconnect, RuntimeError, OSError):  # the connection broke
            self.gone = True
        finally:
            self.wake.set()

    def _process(self, data: bytes, t: float, weights) -> tuple[bytes, int, bool]:
        """Decode, beautify and encode one frame (in a worker thread)."""
        try:
            pixels = _decode_frame(data)
        except ValueError as exc:
            code = 1009 if isinstance(exc, _FrameTooLarge) else 1003
            raise _CameraClosed(code, str(exc)) from None
        try:
            if self.beautifier is None:
                self.beautifier = self.factory(self.prior)
            if weights != self.applied:
                self.beautifier.set_weights(weights)
                self.applied = weights
            result = self.beautifier.process(pixels, t)
        except ImportError as exc:  # the face extra is missing (dlib loads at the first frame)
            raise _CameraClosed(1011, f"camera mode is not available: {exc}") from None
        return _jpeg(result.pixels, CAMERA_JPEG_QUALITY), len(result.faces), bool(result.reshaped)

    async def _send(self, info: dict, data: bytes) -> bool:
        """Send one answer; False when the client has gone."""
        try:
            await self.websocket.send_text(json.dumps(info))
            await self.websocket.send_bytes(data)
        except (WebSocketDisconnect, RuntimeError, OSError):
            self.gone = True
            return False
        return True

    async def run(self) -> None:
        """Serve the connection until the client leaves or a bad message closes it."""
        receiver = asyncio.create_task(self._receive())
        try:
            await self._serve()
        except _CameraClosed as closed:
            if not self.gone:
                with _quiet_close():
                    await self.websocket.close(closed.code, closed.reason)
        finally:
            receiver.cancel()

    async def _next_frame(self) -> tuple[bytes, float] | None:
        """The frame waiting, or the next to come; None when the client has gone."""
        self.busy = False
        while not self.pending:
            try:
                await asyncio.wait_for(self.wake.wait(), timeout=CAMERA_IDLE_SECONDS)
            except TimeoutError:
                raise _CameraClosed(
                    1000, f"no camera frame for {CAMERA_IDLE_SECONDS:g} seconds: camera stopped"
                ) from None
            self.wake.clear()
            if self.closing is not None:
                raise self.closing
            if self.gone:
                return None
        self.busy = True
        return self.pending.popleft()

    async def _serve(self) -> None:
        frame = await self._next_frame()
        while frame is not None:
            data, t = frame
            weights = self.weights
            try:
                (out, faces, reshaped), queued, worked = await self.work.camera(
                    self._process, data, t, weights
                )
            except _CameraClosed:
                raise
            except Exception as exc:
                raise _CameraClosed(1011, f"internal error ({type(exc).__name__})") from None
            if self.closing is not None:
                raise self.closing
            if self.gone:
                return
            # the frame waiting now is taken before the answer goes out: one that the client
            # sends on this answer waits behind it, instead of replacing it
            frame = self.pending.popleft() if self.pending else None
            self.busy = frame is not None
            self.frames += 1
            info = {
                "frame": self.frames,
                "faces": faces,
                "reshaped": reshaped,
                "weights": weights,
                "dropped": self.dropped,
                "queue_ms": round(queued * 1e3, 1),
                "work_ms": round(worked * 1e3, 1),
            }
            if not await self._send(info, out):
                return
            if frame is None:
                frame = await self._next_frame()


@contextmanager
def _quiet_close() -> Iterator[None]:
    """Closing a connection the client may have closed meanwhile."""
    try:
        yield
    except (WebSocketDisconnect, RuntimeError, OSError):
        pass


def _box(face: Any) -> list[float]:
    return np.asarray(face.box, dtype=np.float64).ravel().tolist()


def _server_timing(queued: float, worked: float) -> dict[str, str]:
    return {"server-timing": f"queue;dur={queued * 1e3:.1f}, work;dur={worked * 1e3:.1f}"}


def create_app(
    prior: Any,
    session_factory: SessionFactory | None = None,
    max_upload_bytes: int = MAX_UPLOAD_BYTES,
    max_pixels: int = MAX_PIXELS,
    max_session_bytes: int = MAX_SESSION_BYTES,
    idle_seconds: float = IDLE_SECONDS,
    workers: int = WORKERS,
    max_cameras: int = MAX_CAMERAS,
    camera_factory: CameraFactory | None = None,
    clock: Callable[[], float] = time.monotonic,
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
        hundred bytes of form framing); checked on Content-Length and while streaming (413).
    max_pixels : int
        Largest photo the app accepts, width x height (413 beyond), read from the image's
        header before decoding; at most `shapemetric.face.image_io.MAX_PIXELS`.
    max_session_bytes : int
        Memory for all sessions together, bytes, each counted at `session_bytes`. An upload
        that does not fit is refused (503 with ``Retry-After``); one that could never fit,
        413.
    idle_seconds : float
        A session expires after this many seconds without a request, and never sooner.
    workers : int
        Jobs of expensive work at once (building a session, rendering, encoding); at most
        ``workers - 1`` of them (at least 1) build sessions. Each running job takes about 24
        bytes a pixel of its photo, on top of the sessions' memory.
    max_cameras : int
        Camera connections at once (``WebSocket /api/camera``), >= 0; 0 turns camera mode
        off. Camera frames run at most ``max(1, workers - 1)`` at once whatever this is.
    camera_factory : callable, optional
        ``camera_factory(prior) -> beautifier`` (see `CameraFactory`), one per connection;
        `shapemetric.face.video.VideoBeautifier` by default.
    clock : callable
        ``clock() -> seconds``, monotonic; the session expiry's time (tests inject a fake).

    Returns
    -------
    starlette.applications.Starlette
        With ``app.state.sessions`` the session store, ``app.state.work`` the pool and
        ``app.state.cameras`` the camera connections open now (a set; each with ``frames``,
        the frames answered, and ``dropped``, those replaced by a newer one before their
        turn), ``app.state.meshes`` the mesh page's jobs (`shapemetric.web.meshes`: its
        uploads share ``max_upload_bytes``, ``idle_seconds`` and the pool).

    Raises
    ------
    InvalidInputError
        A limit out of its range, naming it.
    """
    if max_upload_bytes < 1:
        raise InvalidInputError(f"max_upload_bytes must be >= 1, got {max_upload_bytes}")
    if not 1 <= max_pixels <= image_io.MAX_PIXELS:
        raise InvalidInputError(
            f"max_pixels must be in 1-{image_io.MAX_PIXELS:,} (the library's limit), "
            f"got {max_pixels:,}"
        )
    if max_session_bytes < 1:
        raise InvalidInputError(f"max_session_bytes must be >= 1, got {max_session_bytes}")
    if not idle_seconds > 0:
        raise InvalidInputError(f"idle_seconds must be > 0, got {idle_seconds}")
    if workers < 1:
        raise InvalidInputError(f"workers must be >= 1, got {workers}")
    if isinstance(max_cameras, bool) or int(max_cameras) != max_cameras or max_cameras < 0:
        raise InvalidInputError(f"max_cameras must be a whole number >= 0, got {max_cameras}")
    if session_factory is None:
        from shapemetric.face.session import FaceSession

        session_factory = FaceSession
    if camera_factory is None:

        def camera_factory(prior: Any) -> Any:
            from shapemetric.face.video import VideoBeautifier

            return VideoBeautifier(prior)

    sessions = _Sessions(max_session_bytes, idle_seconds, clock)
    work = _Work(workers)
    expired = (
        f"unknown or expired session (a photo is forgotten {_duration(idle_seconds)} after "
        "its last use); upload the photo again"
    )

    async def page(request: Request) -> Response:
        return FileResponse(STATIC_DIR / "index.html", headers={"cache-control": "no-cache"})

    def build(data: bytes, photo: Photo | None) -> tuple[Photo, Any]:
        if photo is None:
            try:
                photo = read_image(data)
            except InvalidInputError as exc:
                raise _NotAnImage(str(exc)) from None
        return photo, session_factory(photo, prior)

    async def create_session(request: Request) -> Response:
        upload = await read_upload(request, max_upload_bytes, "photo", "the photo")
        if isinstance(upload, Response):
            return upload
        data = upload.data
        photo = None
        header = _header_pixels(data)
        if header is None:  # not an image as far as Pillow can tell: read_image says why
            try:
                photo = await run_in_threadpool(read_image, data)
            except InvalidInputError as exc:
                return _error(415, str(exc))
            height, width = photo.pixels.shape[:2]
            header = (width * height, "", (width, height))
        pixels, size, (width, height) = header
        if pixels > max_pixels:
            return _error(
                413,
                f"photo too large for the app ({size}); the limit is "
                f"{max_pixels / 1e6:g} megapixels",
            )
        needed = session_bytes(width, height) + len(data)  # the session, plus the upload
        if needed > max_session_bytes:
            return _error(
                413,
                f"photo too large for this server: it needs {_megabytes(needed)} of memory and "
                f"the server keeps {_megabytes(max_session_bytes)} for all photos",
            )
        try:
            sessions.reserve(needed)
        except _Full as full:
            return JSONResponse(
                {"error": str(full)},
                status_code=503,
                headers={"retry-after": str(full.retry_after)},
            )
        try:
            (photo, session), queued, worked = await work.upload(build, data, photo)
        except _NotAnImage as exc:
            sessions.release(needed)
            return _error(415, str(exc))
        except InvalidInputError as exc:
            sessions.release(needed)
            return _error(422, str(exc))
        except BaseException:
            sessions.release(needed)
            raise
        fmt = photo.format if photo.format in MEDIA_TYPES else "PNG"
        width, height = photo.size
        entry = _Entry(
            session=session,
            photo=photo,
            format=fmt,
            nbytes=session_bytes(width, height),
            last_used=clock(),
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
        with sessions.use(request.path_params["session_id"]) as entry:
            if entry is None:
                return _error(404, expired)
            try:
                weights = parse_weights(request.query_params.get("weights"))
            except InvalidInputError as exc:
                return _error(400, str(exc))
            small = request.query_params.get("preview", "0")
            if small not in ("0", "1"):
                return _error(400, f"preview must be 0 or 1, got {small!r}")
            preview = getattr(entry.session, "preview", None) if small == "1" else None
            fmt = "JPEG" if small == "1" else entry.format

            def render() -> bytes:
                if small == "0":
                    return encode_image(entry.session.render(weights), fmt)
                if preview is None:  # a session without previews: its render, as a preview
                    return _jpeg(entry.session.render(weights), PREVIEW_JPEG_QUALITY)
                return _jpeg(preview(weights, side=PREVIEW_SIDE), PREVIEW_JPEG_QUALITY)

            try:
                data, queued, worked = await work.render(entry, render)
            except InvalidInputError as exc:
                return _error(422, str(exc))
        if data is SKIPPED:
            return Response(status_code=204, headers=_server_timing(queued, worked))
        return _image_response(data, fmt, _server_timing(queued, worked))

    async def original(request: Request) -> Response:
        with sessions.use(request.path_params["session_id"]) as entry:
            if entry is None:
                return _error(404, expired)
            data, queued, worked = await work.first(encode_image, entry.photo.pixels, entry.format)
        return _image_response(data, entry.format, _server_timing(queued, worked))

    cameras: set[_CameraStream] = set()  # connections open now (changed on the event loop only)
    camera_busy = (
        "camera mode is turned off on this server"
        if max_cameras == 0
        else f"the camera is in use: this server beautifies {max_cameras} camera "
        f"stream{'s' if max_cameras != 1 else ''} at once; try again later"
    )

    async def camera(websocket: WebSocket) -> None:
        await websocket.accept()
        if len(cameras) >= max_cameras:
            with _quiet_close():
                await websocket.close(1013, camera_busy)
            return
        stream = _CameraStream(websocket, work, prior, camera_factory)
        cameras.add(stream)
        try:
            await stream.run()
        finally:
            cameras.discard(stream)

    from shapemetric.web.meshes import mesh_routes

    meshes, mesh_jobs = mesh_routes(work, max_upload_bytes, idle_seconds, clock)
    app = Starlette(
        routes=[
            Route("/", page, methods=["GET"]),
            *meshes,
            Route("/api/sessions", create_session, methods=["POST"]),
            Route("/api/sessions/{session_id}/image", image, methods=["GET"]),
            Route("/api/sessions/{session_id}/original", original, methods=["GET"]),
            WebSocketRoute("/api/camera", camera),
            Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"),
        ],
        exception_handlers={HTTPException: _http_error, Exception: _server_error},
    )
    app.add_middleware(_SecurityHeaders)
    app.state.sessions = sessions
    app.state.work = work
    app.state.cameras = cameras
    app.state.meshes = mesh_jobs
    return app


def _websocket_support() -> bool:
    """Whether uvicorn can serve WebSockets here (websockets or wsproto installed)."""
    import importlib.util

    return any(importlib.util.find_spec(name) for name in ("websockets", "wsproto"))


def serve(
    prior: Any, host: str = "127.0.0.1", port: int = 8000, quiet: bool = False, **limits: Any
) -> None:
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
    **limits
        `create_app`'s ``max_upload_bytes``, ``max_pixels``, ``max_session_bytes``,
        ``idle_seconds``, ``workers`` and ``max_cameras``; checked before anything starts.
        Without a WebSocket library for uvicorn (websockets or wsproto) camera mode is turned
        off, with a line on stderr saying so.
    """
    import errno
    import socket

    try:
        import uvicorn
    except ImportError:
        raise ImportError(f"serving the web app needs uvicorn: {PIP_LINE}") from None

    if not 0 < int(port) < 65536:
        raise InvalidInputError(f"port {port}: a port lies in 1-65535")
    if limits.get("max_cameras", MAX_CAMERAS) > 0 and not _websocket_support():
        print(
            f"shapemetric: camera mode is off: it needs websockets ({PIP_LINE})",
            file=sys.stderr,
            flush=True,
        )
        limits = {**limits, "max_cameras": 0}
    app = create_app(prior, **limits)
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
    uvicorn.run(app, host=host, port=port, **options)


__all__ = ["MEDIA_TYPES", "STATIC_DIR", "create_app", "parse_weights", "serve"]
