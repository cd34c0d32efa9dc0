"""The web app's default limits, in a module of their own: the command line reads them
without importing the web stack."""

from __future__ import annotations

MAX_UPLOAD_BYTES = 20_000_000
"""Default largest upload (request body), bytes (20 MB)."""

MAX_PIXELS = 25_000_000
"""Default largest photo, width x height (25 megapixels); at most
`shapemetric.face.image_io.MAX_PIXELS`, the limit of every photo the library reads."""

MAX_SESSION_BYTES = 1_000_000_000
"""Default memory for all sessions together, bytes (1,000 MB: about eighty 3-megapixel
photos)."""

IDLE_SECONDS = 600.0
"""Default time without a request after which a session expires, seconds (10 minutes)."""

WORKERS = 2
"""Default number of jobs of expensive work at once (one per core of a 2-core machine; face
detection holds a global lock, so building sessions cannot use more than one anyway)."""

MAX_CAMERAS = 1
"""Default number of camera connections at once. A camera stream takes about one core at
15-30 frames a second (640 x 480); at most ``workers - 1`` camera frames are worked on at once,
so one worker is always left for the photos being edited and uploaded."""

CAMERA_MAX_PIXELS = 1280 * 720
"""Largest camera frame, width x height (1280 x 720); the page sends 640 x 480."""

CAMERA_MAX_FRAME_BYTES = 2_000_000
"""Largest camera frame message (an encoded JPEG, PNG or WebP image), bytes."""

CAMERA_IDLE_SECONDS = 30.0
"""A camera connection that sends no frame for this long is closed, seconds."""

SESSION_OVERHEAD_BYTES = 1_000_000
"""Memory counted for a session besides its decoded photo, bytes. A `FaceSession` keeps the
photo's pixels and, measured with tracemalloc, about 0.08 MB per face (landmarks, metrics,
PCA coefficients); 1 MB covers a dozen faces."""


def preview_bytes(width: int, height: int, side: int | None = None) -> int:
    """The memory of a session's reduced copy for previews, bytes.

    Parameters
    ----------
    width, height : int
        The photo's size, pixels.
    side : int, optional
        The preview's longer side, pixels; by default the one a moving slider asks for,
        `shapemetric.face.session.PREVIEW_SIDE` (imported here, not at the top: the command
        line reads this module's limits without loading the face package).

    Returns
    -------
    int
        ``3 * w * h`` of the copy reduced to a longer side of ``side`` (at most
        ``3 * side * side``); 0 for a photo no larger than that (its preview is a render).
    """
    if side is None:
        from shapemetric.face.session import PREVIEW_SIDE as side
    width, height = int(width), int(height)
    longer = max(width, height)
    if longer <= side:
        return 0
    scale = side / longer
    return 3 * max(1, round(width * scale)) * max(1, round(height * scale))


def session_bytes(width: int, height: int) -> int:
    """The memory counted for the session of a photo, bytes.

    Parameters
    ----------
    width, height : int
        The photo's size, pixels.

    Returns
    -------
    int
        ``3 * width * height`` (the decoded RGB photo, which the session keeps), plus its
        reduced copy for previews (`preview_bytes`, up to 1024 x 1024 x 3 bytes, kept once a
        slider has moved), plus `SESSION_OVERHEAD_BYTES`. Not included: the working memory of
        a job while it runs (about 24 bytes a pixel to build or render a session, freed when
        it ends), which the number of workers bounds.
    """
    return 3 * int(width) * int(height) + preview_bytes(width, height) + SESSION_OVERHEAD_BYTES


__all__ = [
    "CAMERA_IDLE_SECONDS",
    "CAMERA_MAX_FRAME_BYTES",
    "CAMERA_MAX_PIXELS",
    "IDLE_SECONDS",
    "MAX_CAMERAS",
    "MAX_PIXELS",
    "MAX_SESSION_BYTES",
    "MAX_UPLOAD_BYTES",
    "SESSION_OVERHEAD_BYTES",
    "WORKERS",
    "preview_bytes",
    "session_bytes",
]
