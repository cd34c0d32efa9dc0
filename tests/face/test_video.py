"""Video beautification: frames tracked and smoothed, files read and written with PyAV."""

from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError

av = pytest.importorskip("av")
pytest.importorskip("dlib")
pytest.importorskip("face_recognition_models")

FPS = 25


def letterboxed(size=(640, 480)) -> np.ndarray:
    """The bundled astronaut photo (public domain) in the middle of a black frame."""
    import cv2

    from shapemetric.face.image_io import read_image

    photo = read_image(files("shapemetric.data") / "astronaut.jpg").pixels
    w, h = size
    side = min(w, h)
    frame = np.zeros((h, w, 3), np.uint8)
    y0, x0 = (h - side) // 2, (w - side) // 2
    frame[y0 : y0 + side, x0 : x0 + side] = cv2.resize(photo, (side, side))
    return frame


def noisy_frames(n: int, sigma: float, blank=(), size=(640, 480), seed=0) -> list[np.ndarray]:
    """A still face with sensor-like noise; the frames in ``blank`` a grey wall instead."""
    rng = np.random.default_rng(seed)
    face = letterboxed(size)
    wall = np.full_like(face, 128)
    return [
        np.clip((wall if k in blank else face) + rng.normal(0, sigma, face.shape), 0, 255).astype(
            np.uint8
        )
        for k in range(n)
    ]


def make_clip(
    path: Path,
    frames: list[np.ndarray],
    *,
    audio: str | None = "aac",
    codec: str = "libx264",
    rotation: int = 0,
) -> None:
    """Write frames at 25 frames/s (ffv1: losslessly) with a 440 Hz tone as long as them."""
    h, w = frames[0].shape[:2]
    with av.open(str(path), "w") as out:
        lossless = codec == "ffv1"
        video = out.add_stream(codec, rate=FPS, options={} if lossless else {"crf": "12"})
        video.width, video.height = w, h
        video.pix_fmt = "bgr0" if lossless else "yuv420p"
        if rotation:
            video.set_display_rotation(rotation)
        sound = out.add_stream(audio, rate=44100, layout="mono") if audio else None
        for k, pixels in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(pixels, format="rgb24")
            frame.pts = k
            for packet in video.encode(frame):
                out.mux(packet)
        if sound is not None:
            rate, total = 44100, 44100 * len(frames) // FPS
            tone = (0.2 * np.sin(2 * np.pi * 440 * np.arange(total) / rate)).astype(np.float32)
            size = sound.codec_context.frame_size or 1024
            fmt = sound.codec_context.format.name
            for k in range(0, total, size):
                chunk = tone[k : k + size][None]
                if fmt.startswith("s16"):
                    chunk = (chunk * 32767).astype(np.int16)
                piece = av.AudioFrame.from_ndarray(chunk, format=fmt, layout="mono")
                piece.sample_rate, piece.pts = rate, k
                for packet in sound.encode(piece):
                    out.mux(packet)
            for packet in sound.encode(None):
                out.mux(packet)
        for packet in video.encode(None):
            out.mux(packet)


def decoded(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


@pytest.fixture(scope="module")
def prior():
    from shapemetric import models
    from shapemetric.face.prior import FacePrior

    return FacePrior.load(models.bundled(models.DEFAULTS["face"]) / "prior.npz")


def _flicker(frames: list[np.ndarray], box: np.ndarray) -> float:
    """Mean absolute change from frame to frame inside a box, grey levels."""
    x0, y0, x1, y1 = np.round(box).astype(int)
    stack = np.stack([f[y0:y1, x0:x1].astype(np.float64) for f in frames])
    return float(np.abs(np.diff(stack, axis=0)).mean())


def test_a_still_face_does_not_flicker(prior):
    from shapemetric.face.tracking import FaceTracker
    from shapemetric.face.video import VideoBeautifier

    frames = noisy_frames(30, sigma=0.5)
    runs = {}
    for name, settings in (("smoothed", {}), ("unsmoothed", {"min_cutoff": 1e6})):
        beautifier = VideoBeautifier(prior, tracker=FaceTracker(**settings))
        runs[name] = [beautifier.process(f, k / FPS) for k, f in enumerate(frames)]
    results = runs["smoothed"]
    assert all(r.reshaped and len(r.faces) == 1 for r in results)
    assert {r.faces[0].track_id for r in results} == {0}
    box = results[0].faces[0].box
    centre, half = (box[:2] + box[2:]) / 2, (box[2:] - box[:2]) * 0.75  # the warped region
    region = np.r_[centre - half, centre + half]
    before = _flicker(frames, region)
    after = {name: _flicker([r.pixels for r in rs], region) for name, rs in runs.items()}
    # a still warp resamples the input's own noise (sigma 0.5 grey levels) and rounds it to
    # whole levels again, which adds a little; a flickering warp adds far more
    assert after["smoothed"] <= 1.15 * before
    assert after["smoothed"] < after["unsmoothed"]  # the smoothing is what keeps it still
    # the face was changed, by a move that stays put from frame to frame
    moved = np.stack([r.landmarks_after[0] for r in results])
    raw = np.stack([r.faces[0].raw for r in results])
    assert np.abs(moved - raw).mean() > 0.3
    assert np.abs(np.diff(moved, axis=0)).mean() < 0.6 * np.abs(np.diff(raw, axis=0)).mean()


def test_a_frame_without_a_face_passes_unchanged(prior):
    from shapemetric.face.video import VideoBeautifier

    frames = noisy_frames(8, sigma=1.0, blank={2})
    beautifier = VideoBeautifier(prior)  # searches every 5 frames while no face is tracked
    results = [beautifier.process(f, k / FPS) for k, f in enumerate(frames)]
    # the cut to a wall ends the track at once, and the face is found again by frame 7: a new
    # track, taken as the face that was there (it keeps its target)
    assert [r.reshaped for r in results] == [True, True] + [False] * 5 + [True]
    assert results[0].face_ids == results[7].face_ids == (0,)
    for k in range(2, 7):
        assert results[k].pixels is frames[k] and results[k].faces == ()
    assert not np.array_equal(results[1].pixels, frames[1])
    assert beautifier.counts == {
        "frames": 8,
        "with_faces": 3,
        "without_faces": 5,
        "not_reshaped": 0,
        "returned": 1,
    }


def test_weights_can_change_between_frames(prior):
    """The app's live camera: sliders change the weights; each track keeps its target."""
    from shapemetric.face.video import VideoBeautifier

    frames = noisy_frames(6, sigma=0.5)
    steady = VideoBeautifier(prior)
    expected = [steady.process(f, k / FPS) for k, f in enumerate(frames)]
    live = VideoBeautifier(prior)
    results = [live.process(f, k / FPS) for k, f in enumerate(frames[:2])]
    live.set_weights({"all": 0})
    results += [live.process(f, (k + 2) / FPS) for k, f in enumerate(frames[2:4])]
    with pytest.raises(InvalidInputError, match="chin"):
        live.set_weights({"chin": 1})
    assert live.weights == {"all": 0}  # kept
    live.set_weights(None)
    results += [live.process(f, (k + 4) / FPS) for k, f in enumerate(frames[4:])]
    for k in (2, 3):  # weight 0: the frame as it came, to within the warp's rounding
        assert np.abs(results[k].pixels.astype(int) - frames[k]).max() <= 1
    for k in (0, 1, 4, 5):  # back to the default: as if the weights had never changed
        np.testing.assert_allclose(results[k].landmarks_after, expected[k].landmarks_after)
        assert np.abs(results[k].pixels.astype(int) - frames[k]).mean() > 0.05


def test_video_keeps_size_rate_frames_and_audio(prior, tmp_path):
    from shapemetric.face.video import beautify_video

    frames = noisy_frames(20, sigma=1.0, blank={17, 18, 19})  # the face, then a wall
    clip = tmp_path / "clip.mkv"
    make_clip(clip, frames, codec="ffv1", audio="aac")
    out = tmp_path / "out.mp4"
    report = beautify_video(clip, out, prior)
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mkv", "out.mp4"]  # no leftovers
    assert (report.frames, report.frames_without_faces, report.frames_with_faces) == (20, 3, 17)
    assert (report.faces_tracked, report.faces_returned) == (1, 0)
    assert report.audio == ("aac copied",)
    with av.open(str(clip)) as a, av.open(str(out)) as b:
        va, vb = a.streams.video[0], b.streams.video[0]
        assert (vb.width, vb.height) == (va.width, va.height) == (640, 480)
        assert vb.average_rate == va.average_rate == FPS
        assert len(b.streams.audio) == 1
        audio_a, audio_b = a.streams.audio[0], b.streams.audio[0]
        assert audio_b.codec_context.name == "aac" and audio_b.sample_rate == 44100
        packets_a = [p for p in a.demux(audio_a) if p.size]
        packets_b = [p for p in b.demux(audio_b) if p.size]
        assert [bytes(p) for p in packets_a] == [bytes(p) for p in packets_b]  # copied as is
        times_a = [float(p.pts * p.time_base) for p in packets_a]
        times_b = [float(p.pts * p.time_base) for p in packets_b]
        np.testing.assert_allclose(times_b, times_a, atol=1e-3)  # and in step with the frames
    output = decoded(out)
    assert len(output) == 20
    changed = [np.abs(o.astype(int) - f).mean() for o, f in zip(output, frames, strict=True)]
    # the blank frames come back as they were (but for H.264's loss); the face frames changed
    assert max(changed[17:]) < 2.0
    box = np.array([240.0, 70.0, 340.0, 170.0])  # about the face
    face_change = [_flicker([o, f], box) for o, f in zip(output, frames, strict=True)]
    assert min(face_change[:17]) > 2 * max(face_change[17:])


def test_audio_the_container_cannot_hold_is_re_encoded(prior, tmp_path):
    from shapemetric.face.video import beautify_video

    clip = tmp_path / "clip.mkv"
    make_clip(clip, noisy_frames(5, 1.0, size=(320, 240)), codec="ffv1", audio="pcm_s16le")
    report = beautify_video(clip, tmp_path / "out.webm", prior)
    assert report.audio == ("pcm_s16le re-encoded as libopus",)
    with av.open(str(tmp_path / "out.webm")) as b:
        assert b.streams.audio[0].codec_context.name == "opus"
        assert b.streams.video[0].codec_context.name == "vp9"
        assert sum(1 for _ in b.decode(video=0)) == 5


def test_a_rotated_phone_video_is_beautified_upright_and_keeps_its_rotation(prior, tmp_path):
    from shapemetric.face.video import beautify_video

    upright = noisy_frames(6, 1.0, size=(480, 640))  # portrait, as shown
    stored = [np.ascontiguousarray(np.rot90(f, k=-1)) for f in upright]  # as a phone stores it
    clip = tmp_path / "phone.mp4"
    make_clip(clip, stored, rotation=90, audio=None)
    report = beautify_video(clip, tmp_path / "out.mp4", prior)
    assert report.rotation == 90 and (report.width, report.height) == (640, 480)
    assert report.frames_with_faces == 6  # found: the face was searched upright
    with av.open(str(tmp_path / "out.mp4")) as b:
        frame = next(b.decode(video=0))
        assert frame.rotation == 90 and (frame.width, frame.height) == (640, 480)


@pytest.mark.parametrize("case", ["text", "truncated", "audio only", "empty", "missing"])
def test_bad_videos_are_refused_in_one_line(prior, tmp_path, case):
    from shapemetric.face.video import beautify_video

    source = tmp_path / "in.mkv"
    if case == "text":
        source.write_text("not a video at all")
    elif case == "truncated":
        make_clip(source, noisy_frames(20, 1.0, size=(160, 120)), codec="ffv1")
        source.write_bytes(source.read_bytes()[: source.stat().st_size // 2])
    elif case == "audio only":
        source = tmp_path / "in.mka"
        with av.open(str(source), "w") as out:
            sound = out.add_stream("pcm_s16le", rate=8000, layout="mono")
            piece = av.AudioFrame.from_ndarray(np.zeros((1, 800), np.int16), "s16", "mono")
            piece.sample_rate, piece.pts = 8000, 0
            for packet in [*sound.encode(piece), *sound.encode(None)]:
                out.mux(packet)
    elif case == "empty":
        source.write_bytes(b"")
    words = {
        "text": "cannot read the video",
        "truncated": "truncated",
        "audio only": "no video stream",
        "empty": "empty",
        "missing": "no such file",
    }[case]
    with pytest.raises(InvalidInputError, match=words) as info:
        beautify_video(source, tmp_path / "out.mp4", prior)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "out.mp4").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ([source.name] if source.exists() else [])


def test_an_animated_gif_is_beautified_frame_by_frame(prior):
    from shapemetric.face.image_io import Animation
    from shapemetric.face.video import beautify_animation

    frames = noisy_frames(5, 1.0, blank={4}, size=(320, 240))
    animation = Animation(frames=tuple(frames), durations=(80,) * 5, loop=0, format="GIF")
    result, counts = beautify_animation(animation, prior)
    assert (result.durations, result.loop, len(result.frames)) == ((80,) * 5, 0, 5)
    assert counts["with_faces"] == 4 and counts["without_faces"] == 1 and counts["faces"] == 1
    np.testing.assert_array_equal(result.frames[4], frames[4])
    assert not np.array_equal(result.frames[0], frames[0])
