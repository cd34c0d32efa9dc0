"""The browser app of thesis chapter 5: upload a photo, beautify it, tune each part.

`create_app` builds the Starlette app: it checks the limits, makes the session store
(`shapemetric.web.sessions`), the scheduler of expensive work (`shapemetric.web.scheduler`)
and the state the handlers read (`shapemetric.web.routes`, the camera's in
`shapemetric.web.camera`), and lists the routes beside the mesh page's
(`shapemetric.web.meshes`); `serve` runs it with uvicorn. The routes, their JSON and how the app
behaves under load are specified in the web API reference (``docs/reference/api/web.md``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

from shapemetric.errors import InvalidInputError
from shapemetric.face import image_io
from shapemetric.web.limits import (
    IDLE_SECONDS,
    MAX_CAMERAS,
    MAX_PIXELS,
    MAX_SESSION_BYTES,
    MAX_UPLOAD_BYTES,
    WORKERS,
)

PIP_LINE = "pip install 'shapemetric[web]'"
"""The install line named when the web extra is missing."""

try:
    from starlette.applications import Starlette
    from starlette.exceptions import HTTPException
    from starlette.requests import Request
    from starlette.responses import JSONResponse
    from starlette.routing import Mount, Route, WebSocketRoute
    from starlette.staticfiles import StaticFiles
    from starlette.types import ASGIApp, Message, Receive, Scope, Send
except ImportError:
    raise ImportError(f"the web app needs Starlette and python-multipart: {PIP_LINE}") from None

from shapemetric.web import routes  # noqa: E402
from shapemetric.web.camera import CameraFactory  # noqa: E402
from shapemetric.web.forms import MEDIA_TYPES, STATIC_DIR, error, parse_weights  # noqa: E402
from shapemetric.web.routes import FaceState, SessionFactory  # noqa: E402
from shapemetric.web.scheduler import Scheduler  # noqa: E402
from shapemetric.web.sessions import SessionStore  # noqa: E402

SECURITY_HEADERS = {
    "content-security-policy": (
        "default-src 'self'; img-src 'self' blob: data:; object-src 'none'; base-uri 'none'; "
        "form-action 'none'; frame-ancestors 'none'"
    ),
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
}
"""Headers added to every response: same-origin scripts, styles and requests only."""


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
    return error(exc.status_code, str(exc.detail))


async def _server_error(request: Request, exc: Exception) -> JSONResponse:
    return error(500, f"internal error ({type(exc).__name__})")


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
        ``session_factory(photo, prior) -> session`` (see
        `shapemetric.web.routes.SessionFactory`); `shapemetric.face.session.FaceSession` by
        default.
    max_upload_bytes : int
        Largest request body accepted by ``POST /api/sessions``, in bytes (the photo plus a few
        hundred bytes of form framing); checked on Content-Length and while streaming (413).
    max_pixels : int
        Largest photo the app accepts, width x height (413 beyond), read from the image's
        header before decoding; at most `shapemetric.face.image_io.MAX_PIXELS`.
    max_session_bytes : int
        Memory for all sessions together, bytes, each counted at
        `shapemetric.web.limits.session_bytes`. An upload that does not fit is refused (503
        with ``Retry-After``); one that could never fit, 413.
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
        ``camera_factory(prior) -> beautifier`` (see `shapemetric.web.camera.CameraFactory`),
        one per connection; `shapemetric.face.video.VideoBeautifier` by default.
    clock : callable
        ``clock() -> seconds``, monotonic; the session expiry's time (tests inject a fake).

    Returns
    -------
    starlette.applications.Starlette
        With ``app.state.face`` what the handlers read (`shapemetric.web.routes.FaceState`),
        ``app.state.sessions`` the session store, ``app.state.work`` the pool and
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

    sessions = SessionStore(max_session_bytes, idle_seconds, clock)
    work = Scheduler(workers)
    state = FaceState(
        prior=prior,
        session_factory=session_factory,
        camera_factory=camera_factory,
        sessions=sessions,
        work=work,
        clock=clock,
        max_upload_bytes=max_upload_bytes,
        max_pixels=max_pixels,
        max_session_bytes=max_session_bytes,
        max_cameras=max_cameras,
    )

    from shapemetric.web.meshes import mesh_routes

    meshes, mesh_jobs = mesh_routes(work, max_upload_bytes, idle_seconds, clock)
    app = Starlette(
        routes=[
            Route("/", routes.page, methods=["GET"]),
            *meshes,
            Route("/api/sessions", routes.create_session, methods=["POST"]),
            Route("/api/sessions/{session_id}/image", routes.image, methods=["GET"]),
            Route("/api/sessions/{session_id}/original", routes.original, methods=["GET"]),
            WebSocketRoute("/api/camera", routes.camera),
            Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"),
        ],
        exception_handlers={HTTPException: _http_error, Exception: _server_error},
    )
    app.add_middleware(_SecurityHeaders)
    app.state.face = state
    app.state.sessions = sessions
    app.state.work = work
    app.state.cameras = state.cameras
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
