"""The app's sessions: each upload's session by an unguessable id, bounded by memory.

Uploads are kept in memory only, never written to disk. Each session is counted at
`shapemetric.web.limits.session_bytes` (its decoded photo plus a fixed overhead) and all of them
together at most at ``max_bytes``. A session expires after ``idle_seconds`` without a request,
and only then: a session in use is never dropped to make room. An upload that does not fit is
refused (`SessionsFull`) with the time until enough sessions could have expired.
"""

from __future__ import annotations

import math
import secrets
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from shapemetric.face.image_io import Photo
from shapemetric.web.forms import duration, megabytes
from shapemetric.web.scheduler import Ticket


class SessionsFull(Exception):
    """No room for another session: the message and the seconds until there may be."""

    def __init__(self, message: str, retry_after: int) -> None:
        super().__init__(message)
        self.retry_after = retry_after


@dataclass(eq=False)
class SessionEntry:
    """A session with the photo it was made from, its output format and its bookkeeping."""

    session: Any
    photo: Photo
    format: str
    nbytes: int
    last_used: float
    active: int = 0  # requests of this session being answered now
    waiting: Ticket | None = None  # its newest render waiting for a worker
    rendering: bool = False


class SessionStore:
    """Sessions by id, bounded by the bytes they hold; a session expires only when idle.

    ``clock() -> seconds`` (monotonic) is injectable for tests.
    """

    def __init__(self, max_bytes: int, idle_seconds: float, clock: Callable[[], float]) -> None:
        self.max_bytes = max_bytes
        self.idle_seconds = idle_seconds
        self._clock = clock
        self._entries: dict[str, SessionEntry] = {}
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
        """Count ``nbytes`` for an upload in progress; `SessionsFull` when they do not fit."""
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
        raise SessionsFull(
            f"the server is full: the photos it holds take {megabytes(used)} of its "
            f"{megabytes(self.max_bytes)}; try again in {duration(retry_after)}",
            retry_after,
        )

    def release(self, nbytes: int) -> None:
        """Give back what `reserve` counted for an upload that did not become a session."""
        with self._lock:
            self._reserved -= nbytes

    def add(self, entry: SessionEntry, reserved: int) -> str:
        """Store a session in place of the ``reserved`` bytes of its upload; its new id."""
        session_id = secrets.token_urlsafe(16)
        with self._lock:
            self._reserved -= reserved
            entry.last_used = self._clock()
            self._entries[session_id] = entry
        return session_id

    def get(self, session_id: str) -> SessionEntry | None:
        """The session with this id, None when unknown or expired (this is not a use)."""
        with self._lock:
            self._expire(self._clock())
            return self._entries.get(session_id)

    @contextmanager
    def use(self, session_id: str) -> Iterator[SessionEntry | None]:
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


__all__ = ["SessionEntry", "SessionStore", "SessionsFull"]
