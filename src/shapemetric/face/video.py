"""Video beautification: every frame's faces tracked, smoothed and reshaped (thesis ch. 5).

A frame costs a landmark prediction per face and one warp, not a detection and a mean-shift:

- faces are followed by a `shapemetric.face.tracking.FaceTracker` (detection now and then, the
  68-point predictor in between) and their landmarks smoothed by a One Euro filter;
- each face's target is computed once, when its first track starts: the mean-shift's change
  of metric ``dM = M* - M = sum_c (lambda*_c - lambda_c) Gamma_c`` of its first frame
  (`shapemetric.face.session.target_metric`). Frame t is given ``M*_t = M_t + dM``, with M_t
  the projection metric of its smoothed landmarks, so the beautified shape does not jump when
  the mean-shift would pick another mode from one frame to the next;
- a face that comes back keeps its target: when a track ends (the face left the frame, was
  covered, or the tracker lost it), its dM is remembered for `REMEMBER_SECONDS`; a new track
  whose shape (the prior's coefficients after the fixed ones, of its first frame) is within
  `SAME_FACE` of a remembered face's takes that face's dM instead of a new mean-shift (the
  nearest, when several are); within `HANDOVER_SAME_FACE` where it starts on the face's last
  box within `HANDOVER_SECONDS` (a track lost and found again as the face moves; such a face
  comes first). Back within `HANDOVER_SECONDS`, it continues with the change as it was last
  used (scaled back, where the render had backed off); later, with the whole of it. (Shape
  transfer needs none of this: every face's target is the source's shape.)
- the frame is rendered by `shapemetric.face.session.render_faces`, as a photo is.

What a viewer sees move is the edit (targets minus landmarks): the warp takes the pixels at
the smoothed landmarks to the targets, so a feature is seen where it is plus the edit, and
the predictor's error only shifts where the warp is anchored. The edit is ``(W o dM) P_t``,
linear in the landmarks with a fixed dM, so it follows the face through a camera's pan, zoom
and turn exactly and carries only a small part of the landmarks' noise
(``benchmarks/video_jitter.py`` measures it on moving clips with a known truth).

A frame without a tracked face is passed through unchanged (the same pixels; re-encoded).
`beautify_video` reads any video FFmpeg reads (PyAV, ``pip install 'shapemetric[face]'``) and
writes one of `VIDEO_SUFFIXES`, same size, frame rate, frame times and display rotation, with
its audio streams copied (or re-encoded where the output container cannot hold their codec).
`beautify_animation` does the same for the frames of an animated GIF.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import PIP_LINE, Animation, validate_pixels
from shapemetric.face.landmarks import DlibDetector
from shapemetric.face.metric import projection_metric, validate_landmarks
from shapemetric.face.parts import N_LANDMARKS, part_weights
from shapemetric.face.prior import FacePrior
from shapemetric.face.session import render_faces, target_metric
from shapemetric.face.tracking import FaceTracker, TrackedFace, iou
from shapemetric.files import atomic_path
from shapemetric.progress import progress_bar

VIDEO_SUFFIXES = {
    ".mp4": ("mp4", "libx264", "aac"),
    ".m4v": ("mp4", "libx264", "aac"),
    ".mov": ("mov", "libx264", "aac"),
    ".mkv": ("matroska", "libx264", "aac"),
    ".webm": ("webm", "libvpx-vp9", "libopus"),
    ".avi": ("avi", "mpeg4", "libmp3lame"),
}
"""Output suffix -> (FFmpeg container, video encoder, audio encoder for audio that cannot be
copied)."""

_VIDEO_OPTIONS = {
    "libx264": {"crf": "18", "preset": "veryfast"},
    "libvpx-vp9": {"crf": "30", "b": "0", "deadline": "realtime", "cpu-used": "8"},
    "mpeg4": {},
}
"""Encoder settings: near-transparent quality at a speed that keeps up with the warp."""

REMEMBER_SECONDS = 10.0
"""How long a face that is no longer tracked keeps its target for a face that comes back."""

SAME_FACE = 0.08
"""Largest distance (Euclidean, between the prior's coefficients after ``n_fixed``) from a new
track's face to a remembered one for it to be taken as that face come back. With the bundled
prior, a face seen through a moving camera (benchmarks/video_jitter.py) stays within about
0.025 of itself when its landmarks are found well, within about 0.085 when they are not (a
face in sunglasses); of the pairs of 300-W faces, 0.06 % are within 0.08, 0.6 % within 0.1."""

HANDOVER_SECONDS = 0.5
"""A face back within this time (a track lost and found again as it moves) continues with its
change as last used; later, with the whole of its target (see the module docstring)."""

HANDOVER_SAME_FACE = 0.12
"""`SAME_FACE` for a new track within `HANDOVER_SECONDS` of a face's last frame, overlapping
its last box (intersection over union >= 0.3): a face found again as it leaves the frame, its
landmarks bent by the edge, is about 0.07 from itself."""

VIDEO_DETECT_SIDE = 640
"""Longer side (pixels) of the copy a video frame's faces are searched on when the quick pass
(`shapemetric.face.landmarks.QUICK_SIDE`) finds none (with one upsampling: faces of about
40 px at that size, 120 px in a 1920 px frame), so that a search costs the same at any
resolution. (A quick pass at 640 px was tried: it scores a false face on the astronaut's
suit high enough to be tracked.)"""


def _av():
    try:
        import av
    except ImportError:
        raise ImportError(f"reading and writing video needs PyAV: {PIP_LINE}") from None
    return av


@dataclass(frozen=True, eq=False)
class FrameResult:
    """One processed frame.

    Attributes
    ----------
    pixels : (H, W, 3) uint8
        The output frame: the input itself (the same array) when no face was reshaped.
    faces : tuple of TrackedFace
        The faces tracked in the frame, with their smoothed landmarks.
    landmarks_after : tuple of (68, 2) float64
        Where each face's landmarks were moved to, pixels; empty when the frame is unchanged.
    reshaped : bool
        Whether the frame's faces were reshaped and warped.
    face_ids : tuple of int
        For each of `faces`, the face it is: the same number for a track's frames, and for a
        face that came back and kept its target (a new track, the same face); a new number,
        counting from 0, for a face with a new target.
    """

    pixels: np.ndarray
    faces: tuple[TrackedFace, ...]
    landmarks_after: tuple[np.ndarray, ...]
    reshaped: bool
    face_ids: tuple[int, ...] = ()


@dataclass(eq=False)
class _Face:
    """A face of a video, tracked now or remembered: its target and where it was last seen."""

    target: np.ndarray  # dM = M* - M at the frame it was computed, (68, 68)
    change: np.ndarray  # dM as used: scaled where the render backed off
    shape: np.ndarray  # the prior's coefficients after n_fixed at that frame
    seen: float  # the time it was last tracked, seconds
    box: np.ndarray  # its box then, pixels


class VideoBeautifier:
    """Beautifies the frames of one video, one after another (see the module docstring).

    Parameters
    ----------
    prior : FacePrior
        A prior for 68 landmarks.
    weights : mapping of part or alias name to a weight in [0, 1], optional
        As `shapemetric.face.parts.part_weights` (all parts 1 when omitted).
    kind : {"rigid", "similarity"}
        The warp (`shapemetric.face.session.render_faces`).
    grid : int
        Node spacing of the warp's grid, pixels.
    source_landmarks : (68, 2) or (k, 68, 2) array_like, optional
        Shape transfer instead of mean-shift: each track's target takes this face's (or these
        faces' mean) coefficients (thesis Figs. 5.7, 5.8), as `FaceSession` does.
    tracker : FaceTracker, optional
        A `FaceTracker` with a `DlibDetector` searching at `VIDEO_DETECT_SIDE` when omitted.

    Notes
    -----
    Frames must come in order, one video (or camera stream) per instance; not for several
    threads at once. `set_weights` changes the part weights between two frames (the app's
    live camera sliders).
    """

    def __init__(
        self,
        prior: FacePrior,
        weights: Mapping[str, float] | None = None,
        *,
        kind: str = "rigid",
        grid: int = 16,
        source_landmarks: np.ndarray | None = None,
        tracker: FaceTracker | None = None,
    ) -> None:
        if prior.n_landmarks != N_LANDMARKS:
            raise InvalidInputError(
                f"the face prior is for {prior.n_landmarks} landmarks, not {N_LANDMARKS}"
            )
        part_weights(weights)  # checks names and values now, not at the first face
        self.prior = prior
        self.weights = dict(weights or {})
        self.kind, self.grid = kind, grid
        self._source_tail = None
        if source_landmarks is not None:
            stack = np.asarray(source_landmarks, dtype=np.float64)
            stack = stack[None] if stack.ndim == 2 else stack
            tails = [
                prior.project(projection_metric(validate_landmarks(s, N_LANDMARKS)))[
                    prior.n_fixed :
                ]
                for s in stack
            ]
            self._source_tail = np.mean(tails, axis=0)
        if tracker is None:
            tracker = FaceTracker(DlibDetector(detect_side=VIDEO_DETECT_SIDE))
        self.tracker = tracker
        self._faces: dict[int, _Face] = {}  # the faces tracked now or remembered, by face id
        self._face_of: dict[int, int] = {}  # track id -> face id, for the tracks alive
        self._next_face = 0
        self.counts = {
            "frames": 0,
            "with_faces": 0,
            "without_faces": 0,
            "not_reshaped": 0,
            "returned": 0,
        }
        """Frames processed, frames with a face reshaped, frames without a tracked face,
        frames with a face whose reshaping was refused (passed through unchanged), and new
        tracks taken as a remembered face come back (their target kept)."""
        self.timings = {"track": 0.0, "target": 0.0, "render": 0.0}
        """Seconds spent so far tracking, computing targets and rendering."""

    def _face(self, face: TrackedFace, t: float) -> _Face:
        """The face a track shows: the one it showed at its first frame; for a new track, a
        remembered face come back (see the module docstring), else a new face with a new
        target (dM, (68, 68), from this frame's landmarks)."""
        known = self._face_of.get(face.track_id)
        if known is None:
            known = self._returned(face, t)
        if known is None:
            result, _, _ = target_metric(face.landmarks, self.prior, self._source_tail)
            change = result.metric_star - result.metric
            known, self._next_face = self._next_face, self._next_face + 1
            shape = result.coefficients[self.prior.n_fixed :].copy()
            self._faces[known] = _Face(change, change, shape, t, face.box)
        self._face_of[face.track_id] = known
        record = self._faces[known]
        record.seen, record.box = t, face.box
        return record

    def _returned(self, face: TrackedFace, t: float) -> int | None:
        """The id of the remembered face (not tracked now) that a new track shows, if any."""
        if self._source_tail is not None:
            return None  # shape transfer: a new target is the source's shape anyway
        shown = set(self._face_of.values())
        shape = self.prior.project(projection_metric(face.landmarks))[self.prior.n_fixed :]
        matches = []
        for key, record in self._faces.items():
            if key in shown:
                continue
            distance = float(np.linalg.norm(shape - record.shape))
            handover = t - record.seen <= HANDOVER_SECONDS and iou(face.box, record.box) >= 0.3
            if distance <= (HANDOVER_SAME_FACE if handover else SAME_FACE):
                matches.append((not handover, distance, key))
        if not matches:
            return None
        key = min(matches)[2]  # a face just lost here first: the edit carries on unbroken
        record = self._faces[key]
        if t - record.seen > HANDOVER_SECONDS:
            record.change = record.target
        self.counts["returned"] += 1
        return key

    def _forget(self, faces: tuple[TrackedFace, ...], t: float) -> None:
        """Ended tracks let go of their faces; faces unseen for `REMEMBER_SECONDS`, forgotten."""
        alive = {f.track_id for f in faces}
        self._face_of = {k: v for k, v in self._face_of.items() if k in alive}
        shown = set(self._face_of.values())
        self._faces = {
            k: r for k, r in self._faces.items() if k in shown or t - r.seen <= REMEMBER_SECONDS
        }

    def set_weights(self, weights: Mapping[str, float] | None) -> None:
        """Use other part weights from the next frame on.

        Each track keeps its target (no new mean-shift); a track whose moves were scaled back
        for the old weights (a render that would have squeezed or folded the frame) gets its
        full move again, and the next render scales it back if the new weights need it.

        Parameters
        ----------
        weights : mapping of part or alias name to a weight in [0, 1], or None
            As `shapemetric.face.parts.part_weights` (all parts 1 when None).

        Raises
        ------
        InvalidInputError
            An unknown part or a weight outside [0, 1]; the weights in use are kept.
        """
        part_weights(weights)
        weights = dict(weights or {})
        if weights != self.weights:
            self.weights = weights
            for record in self._faces.values():
                record.change = record.target

    def process(self, pixels: np.ndarray, t: float) -> FrameResult:
        """Beautify the next frame.

        Parameters
        ----------
        pixels : (H, W, 3) uint8, RGB
            The frame; not modified.
        t : float
            Its time, seconds (increasing from frame to frame).

        Returns
        -------
        FrameResult
        """
        pixels = validate_pixels(pixels)
        self.counts["frames"] += 1
        t0 = time.perf_counter()
        faces = tuple(self.tracker.update(pixels, t))
        t1 = time.perf_counter()
        self.timings["track"] += t1 - t0
        self._forget(faces, t)
        if not faces:
            self.counts["without_faces"] += 1
            return FrameResult(pixels, faces, (), False)
        records = [self._face(f, t) for f in faces]
        ids = tuple(self._face_of[f.track_id] for f in faces)
        stars = [
            projection_metric(f.landmarks) + r.change for f, r in zip(faces, records, strict=True)
        ]
        t2 = time.perf_counter()
        self.timings["target"] += t2 - t1
        try:
            rendered = render_faces(
                pixels,
                [f.box for f in faces],
                [f.landmarks for f in faces],
                stars,
                self.weights,
                kind=self.kind,
                grid=self.grid,
            )
        except InvalidInputError:  # a target too far from a face for the weights
            self.counts["not_reshaped"] += 1
            return FrameResult(pixels, faces, (), False, ids)
        finally:
            self.timings["render"] += time.perf_counter() - t2
        out, after = rendered[0], rendered[1]
        fractions = getattr(rendered, "fractions", None) or [1.0] * len(faces)
        for record, fraction in zip(records, fractions, strict=True):
            if 0.0 < fraction < 1.0:  # the renderer backed off: the track keeps the smaller move
                record.change = record.change * fraction
        if not any(fractions):  # every face left unchanged (too small, or not safe to warp)
            self.counts["not_reshaped"] += 1
            return FrameResult(pixels, faces, (), False, ids)
        self.counts["with_faces"] += 1
        return FrameResult(out, faces, tuple(after), True, ids)


@dataclass(frozen=True)
class VideoReport:
    """What `beautify_video` did.

    Attributes
    ----------
    input, output : str
    width, height : int
        Frame size, pixels (as stored; `rotation` says how it is shown).
    frame_rate : float
        The video stream's average frame rate, frames per second.
    frames : int
        Frames read and written.
    frames_with_faces, frames_without_faces, frames_not_reshaped : int
        Frames whose faces were reshaped; frames without a face (passed through unchanged);
        frames with a face whose reshaping was refused (a target too far for the weights;
        passed through unchanged).
    faces_tracked : int
        Faces tracked over the video (tracks started).
    faces_returned : int
        Of those tracks, the ones taken as a face seen before coming back (the face kept its
        target; see the module docstring).
    detections : int
        Searches of whole frames for faces.
    rotation : int
        The display rotation, degrees counterclockwise (kept in the output).
    audio : tuple of str
        For each audio stream, its codec and "copied" or "re-encoded as CODEC".
    timings : dict of str to float
        Seconds: ``decode``, ``track``, ``target``, ``render``, ``encode`` (with audio) and
        ``total`` (the whole call, opening and closing the files included).
    """

    input: str
    output: str
    width: int
    height: int
    frame_rate: float
    frames: int
    frames_with_faces: int
    frames_without_faces: int
    frames_not_reshaped: int
    faces_tracked: int
    faces_returned: int
    detections: int
    rotation: int
    audio: tuple[str, ...]
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The report as plain JSON-ready values, with ``frames_per_second`` (frames over the
        total time)."""
        total = self.timings.get("total", 0.0)
        return {
            **{k: getattr(self, k) for k in self.__dataclass_fields__ if k != "audio"},
            "audio": list(self.audio),
            "frames_per_second": self.frames / total if total > 0 else 0.0,
        }


def _unreadable(name: str, exc: BaseException) -> InvalidInputError:
    reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    reason = " ".join(str(reason).split())
    return InvalidInputError(
        f"{name}: cannot read the video (corrupted, truncated or not a video: {reason})"
    )


def _open_input(av, path: Path):
    name = str(path)
    if not path.exists():
        raise InvalidInputError(f"{name}: no such file")
    if path.is_dir():
        raise InvalidInputError(f"{name}: is a folder, not a video")
    if path.stat().st_size == 0:
        raise InvalidInputError(f"{name}: empty file, not a video")
    try:
        container = av.open(name, "r")
    except (av.error.FFmpegError, OSError, ValueError) as exc:
        raise _unreadable(name, exc) from None
    if not container.streams.video:
        container.close()
        raise InvalidInputError(f"{name}: no video stream")
    return container


def _video_stream(output, codec: str, template, width: int, height: int):
    rate = template.average_rate or template.guessed_rate or template.base_rate or Fraction(25)
    stream = output.add_stream(codec, rate=rate, options=dict(_VIDEO_OPTIONS.get(codec, {})))
    stream.width, stream.height = width, height
    even = width % 2 == 0 and height % 2 == 0
    stream.pix_fmt = "yuv420p" if even or codec != "libx264" else "yuv444p"
    if codec == "mpeg4":
        stream.bit_rate = int(0.3 * width * height * float(rate))
    stream.time_base = template.time_base
    stream.codec_context.time_base = template.time_base
    return stream


def _audio_streams(output, container, audio_codec: str) -> list:
    """(input stream, output stream, copied) for each audio stream, and the reports."""
    supported = output.supported_codecs
    plans = []
    for source in container.streams.audio:
        name = source.codec_context.name
        if name in supported:
            plans.append((source, output.add_stream_from_template(source), True))
        else:
            layout = source.codec_context.layout.name if source.codec_context.layout else None
            rate = source.codec_context.sample_rate or 48000
            rate = 48000 if audio_codec == "libopus" else rate  # Opus: 48 kHz (or less)
            stream = output.add_stream(audio_codec, rate=rate)
            if layout:
                stream.layout = layout
            plans.append((source, stream, False))
    return plans


def beautify_video(
    source: str | os.PathLike[str],
    target: str | os.PathLike[str],
    prior: FacePrior,
    weights: Mapping[str, float] | None = None,
    *,
    kind: str = "rigid",
    grid: int = 16,
    source_landmarks: np.ndarray | None = None,
    tracker: FaceTracker | None = None,
    progress: bool = False,
) -> VideoReport:
    """Beautify every face of every frame of a video file and write the result atomically.

    Parameters
    ----------
    source : path-like
        Any file FFmpeg reads with a video stream (the first one is used).
    target : path-like
        The output; its suffix picks the container and codecs (`VIDEO_SUFFIXES`: H.264 in
        .mp4, .m4v, .mov, .mkv; VP9 in .webm; MPEG-4 in .avi). Written beside itself, then
        renamed: a failure leaves no file.
    prior, weights, kind, grid, source_landmarks, tracker
        As `VideoBeautifier`.
    progress : bool
        Show a progress bar (frames) on stderr.

    Returns
    -------
    VideoReport

    Raises
    ------
    InvalidInputError
        A missing, empty, corrupted or truncated file, one FFmpeg cannot read, one without a
        video stream, an unknown output suffix, bad weights; one line each.
    OSError
        The output cannot be written.
    """
    av = _av()
    start = time.perf_counter()
    source, target = Path(source), Path(target)
    suffix = target.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise InvalidInputError(
            f"{target}: cannot tell the video format from {suffix!r}; use "
            + ", ".join(VIDEO_SUFFIXES)
        )
    container_format, video_codec, audio_codec = VIDEO_SUFFIXES[suffix]
    beautifier = VideoBeautifier(
        prior, weights, kind=kind, grid=grid, source_landmarks=source_landmarks, tracker=tracker
    )
    timings = {"decode": 0.0, "encode": 0.0}
    with _open_input(av, source) as container:
        video = container.streams.video[0]
        video.thread_type = "AUTO"  # decode with FFmpeg's threads
        width, height = video.codec_context.width, video.codec_context.height
        declared = int(video.frames or 0)
        rate = video.average_rate or video.guessed_rate or Fraction(0)
        with atomic_path(target) as temporary:
            with _writing(av, target), av.open(str(temporary), "w", format=container_format) as out:
                state = _Writer(out, video, video_codec, audio_codec, container, width, height)
                with progress_bar(declared or None, "frames", progress, unit="frame") as bar:
                    _copy(av, container, video, state, beautifier, timings, bar, str(source))
                t0 = time.perf_counter()
                state.flush()
                timings["encode"] += time.perf_counter() - t0
            _check_complete(source, container, video, state, declared)
    counts = beautifier.counts
    timings.update(beautifier.timings)
    timings["total"] = time.perf_counter() - start
    return VideoReport(
        input=str(source),
        output=str(target),
        width=int(width),
        height=int(height),
        frame_rate=float(rate),
        frames=counts["frames"],
        frames_with_faces=counts["with_faces"],
        frames_without_faces=counts["without_faces"],
        frames_not_reshaped=counts["not_reshaped"],
        faces_tracked=beautifier.tracker.counts["tracks"],
        faces_returned=counts["returned"],
        detections=beautifier.tracker.counts["detections"],
        rotation=state.rotation,
        audio=tuple(state.audio_report),
        timings=timings,
    )


class _Writer:
    """The output container's streams, and what was written to them."""

    def __init__(self, output, video, video_codec, audio_codec, container, width, height):
        self.output = output
        self.video = _video_stream(output, video_codec, video, width, height)
        self.audio = _audio_streams(output, container, audio_codec)
        self.audio_report = [
            f"{s.codec_context.name} " + ("copied" if copied else f"re-encoded as {o.name}")
            for s, o, copied in self.audio
        ]
        self.by_index = {s.index: (o, copied) for s, o, copied in self.audio}
        self.rotation = 0
        self.frames = 0
        self.first_time: float | None = None
        self.last_time: float | None = None
        self._last_pts = None

    def frame(self, av, pixels: np.ndarray, pts, time_base) -> None:
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(pixels), format="rgb24")
        if pts is None:
            pts = 0 if self._last_pts is None else self._last_pts + 1
        elif self._last_pts is not None and pts <= self._last_pts:
            pts = self._last_pts + 1  # encoders refuse repeated or decreasing times
        frame.pts, frame.time_base = pts, time_base
        self._last_pts = pts
        for packet in self.video.encode(frame):
            self.output.mux(packet)
        self.frames += 1

    def audio_copy(self, packet) -> None:
        if packet.dts is None:  # the demuxer's end-of-stream packet
            return
        packet.stream = self.by_index[packet.stream.index][0]
        self.output.mux(packet)

    def audio_frames(self, index: int, frames) -> None:
        stream = self.by_index[index][0]
        for frame in frames:
            frame.pts = None
            for out in stream.encode(frame):
                self.output.mux(out)

    def flush(self) -> None:
        for packet in self.video.encode(None):
            self.output.mux(packet)
        for _, stream, copied in self.audio:
            if not copied:
                for packet in stream.encode(None):
                    self.output.mux(packet)


def _upright(pixels: np.ndarray, rotation: int) -> np.ndarray:
    """The frame as shown: turned by ``rotation`` degrees counterclockwise."""
    return np.ascontiguousarray(np.rot90(pixels, k=(rotation // 90) % 4))


@contextlib.contextmanager
def _writing(av, target: Path):
    """FFmpeg's errors while encoding or writing as one line naming the output."""
    try:
        yield
    except av.error.FFmpegError as exc:
        reason = " ".join(str(getattr(exc, "strerror", None) or exc).split())
        raise InvalidInputError(f"{target}: cannot write the video ({reason})") from None


def _packets(av, container, streams, name: str):
    """The demuxed packets; FFmpeg's errors while reading as one line naming the input."""
    packets = container.demux(*streams)
    while True:
        try:
            packet = next(packets)
        except StopIteration:
            return
        except av.error.FFmpegError as exc:
            raise _unreadable(name, exc) from None
        yield packet


def _decoded(av, packet, name: str) -> list:
    try:
        return packet.decode()
    except av.error.FFmpegError as exc:
        raise _unreadable(name, exc) from None


def _copy(av, container, video, state: _Writer, beautifier, timings, bar, name: str) -> None:
    """Demux, decode, beautify, encode and mux every frame; copy or re-encode the audio."""
    streams = [video, *[s for s, _, _ in state.audio]]
    first = True
    t0 = time.perf_counter()
    for packet in _packets(av, container, streams, name):
        if packet.stream.index != video.index:
            copied = state.by_index[packet.stream.index][1]
            frames = [] if copied else _decoded(av, packet, name)
            t1 = time.perf_counter()
            timings["decode"] += t1 - t0
            if copied:
                state.audio_copy(packet)
            else:
                state.audio_frames(packet.stream.index, frames)
            t0 = time.perf_counter()
            timings["encode"] += t0 - t1
            continue
        for frame in _decoded(av, packet, name):
            rotation = int(round((frame.rotation or 0) / 90)) * 90
            if first:
                state.rotation = rotation
                if rotation:
                    state.video.set_display_rotation(rotation)
                first = False
            pixels = frame.to_ndarray(format="rgb24")
            when = frame.time if frame.time is not None else state.frames / 25.0
            t1 = time.perf_counter()
            timings["decode"] += t1 - t0
            upright = _upright(pixels, state.rotation) if state.rotation else pixels
            result = beautifier.process(upright, when)
            out = result.pixels
            if result.reshaped and state.rotation:
                out = _upright(out, -state.rotation)
            elif not result.reshaped:
                out = pixels
            t2 = time.perf_counter()
            state.frame(av, out, frame.pts, frame.time_base)
            state.last_time = when
            if state.first_time is None:
                state.first_time = when
            t0 = time.perf_counter()
            timings["encode"] += t0 - t2
            bar.update(1)
    timings["decode"] += time.perf_counter() - t0


def _stated_duration(container, video) -> float | None:
    """The video stream's duration as the file states it, seconds (None when it does not):
    the stream's own, Matroska's DURATION tag, or the file's when it holds nothing else."""
    if video.duration and video.time_base:
        return float(video.duration * video.time_base)
    tag = video.metadata.get("DURATION") or video.metadata.get("duration")
    if tag:
        try:
            hours, minutes, seconds = tag.split(":")
            return int(hours) * 3600 + int(minutes) * 60 + float(seconds)
        except ValueError:
            pass
    if container.duration and len(container.streams) == 1:
        return container.duration / 1e6
    return None


def _check_complete(source: Path, container, video, state: _Writer, declared: int) -> None:
    """Fewer frames than the file declares, or a video shorter than its stated duration: a
    truncated file (FFmpeg reads what is there without an error)."""
    name = str(source)
    if state.frames == 0:
        raise InvalidInputError(f"{name}: no video frame could be decoded (corrupted or truncated)")
    if declared:
        if state.frames < declared - max(1, declared // 100):
            raise InvalidInputError(
                f"{name}: truncated or corrupted video ({state.frames} of {declared} frames "
                "decoded)"
            )
        return
    expected = _stated_duration(container, video)
    if expected is None or state.first_time is None:
        return
    rate = float(video.average_rate or video.guessed_rate or 25)
    decoded = state.last_time - state.first_time + 1.0 / rate
    if decoded < expected - max(2.0 / rate, 0.02 * expected):
        raise InvalidInputError(
            f"{name}: truncated or corrupted video ({decoded:.2f} s of {expected:.2f} s decoded)"
        )


def beautify_animation(
    animation: Animation,
    prior: FacePrior,
    weights: Mapping[str, float] | None = None,
    *,
    kind: str = "rigid",
    grid: int = 16,
    source_landmarks: np.ndarray | None = None,
    tracker: FaceTracker | None = None,
) -> tuple[Animation, dict[str, int]]:
    """Beautify every frame of an animation (an animated GIF) as a video's.

    Parameters
    ----------
    animation : Animation
        From `shapemetric.face.image_io.read_animation`.
    prior, weights, kind, grid, source_landmarks, tracker
        As `VideoBeautifier`.

    Returns
    -------
    animation : Animation
        The beautified frames, with the input's durations and loop count.
    counts : dict of str to int
        ``frames``, ``with_faces``, ``without_faces``, ``not_reshaped``, ``returned`` (see
        `VideoBeautifier.counts`) and ``faces`` (tracks started).
    """
    beautifier = VideoBeautifier(
        prior, weights, kind=kind, grid=grid, source_landmarks=source_landmarks, tracker=tracker
    )
    times = np.concatenate([[0.0], np.cumsum(animation.durations)[:-1]]) / 1000.0
    frames = [
        beautifier.process(f, float(t)).pixels for f, t in zip(animation.frames, times, strict=True)
    ]
    result = Animation(
        frames=tuple(frames),
        durations=animation.durations,
        loop=animation.loop,
        format=animation.format,
    )
    return result, {**beautifier.counts, "faces": beautifier.tracker.counts["tracks"]}
