"""Photo formats in and out: GIF (still and animated), BMP, TIFF, and metadata kept."""

import io

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.face import image_io
from shapemetric.face.image_io import (
    FORMATS,
    METADATA_FORMATS,
    SUFFIXES,
    Animation,
    read_animation,
    read_image,
    write_animation,
    write_image,
)

PIL = pytest.importorskip("PIL.Image")
cv2 = pytest.importorskip("cv2")
Image = PIL


def _smooth(h=48, w=64):
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x * 3, y * 4, (x + y) * 2], axis=-1).astype(np.uint8)


@pytest.mark.parametrize("suffix", sorted(SUFFIXES))
def test_every_suffix_writes_its_format_and_reads_back(tmp_path, suffix):
    pixels = _smooth()
    path = tmp_path / f"photo{suffix}"
    write_image(path, pixels)
    photo = read_image(path)
    assert photo.format == SUFFIXES[suffix] and photo.size == (64, 48)
    error = np.abs(photo.pixels.astype(int) - pixels).mean()
    if SUFFIXES[suffix] in ("PNG", "BMP", "TIFF"):
        assert error == 0  # lossless
    else:
        assert error < 6  # JPEG, WebP, GIF's 256 colours
    with PIL.open(path) as image:
        assert image.format == SUFFIXES[suffix]
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def _with_metadata() -> bytes:
    from PIL import ImageCms

    image = PIL.fromarray(_smooth())
    exif = image.getexif()
    exif[0x010F] = "Example camera"  # make
    icc = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    buffer = io.BytesIO()
    image.save(buffer, format="JPEG", exif=exif, icc_profile=icc)
    return buffer.getvalue()


@pytest.mark.parametrize("fmt", FORMATS)
def test_exif_and_colour_profile_are_kept_where_the_format_holds_them(tmp_path, fmt):
    photo = read_image(_with_metadata())
    suffix = next(s for s, f in SUFFIXES.items() if f == fmt)
    path = tmp_path / f"out{suffix}"
    write_image(path, photo.pixels, like=photo)
    with PIL.open(path) as image:
        kept_icc = image.info.get("icc_profile") == photo.icc_profile
        kept_exif = image.getexif().get(0x010F) == "Example camera"
    assert (kept_icc, kept_exif) == ((True, True) if fmt in METADATA_FORMATS else (False, False))


def test_a_tiffs_layout_tags_are_not_carried_as_exif(tmp_path):
    path = tmp_path / "scan.tif"
    PIL.fromarray(_smooth()).save(path, format="TIFF", compression="tiff_lzw")
    photo = read_image(path)
    assert photo.format == "TIFF"
    if photo.exif is not None:
        exif = PIL.Exif()
        exif.load(photo.exif)
        assert not {0x0100, 0x0101, 0x0103, 0x0111, 0x0117} & set(exif)


def _animated_gif(path, frames=4, loop=0, duration=70):
    images = []
    for k in range(frames):
        pixels = _smooth()
        pixels[:, :, 0] = 40 * k  # each frame its own red
        images.append(PIL.fromarray(pixels))
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=duration, loop=loop, format="GIF"
    )


def test_an_animated_gif_reads_as_its_first_frame_or_as_every_frame(tmp_path):
    path = tmp_path / "moving.gif"
    _animated_gif(path)
    photo = read_image(path)
    assert photo.frames == 4 and photo.format == "GIF"
    animation = read_animation(path)
    assert len(animation.frames) == 4 and animation.durations == (70,) * 4
    assert animation.loop == 0
    np.testing.assert_array_equal(animation.frames[0], photo.pixels)
    reds = [int(np.median(f[:, :, 0])) for f in animation.frames]
    assert [abs(r - 40 * k) <= 3 for k, r in enumerate(reds)] == [True] * 4
    out = tmp_path / "again.gif"
    write_animation(out, animation)
    again = read_animation(out)
    assert (again.durations, again.loop, len(again.frames)) == ((70,) * 4, 0, 4)
    assert np.abs(np.stack(again.frames).astype(int) - np.stack(animation.frames)).mean() < 3


def test_animations_are_checked(tmp_path, monkeypatch):
    path = tmp_path / "moving.gif"
    _animated_gif(path, frames=3)
    monkeypatch.setattr(image_io, "MAX_ANIMATION_PIXELS", 64 * 48 * 2)
    with pytest.raises(InvalidInputError, match="3 frames of 64 x 48"):
        read_animation(path)
    frame = _smooth()
    with pytest.raises(InvalidInputError, match="one size"):
        Animation(frames=(frame, frame[:10]), durations=(10, 10), loop=0, format="GIF")
    with pytest.raises(InvalidInputError, match="durations"):
        Animation(frames=(frame,), durations=(10, 10), loop=0, format="GIF")
    animation = Animation(frames=(frame,), durations=(10,), loop=None, format="GIF")
    with pytest.raises(InvalidInputError, match=".gif"):
        write_animation(tmp_path / "x.png", animation)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["moving.gif"]


@pytest.mark.parametrize("quality", [40, 75, 90, 97])
def test_a_jpegs_quality_is_read_from_its_tables_and_written_again(tmp_path, quality):
    rng = np.random.default_rng(quality)
    pixels = cv2.GaussianBlur(rng.integers(0, 256, (96, 128, 3)).astype(np.uint8), (5, 5), 1.0)
    source = tmp_path / "in.jpg"
    Image.fromarray(pixels).save(source, quality=quality, subsampling=1)
    photo = read_image(source)
    assert photo.quality == quality and photo.subsampling == 1
    write_image(tmp_path / "out.jpg", photo.pixels, like=photo)
    again = read_image(tmp_path / "out.jpg")
    assert again.quality == quality and again.subsampling == 1
    # an unchanged photo written again keeps about its size (not doubled at quality 95)
    assert (tmp_path / "out.jpg").stat().st_size < 1.2 * source.stat().st_size


def test_a_greyscale_photo_stays_greyscale_unless_colour_was_added(tmp_path):
    grey = np.random.default_rng(0).integers(0, 256, (40, 50), dtype=np.uint8)
    Image.fromarray(grey).save(tmp_path / "grey.jpg", quality=90)
    photo = read_image(tmp_path / "grey.jpg")
    assert photo.greyscale and photo.pixels.shape == (40, 50, 3)
    write_image(tmp_path / "out.jpg", photo.pixels, like=photo)
    assert Image.open(tmp_path / "out.jpg").mode == "L"
    tinted = photo.pixels.copy()
    tinted[..., 0] = 255
    write_image(tmp_path / "tinted.jpg", tinted, like=photo)
    assert Image.open(tmp_path / "tinted.jpg").mode == "RGB"
