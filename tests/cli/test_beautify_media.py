"""``shapemetric beautify`` with videos and with every photo format, as a user runs it."""

import json
import os

import numpy as np
import pytest
from PIL import Image

from tests.cli.test_saliency import run
from tests.face.test_video import av, decoded, letterboxed, make_clip, noisy_frames


def _one_line(result, *words):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_a_video_is_beautified_with_its_audio(tmp_path):
    clip = tmp_path / "clip.mp4"
    make_clip(clip, noisy_frames(12, 1.0, blank={10, 11}, size=(320, 240)))
    out = tmp_path / "out.mov"
    result = run("beautify", clip, "-o", out, "--json", "--weight", "lips=0")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert (report["frames"], report["frames_with_faces"], report["frames_without_faces"]) == (
        12,
        10,
        2,
    )
    assert report["audio"] == ["aac copied"] and report["frame_rate"] == 25
    assert len(decoded(out)) == 12
    with av.open(str(out)) as container:
        assert container.streams.audio[0].codec_context.name == "aac"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4", "out.mov"]


def _audio_only(path):
    with av.open(str(path), "w") as out:
        sound = out.add_stream("aac", rate=44100, layout="mono")
        for k in range(0, 44100, 1024):
            piece = av.AudioFrame.from_ndarray(np.zeros((1, 1024), np.float32), "fltp", "mono")
            piece.sample_rate, piece.pts = 44100, k
            for packet in sound.encode(piece):
                out.mux(packet)
        for packet in sound.encode(None):
            out.mux(packet)


@pytest.mark.parametrize("case", ["truncated", "not a video", "audio only", "unwritable"])
def test_a_bad_video_gives_one_line_exit_2_and_no_output(tmp_path, case):
    source, out = tmp_path / "in.mp4", tmp_path / "out" / "result.mp4"
    out.parent.mkdir()
    words = {
        "truncated": "cannot read the video",
        "not a video": "cannot read the video",
        "audio only": "no video stream",
        "unwritable": "result.mp4",
    }[case]
    if case == "truncated":
        make_clip(source, noisy_frames(10, 1.0, size=(160, 120)))
        source.write_bytes(source.read_bytes()[: source.stat().st_size // 2])
    elif case == "not a video":
        source.write_text("hello, not a video")
    elif case == "audio only":
        source = tmp_path / "in.m4a"
        _audio_only(source)
    else:
        make_clip(source, noisy_frames(3, 1.0, size=(160, 120)))
        if os.geteuid() == 0:
            out = tmp_path / "missing" / "result.mp4"  # root writes anywhere: no folder instead
        else:
            out.parent.chmod(0o500)
    result = run("beautify", source, "-o", out)
    _one_line(result, words)
    assert not out.exists()
    if out.parent.is_dir():
        out.parent.chmod(0o700)
        assert list(out.parent.iterdir()) == []


def test_a_video_needs_a_video_output_name(tmp_path):
    clip = tmp_path / "clip.mp4"
    make_clip(clip, noisy_frames(2, 1.0, size=(160, 120)))
    _one_line(run("beautify", clip, "-o", tmp_path / "still.png"), "is a video", ".mp4")
    _one_line(run("beautify", clip, "-o", tmp_path / "x.xyz"), "is a video")
    photo = tmp_path / "photo.png"
    Image.new("RGB", (32, 32)).save(photo)
    _one_line(run("beautify", photo, "-o", tmp_path / "x.xyz"), "photo name", "video name")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4", "photo.png"]


@pytest.fixture(scope="module")
def face_photo():
    return letterboxed((320, 240))


@pytest.mark.parametrize(
    ("source", "target"), [(".png", ".jpg"), (".bmp", ".tif"), (".gif", ".webp")]
)
def test_the_output_format_follows_the_output_name(tmp_path, face_photo, source, target):
    photo = tmp_path / f"photo{source}"
    Image.fromarray(face_photo).save(photo)
    out = tmp_path / f"better{target}"
    result = run("beautify", photo, "-o", out, "--quiet")
    assert result.returncode == 0, result.stderr
    with Image.open(photo) as a, Image.open(out) as b:
        assert b.format == {".jpg": "JPEG", ".tif": "TIFF", ".webp": "WEBP"}[target]
        assert a.size == b.size
        changed = np.abs(np.asarray(b.convert("RGB"), int) - np.asarray(a.convert("RGB"))).mean()
    assert changed > 0.05  # the face was reshaped (not just re-encoded) ...
    assert changed < 10  # ... and the rest kept


def test_an_animated_gif_gives_an_animated_gif_and_a_still_its_first_frame(tmp_path, face_photo):
    frames = noisy_frames(4, 1.0, size=(320, 240))
    gif = tmp_path / "moving.gif"
    images = [Image.fromarray(f) for f in frames]
    images[0].save(gif, save_all=True, append_images=images[1:], duration=90, loop=0)
    out = tmp_path / "better.gif"
    result = run("beautify", gif, "-o", out, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert (report["frames"], report["frames_with_faces"], report["faces_tracked"]) == (4, 4, 1)
    with Image.open(out) as image:
        assert image.n_frames == 4 and image.info["duration"] == 90 and image.info["loop"] == 0
    still = tmp_path / "first.png"
    assert run("beautify", gif, "-o", still, "--quiet").returncode == 0
    with Image.open(still) as image:
        assert image.format == "PNG" and getattr(image, "n_frames", 1) == 1


def test_a_folder_takes_every_photo_format(tmp_path, face_photo):
    photos = tmp_path / "in"
    photos.mkdir()
    for name in ("a.bmp", "b.tif", "c.gif"):
        Image.fromarray(face_photo).save(photos / name)
    out = tmp_path / "out"
    result = run("beautify", photos, "-o", out, "--json", "--quiet")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["failed"] == [] and all(len(r["faces"]) >= 1 for r in report["photos"])
    assert [r["input"] for r in report["photos"]] == [
        str(photos / n) for n in ("a.bmp", "b.tif", "c.gif")
    ]
    for name, fmt in (("a.bmp", "BMP"), ("b.tif", "TIFF"), ("c.gif", "GIF")):
        with Image.open(out / name) as image:
            assert image.format == fmt and image.size == (320, 240)
