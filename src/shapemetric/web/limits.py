"""The web app's default limits, in a module of their own: the command line reads them
without importing the web stack."""

from __future__ import annotations

MAX_UPLOAD_BYTES = 20_000_000
"""Default largest upload (request body), bytes (20 MB)."""

MAX_PIXELS = 25_000_000
"""Default largest photo, width x height (25 megapixels); at most
`shapemetric.face.image_io.MAX_PIXELS`, the limit of every photo the library reads."""

MAX_SESSION_BYTES = 1_000_000_000
"""Default memory for all sessions together, bytes (1,000 MB: about a hundred 3-megapixel
photos)."""

IDLE_SECONDS = 600.0
"""Default time without a request after which a session expires, seconds (10 minutes)."""

WORKERS = 2
"""Default number of jobs of expensive work at once (one per core of a 2-core machine; face
detection holds a global lock, so building sessions cannot use more than one anyway)."""

SESSION_OVERHEAD_BYTES = 1_000_000
"""Memory counted for a session besides its decoded photo, bytes. A `FaceSession` keeps the
photo's pixels and, measured with tracemalloc, about 0.08 MB per face (landmarks, metrics,
PCA coefficients); 1 MB covers a dozen faces."""


def session_bytes(width: int, height: int) -> int:
    """The memory counted for the session of a photo, bytes.

    Parameters
    ----------
    width, height : int
        The photo's size, pixels.

    Returns
    -------
    int
        ``3 * width * height`` (the decoded RGB photo, which the session keeps) plus
        `SESSION_OVERHEAD_BYTES`. Not included: the working memory of a job while it runs
        (about 24 bytes a pixel to build or render a session, freed when it ends), which the
        number of workers bounds.
    """
    return 3 * int(width) * int(height) + SESSION_OVERHEAD_BYTES


__all__ = [
    "IDLE_SECONDS",
    "MAX_PIXELS",
    "MAX_SESSION_BYTES",
    "MAX_UPLOAD_BYTES",
    "SESSION_OVERHEAD_BYTES",
    "WORKERS",
    "session_bytes",
]
