"""The app's live camera mode: one connection's frames in, beautified frames out.

Each connection (``WebSocket /api/camera``, see the web API reference) has a beautifier of its
own (`CameraFactory`; a `shapemetric.face.video.VideoBeautifier` by default, its faces tracked
and smoothed from one frame to the next) and is worked on one frame at a time in the app's
`shapemetric.web.scheduler.Scheduler`, keeping only the newest frame that arrived meanwhile. A
bad message closes the connection with a code and a one-line reason (`CameraStream`).
"""

from __future__ import annotations

import asyncio
import io
import json
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from starlette.websockets import WebSocket, WebSocketDisconnect

from shapemetric.errors import InvalidInputError
from shapemetric.web.forms import MEDIA_TYPES, checked_weights, jpeg
from shapemetric.web.limits import CAMERA_IDLE_SECONDS, CAMERA_MAX_FRAME_BYTES, CAMERA_MAX_PIXELS
from shapemetric.web.scheduler import Scheduler

CameraFactory = Callable[[Any], Any]
"""``factory(prior) -> beautifier`` for one camera connection, with
``.process(pixels, t) -> result`` (``result.pixels`` (H, W, 3) uint8, ``result.faces``,
``result.reshaped``) and ``.set_weights(weights)``, as `shapemetric.face.video.VideoBeautifier`;
called in a worker thread at the connection's first frame."""

CAMERA_JPEG_QUALITY = 85
"""JPEG quality of the beautified camera frames sent back."""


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
        return checked_weights(message["weights"])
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


class CameraStream:
    """One camera connection: frames in, beautified frames out, the newest frame only.

    A task receives the messages as they come; `run` works on one frame at a time in the pool.
    Frames kept: the one being worked on (or about to be) and the newest that came after it; a
    frame that arrives when one is already waiting replaces it (`dropped` counts those).
    Weights apply from the next frame worked on.
    """

    def __init__(self, websocket: WebSocket, work: Scheduler, prior: Any, factory) -> None:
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
        return jpeg(result.pixels, CAMERA_JPEG_QUALITY), len(result.faces), bool(result.reshaped)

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
                with quiet_close():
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
def quiet_close() -> Iterator[None]:
    """Closing a connection the client may have closed meanwhile."""
    try:
        yield
    except (WebSocketDisconnect, RuntimeError, OSError):
        pass


__all__ = ["CAMERA_JPEG_QUALITY", "CameraFactory", "CameraStream", "quiet_close"]
