"""Photo I/O and landmark detection (thesis §5.2.1)."""

from pathlib import Path

import numpy as np
import pytest

from shapemetric.datasets.pts import read_pts
from shapemetric.errors import InvalidInputError
from shapemetric.face import image_io
from shapemetric.face.image_io import Photo, encode_image, read_image, write_image

PIL = pytest.importorskip("PIL.Image")
HELEN = Path(__file__).resolve().parents[3] / "shared" / "data" / "faces" / "helen_test"


def _gradient(h=40, w=60):
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x * 4 % 256, y * 6 % 256, (x + y) % 256], axis=-1).astype(np.uint8)


def test_png_round_trip_is_exact_and_atomic(tmp_path):
    pixels = _gradient()
    path = tmp_path / "out.png"
    write_image(path, pixels)
    photo = read_image(path)
    assert photo.format == "PNG" and photo.size == (60, 40)
    assert np.array_equal(photo.pixels, pixels)
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]
    assert not photo.pixels.flags.writeable


def test_jpeg_and_webp_bytes_decode_close():
    pixels = _gradient()
    for fmt in ("JPEG", "WEBP"):
        photo = read_image(encode_image(pixels, fmt))
        assert photo.format == fmt
        assert np.mean(np.abs(photo.pixels.astype(int) - pixels)) < 6


def test_exif_orientation_is_applied():
    pixels = _gradient()
    image = PIL.fromarray(pixels)
    exif = image.getexif()
    exif[0x0112] = 6  # rotate 90 degrees clockwise on display
    import io

    buffer = io.BytesIO()
    image.save(buffer, format="PNG", exif=exif)
    photo = read_image(buffer.getvalue())
    assert photo.size == (40, 60)
    assert np.array_equal(photo.pixels, np.rot90(pixels, k=-1))


def _encoded(image, **options) -> bytes:
    import io

    buffer = io.BytesIO()
    image.save(buffer, **options)
    return buffer.getvalue()


def test_opaque_alpha_and_grey_become_rgb_and_transparency_is_refused():
    rgba = np.full((5, 7, 4), 200, np.uint8)
    rgba[..., 3] = 255
    opaque = read_image(_encoded(PIL.fromarray(rgba, mode="RGBA"), format="PNG"))
    assert opaque.pixels.shape == (5, 7, 3) and np.all(opaque.pixels == 200)
    grey = read_image(_encoded(PIL.fromarray(np.full((5, 7), 90, np.uint8)), format="PNG"))
    assert np.all(grey.pixels == 90)
    rgba[0, 0, 3] = 10
    with pytest.raises(InvalidInputError, match="transparent"):
        read_image(_encoded(PIL.fromarray(rgba, mode="RGBA"), format="PNG"))


def test_sixteen_bit_images_are_scaled_not_clipped():
    deep = (np.arange(64 * 64).reshape(64, 64) * 16).astype(np.uint16)  # up to 65520
    photo = read_image(_encoded(PIL.fromarray(deep), format="PNG"))
    expected = np.round(deep / 65535 * 255).astype(np.uint8)
    np.testing.assert_array_equal(photo.pixels[..., 0], expected)


def test_multi_picture_jpeg_reads_as_jpeg():
    image = PIL.fromarray(_gradient(40, 30))
    data = _encoded(image, format="MPO", save_all=True, append_images=[image])
    assert read_image(data).format == "JPEG"


def test_colour_profile_and_exif_survive_with_orientation_reset(tmp_path):
    from PIL import ImageCms

    profile = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    pixels = _gradient(40, 30)
    image = PIL.fromarray(pixels)
    exif = PIL.Exif()
    exif[0x0112] = 6  # rotate 90 degrees to display
    exif[0x010F] = "camera maker"
    source = tmp_path / "in.jpg"
    image.save(source, format="JPEG", icc_profile=profile, exif=exif.tobytes())
    photo = read_image(source)
    assert photo.pixels.shape[:2] == pixels.shape[1::-1]  # upright: width and height swap
    out = tmp_path / "out.jpg"
    write_image(out, photo.pixels, photo.format, like=photo)
    with PIL.open(out) as written:
        assert written.info.get("icc_profile") == profile
        assert written.getexif()[0x010F] == "camera maker"
        assert written.getexif()[0x0112] == 1  # already upright: shown as it is


def test_bad_input_gives_one_line(tmp_path, monkeypatch):
    good = encode_image(_gradient(200, 200), "JPEG")
    (tmp_path / "t.jpg").write_bytes(good[: len(good) // 2])
    cases = {
        b"not an image at all": "not an image",
        b"": "empty",
        str(tmp_path / "t.jpg"): "truncated",
        str(tmp_path / "missing.png"): "not found",
    }
    for source, words in cases.items():
        with pytest.raises(InvalidInputError, match=words) as info:
            read_image(source)
        assert "\n" not in str(info.value)
    monkeypatch.setattr(image_io, "MAX_PIXELS", 100)
    with pytest.raises(InvalidInputError, match="too many pixels.*limit"):
        read_image(good)


def test_bad_pixels_and_formats_rejected(tmp_path):
    with pytest.raises(InvalidInputError, match="zero size"):
        Photo(np.zeros((0, 4, 3), np.uint8), "PNG")
    with pytest.raises(InvalidInputError, match="uint8"):
        encode_image(np.zeros((4, 4, 3)), "PNG")
    with pytest.raises(InvalidInputError, match="format"):
        encode_image(_gradient(), "PCX")
    with pytest.raises(InvalidInputError, match="format"):
        write_image(tmp_path / "x.pcx", _gradient())
    assert list(tmp_path.iterdir()) == []


def test_detector_finds_helen_faces_accurately():
    pytest.importorskip("dlib")
    pytest.importorskip("face_recognition_models")
    if not HELEN.is_dir():
        pytest.skip(f"Helen test photos not found at {HELEN}")
    from shapemetric.face.landmarks import DlibDetector, detect_faces

    detector = DlibDetector()
    photos = sorted(HELEN.glob("*.jpg"))[:10]
    errors = []
    for path in photos:
        truth = read_pts(path.with_suffix(".pts"))
        faces = detect_faces(read_image(path).pixels, detector)
        if not faces:
            continue
        face = min(faces, key=lambda f: np.linalg.norm(f.landmarks.mean(0) - truth.mean(0)))
        assert face.landmarks.shape == (68, 2)
        x0, y0, x1, y1 = face.box
        assert x0 < truth[30, 0] < x1 and y0 < truth[30, 1] < y1  # nose tip inside the box
        inter_ocular = np.linalg.norm(truth[36] - truth[45])
        errors.append(np.linalg.norm(face.landmarks - truth, axis=1).mean() / inter_ocular)
    assert len(errors) >= 8
    assert np.mean(errors) < 0.05


def test_the_thorough_pass_runs_only_when_the_quick_one_finds_nothing():
    import cv2

    from shapemetric.face.landmarks import DlibDetector

    astronaut = read_image(Path(__file__).parents[2] / "src/shapemetric/data/astronaut.jpg")
    big = DlibDetector().detect(astronaut.pixels)  # the quick pass: the same largest face
    thorough = DlibDetector(quick_side=None).detect(astronaut.pixels)
    assert np.abs(big[0].landmarks - thorough[0].landmarks).mean() < 3.0
    # the face small in a large canvas: too small for the quick pass, found by the thorough one
    canvas = np.full((2000, 2000, 3), 128, np.uint8)
    canvas[800:1160, 900:1260] = cv2.resize(astronaut.pixels, (360, 360))
    quick_only = DlibDetector(detect_side=400, upsample=0, quick_side=None)
    assert quick_only.detect(canvas) == []
    found = DlibDetector().detect(canvas)[0]
    assert 900 < found.box[0] < found.box[2] < 1260 and 800 < found.box[1] < found.box[3] < 1160


def test_a_face_turned_past_the_detectors_reach_is_found_on_a_turned_copy(monkeypatch):
    """The astronaut turned by 55 degrees: the upright passes find nothing; a copy turned
    back by 20 degrees finds it, and its landmarks are turned back into the photo."""
    import cv2

    from shapemetric.data import ASTRONAUT
    from shapemetric.face import landmarks as L
    from shapemetric.face.image_io import read_image

    pixels = read_image(ASTRONAUT).pixels
    detector = L.DlibDetector()
    upright = detector.detect(pixels)[0].landmarks
    h, w = pixels.shape[:2]
    turn = cv2.getRotationMatrix2D((w / 2, h / 2), 55, 1.0)
    turned = cv2.warpAffine(pixels, turn, (w, h), borderMode=cv2.BORDER_REPLICATE)
    monkeypatch.setattr(L, "TURNS", ())
    assert detector.detect(turned) == []
    monkeypatch.undo()
    (found,) = detector.detect(turned)
    expected = upright @ turn[:, :2].T + turn[:, 2]
    assert np.linalg.norm(found.landmarks - expected, axis=1).mean() < 3.0
    x0, y0, x1, y1 = found.box
    assert np.all((found.landmarks[:, 0] > x0 - 20) & (found.landmarks[:, 0] < x1 + 20))


def test_a_clear_face_on_a_turned_copy_is_taken_before_the_thorough_pass(monkeypatch):
    """The thorough pass (1000 px, upsampled) costs several times the turned copies: a face
    the turned copies find clearly (score QUICK_THRESHOLD or more) is taken without it (the
    test above checks it is the right face); a face too small for every quick copy still
    gets the thorough pass."""
    import cv2

    from shapemetric.data import ASTRONAUT
    from shapemetric.face import landmarks as L
    from shapemetric.face.image_io import read_image

    pixels = read_image(ASTRONAUT).pixels
    h, w = pixels.shape[:2]
    turned = cv2.warpAffine(
        pixels,
        cv2.getRotationMatrix2D((w / 2, h / 2), 55, 1.0),
        (w, h),
        borderMode=cv2.BORDER_REPLICATE,
    )
    sides = []
    real = L.DlibDetector._detect

    def spy(self, dlib, hog, predictor, image, small, *args, **kwargs):
        sides.append(max(small.shape[:2]))
        return real(self, dlib, hog, predictor, image, small, *args, **kwargs)

    monkeypatch.setattr(L.DlibDetector, "_detect", spy)
    (found,) = L.DlibDetector().detect(turned)
    assert found.score >= L.QUICK_THRESHOLD
    # the quick copies, and the face's own upright copy (it is tilted)
    assert L.DETECT_SIDE not in sides and set(sides) <= {L.QUICK_SIDE, L.REGION_SIDE}
    sides.clear()
    canvas = np.full((2000, 2000, 3), 128, np.uint8)
    canvas[800:1160, 900:1260] = cv2.resize(pixels, (360, 360))
    assert L.DlibDetector().detect(canvas)
    assert sides == [L.QUICK_SIDE] * (1 + len(L.TURNS)) + [L.DETECT_SIDE]  # thorough pass last


def test_a_tilted_face_gets_its_landmarks_from_an_upright_copy(monkeypatch):
    """The astronaut turned by 60 degrees: the predictor, trained on upright faces, misplaces
    the landmarks of the face a copy turned by 20 degrees finds (an NME of about 0.3); found
    again on the face turned upright they are where the upright photo's landmarks go under
    the same turn. An upright face is left as the search found it."""
    import cv2

    from shapemetric.data import ASTRONAUT
    from shapemetric.face import landmarks as L

    pixels = read_image(ASTRONAUT).pixels
    detector = L.DlibDetector()
    (upright,) = detector.detect(pixels)
    h, w = pixels.shape[:2]
    turn = cv2.getRotationMatrix2D((w / 2, h / 2), -60, 1.0)
    turned = cv2.warpAffine(pixels, turn, (w, h), borderMode=cv2.BORDER_REPLICATE)
    expected = upright.landmarks @ turn[:, :2].T + turn[:, 2]
    inter_ocular = np.linalg.norm(expected[36] - expected[45])

    def error(face):
        return np.linalg.norm(face.landmarks - expected, axis=1).mean() / inter_ocular

    (found,) = detector.detect(turned)
    monkeypatch.setattr(L, "UPRIGHT_PASSES", 0)
    (as_searched,) = detector.detect(turned)
    (untouched,) = detector.detect(pixels)
    assert error(found) < 0.03 and error(as_searched) > 0.1
    np.testing.assert_array_equal(untouched.landmarks, upright.landmarks)


def _run_python(code: str):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)


def test_loading_the_landmark_model_imports_neither_the_models_package_nor_pkg_resources():
    """dlib's model file is found without running face_recognition_models' __init__, which
    imports the deprecated pkg_resources (about 50 ms of every photo's run); it is the file
    that package names."""
    pytest.importorskip("dlib")
    pytest.importorskip("face_recognition_models")
    done = _run_python(
        "import sys\n"
        "from shapemetric.face.landmarks import load_detector\n"
        "assert load_detector() > 0\n"
        "print(sorted({'face_recognition_models', 'pkg_resources'} & set(sys.modules)))\n"
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
    assert "pkg_resources" not in done.stderr  # no deprecation warning either


def test_a_missing_landmark_model_package_says_how_to_install_it():
    pytest.importorskip("dlib")
    done = _run_python(
        "import sys\n"
        "sys.modules['face_recognition_models'] = None  # as if not installed\n"
        "from shapemetric.face.landmarks import load_detector\n"
        "try:\n"
        "    load_detector()\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    assert done.returncode == 0, done.stderr
    assert "face_recognition_models" in done.stdout and "pip install" in done.stdout
