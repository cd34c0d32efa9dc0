"""The app's scheduler of expensive work: a bounded pool of threads, renders first.

Building a session (decoding an upload, finding its faces, the mean-shift), rendering and
encoding, camera frames and the mesh page's maps (run as uploads are) share ``workers`` jobs at
once. Renders of existing sessions (and encoding their originals) go ahead; then camera frames,
then uploads, each of those two kinds at most ``max(1, workers - 1)`` at once, so that with two
workers or more one is always left for the photos being edited. A session renders one request
at a time, and of those waiting behind it only the newest is kept (the others are answered
`SKIPPED`). Each job's seconds queued and seconds run are returned with its result.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Protocol


@dataclass(eq=False)
class Ticket:
    """One job's place in the queue; `future` is resolved on its event loop: True to run,
    False when a newer render of the same session superseded it."""

    future: asyncio.Future
    loop: asyncio.AbstractEventLoop
    upload: bool = False
    camera: bool = False
    queued_at: float = field(default_factory=time.perf_counter)
    granted: bool = False
    dropped: bool = False


class RenderQueue(Protocol):
    """What the scheduler keeps on a session (`shapemetric.web.sessions.SessionEntry`): its
    newest render waiting for a worker, and whether one of its renders is running."""

    waiting: Ticket | None
    rendering: bool


SKIPPED = object()
"""What `Scheduler.render` gives for a render superseded while it waited."""


def _resolve(future: asyncio.Future, value: bool) -> None:
    if not future.done():
        future.set_result(value)


class Scheduler:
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
        self._first: deque[RenderQueue | Ticket] = deque()
        self._cameras: deque[Ticket] = deque()
        self._uploads: deque[Ticket] = deque()
        self._queued: set[Ticket] = set()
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

    def _ticket(self, upload: bool = False, camera: bool = False) -> Ticket:
        loop = asyncio.get_running_loop()
        ticket = Ticket(future=loop.create_future(), loop=loop, upload=upload, camera=camera)
        self._queued.add(ticket)
        return ticket

    def _grant(self, ticket: Ticket, value: bool) -> None:
        ticket.loop.call_soon_threadsafe(_resolve, ticket.future, value)

    def _dispatch(self) -> None:
        """Start what may start (holding the lock)."""
        while self._running < self.workers:
            ticket = None
            while self._first and ticket is None:
                item = self._first.popleft()
                if isinstance(item, Ticket):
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

    def _finish(self, ticket: Ticket, entry: RenderQueue | None) -> None:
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

    async def _run(self, ticket: Ticket, entry: RenderQueue | None, fn, *args):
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

    def _ended(self, job: asyncio.Future, ticket: Ticket, entry: RenderQueue | None) -> None:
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

    async def render(self, entry: RenderQueue, fn, *args) -> tuple[Any, float, float]:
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


__all__ = ["SKIPPED", "RenderQueue", "Scheduler", "Ticket"]
