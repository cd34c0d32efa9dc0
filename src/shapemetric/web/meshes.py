"""The app's mesh page: upload a mesh, pick a saliency method, see the map, download it.

Routes (registered by `shapemetric.web.app.create_app`)
------------------------------------------------------
``GET /meshes``
    The page (``static/meshes.html``).
``GET /api/meshes/methods``
    ``{"methods": [{"name", "description"}], "default"}``: the saliency methods this server
    offers (``learned`` only where torch is installed).
``POST /api/meshes``
    Multipart form with a ``mesh`` file (PLY, OFF, OBJ, STL, GLB, glTF or a (V, 3) ``.npy``,
    as ``shapemetric saliency`` reads) and a ``method`` field (the default method when
    omitted). The mesh is read and checked before the answer: 202 with ``{"id", "status",
    "method", "name", "vertices", "faces"}`` and the map is computed in the background; 400
    for a malformed form or an unknown method, 413 over the upload limit, 415 for a file
    that is not a mesh the library reads (the command line's message, named by the upload's
    file name), 503 with a ``Retry-After`` when `MAX_JOBS` maps are kept already.
``GET /api/meshes/{id}``
    ``{"id", "status", "method", "name", "vertices", "faces", "seconds"}``: ``status`` is
    ``queued`` (waiting for a worker), ``running`` (with ``progress``, ``{"stage",
    "fraction"}``, once the method's first stage that counts its work has begun: the
    descriptors of ``ours``, the draws of ``learned``), ``done`` (with ``details``, the command
    line's JSON summary of the map) or ``error`` (with ``error``, one line); ``seconds`` the
    time since the upload.
``GET /api/meshes/{id}/viewer``
    The map in the 3D viewer of ``shapemetric view`` (one self-contained page, three.js
    inlined, nothing fetched); 409 until the map is done, 422 for a point cloud (the viewer
    shows triangle meshes).
``GET /api/meshes/{id}/saliency.ply``, ``.../values.npy``, ``.../values.csv``
    The coloured PLY (as ``shapemetric saliency -o`` writes it) and the values (float32, one
    per input vertex in input order, as ``--values`` writes them; the CSV one value a line);
    409 until the map is done.

Errors are JSON ``{"error": "<one line>"}``; an unknown or expired id is 404. Uploads are kept
in memory, written to a private temporary file only while the library reads them. A map is
forgotten ``idle_seconds`` after its last request (never while it is being computed); at most
`MAX_JOBS` are kept. The maps are computed in the app's pool of workers as uploads are (after
the face renders), with the saliency method's own number of threads.
"""

from __future__ import annotations

import asyncio
import importlib.util
import io
import math
import re
import secrets
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.formats import SHAPE_SUFFIXES
from shapemetric.web.forms import STATIC_DIR, duration, error, read_upload

from starlette.requests import Request  # isort: skip  (app.py says how to install it)
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Route

MAX_JOBS = 16
"""Maps kept at once (queued, running or done); one more upload is asked to come back (503)."""


VIEWER_CSP = (
    "default-src 'none'; script-src 'unsafe-inline' data:; style-src 'unsafe-inline'; "
    "img-src data:; frame-ancestors 'self'; base-uri 'none'; form-action 'none'"
)
"""The viewer page's policy: its own inline scripts and styles (three.js as data: modules),
nothing fetched, shown in a frame of this app only."""

STATUSES = ("queued", "running", "done", "error")


def offered_methods() -> dict[str, str]:
    """The saliency methods the app offers, name -> description: all of
    `shapemetric.saliency.parameters.METHODS`, ``learned`` only where torch is installed."""
    from shapemetric.saliency.parameters import METHODS

    torch = importlib.util.find_spec("torch") is not None
    return {name: text for name, text in METHODS.items() if name != "learned" or torch}


def default_method() -> str:
    """The method of the command line's ``--method`` default (``saliency_map``'s)."""
    import inspect

    from shapemetric.saliency.methods import saliency_map

    return inspect.signature(saliency_map).parameters["method"].default


@dataclass(eq=False)
class MeshJob:
    """One upload and its map: the shape, then its values and outputs."""

    name: str
    method: str
    shape: Any
    created: float
    last_used: float
    status: str = "queued"
    error: str | None = None
    details: dict = field(default_factory=dict)
    values: np.ndarray | None = None  # float32, one per input vertex
    ply: bytes | None = None
    progress: tuple[str, float | None] | None = None  # the last stage that counted its work,
    # and its share done (None once it ended): one tuple, so that a poll never reads a stage
    # with another's share

    def report(self, stage: str, fraction: float | None) -> None:
        """A progress listener (``shapemetric.progress.reporting``)."""
        self.progress = (stage, fraction)

    def summary(self, job_id: str, now: float) -> dict:
        body = {
            "id": job_id,
            "status": self.status,
            "method": self.method,
            "name": self.name,
            "vertices": len(self.shape.vertices),
            "faces": len(self.shape.faces),
            "seconds": round(now - self.created, 2),
        }
        progress = self.progress
        if self.status == "running" and progress is not None:
            stage, fraction = progress
            body["progress"] = {
                "stage": stage,
                "fraction": None if fraction is None else round(fraction, 3),
            }
        if self.status == "done":
            body["details"] = self.details
        if self.error is not None:
            body["error"] = self.error
        return body


class _Jobs:
    """Jobs by id, at most ``max_jobs``; a finished job expires ``idle_seconds`` after its last
    request."""

    def __init__(self, max_jobs: int, idle_seconds: float, clock: Callable[[], float]) -> None:
        self.max_jobs = max_jobs
        self.idle_seconds = idle_seconds
        self.clock = clock
        self._jobs: dict[str, MeshJob] = {}
        self._lock = threading.Lock()

    def _expire(self, now: float) -> None:
        for job_id, job in list(self._jobs.items()):
            if job.status in ("done", "error") and now - job.last_used > self.idle_seconds:
                del self._jobs[job_id]

    def room(self) -> int | None:
        """None when there is room for one more job, else the seconds until there may be."""
        with self._lock:
            now = self.clock()
            self._expire(now)
            if len(self._jobs) < self.max_jobs:
                return None
            ends = [
                j.last_used + self.idle_seconds - now
                for j in self._jobs.values()
                if j.status in ("done", "error")
            ]
            wait = min(ends) if ends else self.idle_seconds
            return math.floor(max(wait, 0.0)) + 1

    def add(self, job: MeshJob) -> str | None:
        """Store a job; its new id, or None when full."""
        with self._lock:
            self._expire(self.clock())
            if len(self._jobs) >= self.max_jobs:
                return None
            job_id = secrets.token_urlsafe(16)
            self._jobs[job_id] = job
            return job_id

    def get(self, job_id: str) -> MeshJob | None:
        """The job with this id (a use: its expiry starts again), None when unknown."""
        with self._lock:
            now = self.clock()
            self._expire(now)
            job = self._jobs.get(job_id)
            if job is not None:
                job.last_used = now
            return job

    def __len__(self) -> int:
        with self._lock:
            self._expire(self.clock())
            return len(self._jobs)


def _display_name(filename: str) -> str:
    """The upload's file name as its messages say it: its last part, plain characters only."""
    name = re.sub(r"[^\w.\- ]", "_", Path(filename.replace("\\", "/")).name)[:100]
    return name or "upload"


def read_mesh(data: bytes, name: str):
    """`shapemetric.mesh.load_shape` of uploaded bytes; its errors name the upload, not the
    temporary file."""
    from shapemetric.mesh import load_shape

    suffix = Path(name).suffix.lower()
    if suffix not in SHAPE_SUFFIXES:
        kinds = ", ".join(s[1:].upper() for s in SHAPE_SUFFIXES)
        raise InvalidInputError(f"{name}: not a mesh file; give one of {kinds}")
    with tempfile.TemporaryDirectory(prefix="shapemetric-mesh-") as folder:
        path = Path(folder) / f"upload{suffix}"
        path.write_bytes(data)
        try:
            return load_shape(path)
        except InvalidInputError as exc:
            raise InvalidInputError(str(exc).replace(str(path), name)) from None


def coloured_ply(shape, values: np.ndarray) -> bytes:
    """The PLY ``shapemetric saliency -o`` writes (`shapemetric.viz.ply.write_saliency_ply`,
    default colour scale), as bytes."""
    from shapemetric.viz.ply import write_saliency_ply

    with tempfile.TemporaryDirectory(prefix="shapemetric-ply-") as folder:
        path = Path(folder) / "saliency.ply"
        write_saliency_ply(path, shape.vertices, shape.faces, values)
        return path.read_bytes()


def values_npy(values: np.ndarray) -> bytes:
    """The values as ``--values`` writes them: a float32 .npy."""
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(values, dtype=np.float32))
    return buffer.getvalue()


def values_csv(values: np.ndarray) -> bytes:
    """The values, one a line, as float32 written exactly (``repr`` of each)."""
    return "".join(f"{float(v)!r}\n" for v in np.asarray(values, dtype=np.float32)).encode()


class _LearnedModel:
    """The bundled learned model, loaded once, at the first job that asks for it."""

    def __init__(self) -> None:
        self._model = None
        self._lock = threading.Lock()

    def __call__(self):
        with self._lock:
            if self._model is None:
                from shapemetric import models
                from shapemetric.learned import load_model

                self._model = load_model(models.resolve(None, "learned", "the learned model"))
            return self._model


def compute(job: MeshJob, learned: _LearnedModel) -> None:
    """Compute a job's map and outputs (in a worker thread); its status says how it went."""
    from shapemetric.progress import reporting
    from shapemetric.saliency.methods import saliency_map

    job.status = "running"
    try:
        model = learned() if job.method == "learned" else None
        with reporting(job.report):
            result = saliency_map(job.shape, job.method, model=model)
        job.ply = coloured_ply(job.shape, result.values)
        job.values = np.asarray(result.values, dtype=np.float32)
        job.details = {"method": job.method, **result.details}
    except (InvalidInputError, ImportError, MemoryError) as exc:
        job.error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        job.status = "error"
        return
    except Exception as exc:
        job.error = f"internal error ({type(exc).__name__})"
        job.status = "error"
        return
    job.status = "done"


def mesh_routes(
    work: Any,
    max_upload_bytes: int,
    idle_seconds: float,
    clock: Callable[[], float],
    max_jobs: int = MAX_JOBS,
) -> tuple[list[Route], _Jobs]:
    """The mesh page's routes (module notes), running their work in the app's pool ``work``
    (`shapemetric.web.scheduler.Scheduler`); and the store of their jobs."""
    jobs = _Jobs(max_jobs, idle_seconds, clock)
    learned = _LearnedModel()
    methods = offered_methods()
    default = default_method()
    running: set[asyncio.Task] = set()  # background jobs, kept from the garbage collector
    expired = (
        f"unknown or expired mesh (a map is forgotten {duration(idle_seconds)} after its last "
        "use); upload the mesh again"
    )

    async def page(request: Request) -> Response:
        return FileResponse(STATIC_DIR / "meshes.html", headers={"cache-control": "no-cache"})

    async def list_methods(request: Request) -> Response:
        return JSONResponse(
            {
                "methods": [{"name": n, "description": d} for n, d in methods.items()],
                "default": default,
            }
        )

    async def create(request: Request) -> Response:
        upload = await read_upload(request, max_upload_bytes, "mesh", "the mesh")
        if isinstance(upload, Response):
            return upload
        method = upload.fields.get("method") or default
        if method not in methods:
            return error(400, f"unknown method {method!r}; choose from {', '.join(methods)}")
        wait = jobs.room()
        if wait is not None:
            return _busy(wait)
        name = _display_name(upload.filename)
        try:
            shape, _, _ = await work.upload(read_mesh, upload.data, name)
        except InvalidInputError as exc:
            return error(415, str(exc))
        now = clock()
        job = MeshJob(name=name, method=method, shape=shape, created=now, last_used=now)
        job_id = jobs.add(job)
        if job_id is None:
            return _busy(jobs.room() or 1)
        task = asyncio.create_task(_run(job))
        running.add(task)
        task.add_done_callback(running.discard)
        return JSONResponse(job.summary(job_id, now), status_code=202)

    async def _run(job: MeshJob) -> None:
        try:
            await work.upload(compute, job, learned)
        except BaseException as exc:  # never raised by compute; the pool itself failed
            job.error = f"internal error ({type(exc).__name__})"
            job.status = "error"
            if isinstance(exc, asyncio.CancelledError):
                raise

    def _busy(wait: int) -> Response:
        return JSONResponse(
            {
                "error": f"the server is busy: it keeps {max_jobs} meshes at once; "
                f"try again in {duration(wait)}"
            },
            status_code=503,
            headers={"retry-after": str(wait)},
        )

    def _job(request: Request) -> tuple[str, MeshJob | None]:
        job_id = request.path_params["job_id"]
        return job_id, jobs.get(job_id)

    async def status(request: Request) -> Response:
        job_id, job = _job(request)
        if job is None:
            return error(404, expired)
        return JSONResponse(job.summary(job_id, clock()), headers={"cache-control": "no-store"})

    def _done(job: MeshJob | None) -> Response | None:
        if job is None:
            return error(404, expired)
        if job.status == "error":
            return error(409, f"the map failed: {job.error}")
        if job.status != "done":
            return error(409, f"the map is not ready yet ({job.status})")
        return None

    async def viewer(request: Request) -> Response:
        _, job = _job(request)
        refused = _done(job)
        if refused is not None:
            return refused

        def page_html() -> str:
            from shapemetric.viz.viewer import MeshView, viewer_html

            view = MeshView(job.name, job.shape.vertices, job.shape.faces, values=job.values)
            return viewer_html([view], title=f"{job.name}: {job.method}", value_label="saliency")

        if len(job.shape.faces) == 0:
            return error(422, f"{job.name}: the viewer needs a triangle mesh (a point cloud)")
        try:
            html, _, _ = await work.first(page_html)
        except InvalidInputError as exc:
            return error(422, str(exc))
        return Response(
            html,
            media_type="text/html; charset=utf-8",
            headers={"content-security-policy": VIEWER_CSP, "cache-control": "no-store"},
        )

    def download(kind: str):
        async def answer(request: Request) -> Response:
            _, job = _job(request)
            refused = _done(job)
            if refused is not None:
                return refused
            stem = Path(job.name).stem or "mesh"
            if kind == "ply":
                data, media = job.ply, "application/octet-stream"
            elif kind == "npy":
                data, media = values_npy(job.values), "application/octet-stream"
            else:
                data, media = values_csv(job.values), "text/csv"
            filename = f"{stem}-saliency.{kind}"
            return Response(
                data,
                media_type=media,
                headers={
                    "content-disposition": f'attachment; filename="{filename}"',
                    "cache-control": "no-store",
                },
            )

        return answer

    routes = [
        Route("/meshes", page, methods=["GET"]),
        Route("/api/meshes/methods", list_methods, methods=["GET"]),
        Route("/api/meshes", create, methods=["POST"]),
        Route("/api/meshes/{job_id}", status, methods=["GET"]),
        Route("/api/meshes/{job_id}/viewer", viewer, methods=["GET"]),
        Route("/api/meshes/{job_id}/saliency.ply", download("ply"), methods=["GET"]),
        Route("/api/meshes/{job_id}/values.npy", download("npy"), methods=["GET"]),
        Route("/api/meshes/{job_id}/values.csv", download("csv"), methods=["GET"]),
    ]
    return routes, jobs


__all__ = ["MAX_JOBS", "mesh_routes", "offered_methods", "read_mesh"]
