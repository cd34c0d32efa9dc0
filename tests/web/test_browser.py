"""The web app end to end: uvicorn in a thread, the page driven in headless Chromium.

Playwright never downloads a browser here: it drives the system's Chromium (Debian package
``chromium``), and the tests skip when that is missing.
"""

from __future__ import annotations

import io
import re
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("multipart")
uvicorn = pytest.importorskip("uvicorn")
sync_api = pytest.importorskip("playwright.sync_api")
Image = pytest.importorskip("PIL.Image")

from shapemetric.errors import InvalidInputError  # noqa: E402
from shapemetric.face.parts import PARTS, part_weights  # noqa: E402
from shapemetric.web import create_app  # noqa: E402
from shapemetric.web.limits import session_bytes  # noqa: E402

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
FACES = Path("/work/shared/data/faces")
REAL_PHOTO = FACES / "helen_test" / "297461011_1.jpg"  # 921 x 1199, one face
TIMEOUT_MS = 15_000

# Mean brightness of the <img> with this id, drawn on a canvas (blob and same-origin URLs only).
MEAN_OF_IMAGE = """(id) => {
    const img = document.getElementById(id);
    const canvas = document.createElement("canvas");
    canvas.width = img.naturalWidth;
    canvas.height = img.naturalHeight;
    const context = canvas.getContext("2d");
    context.drawImage(img, 0, 0);
    const data = context.getImageData(0, 0, canvas.width, canvas.height).data;
    let sum = 0;
    for (let i = 0; i < data.length; i += 4) sum += data[i] + data[i + 1] + data[i + 2];
    return sum / (3 * canvas.width * canvas.height);
}"""


class BrightnessSession:
    """Fake session: the photo scaled by the mean per-landmark weight; no face if all black."""

    def __init__(self, photo, prior) -> None:
        if not photo.pixels.any():
            raise InvalidInputError("no face found")
        self.photo = photo
        self.faces = [type("Face", (), {"box": (0.0, 0.0, 8.0, 8.0)})()]
        self.timings = {"detect": 0.0}

    def render(self, weights):
        scale = part_weights(weights).mean()
        return np.round(self.photo.pixels * scale).astype(np.uint8)


def png(pixels: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


@contextmanager
def running(app) -> Iterator[str]:
    """Serve `app` on a free local port in a background thread; yields its base URL."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        sock.close()


@pytest.fixture(scope="module")
def chromium():
    """Playwright (one per module: its sync API runs one at a time) and the system Chromium."""
    executable = shutil.which("chromium")
    if executable is None:
        pytest.skip("no system Chromium (`chromium` not on PATH; apt-get install chromium)")
    with sync_api.sync_playwright() as playwright:
        yield playwright, executable


@pytest.fixture(scope="module")
def browser_context(chromium, tmp_path_factory):
    playwright, executable = chromium
    context = playwright.chromium.launch_persistent_context(
        str(tmp_path_factory.mktemp("chromium-profile")),
        executable_path=executable,
        args=CHROMIUM_ARGS,
        headless=True,
        accept_downloads=True,
    )
    context.set_default_timeout(TIMEOUT_MS)
    try:
        yield context
    finally:
        context.close()


@pytest.fixture
def page(browser_context):
    page = browser_context.new_page()
    yield page
    page.close()


def wait_for_render(page, part: str, value: float, size: str = "full") -> None:
    """Wait until the displayed result was rendered with this weight for this part, at full
    resolution (or as a "preview")."""
    page.wait_for_function(
        "([part, value, size]) => { const img = document.getElementById('result');"
        " const w = img.dataset.weights;"
        " return w !== undefined && JSON.parse(w)[part] === value && img.dataset.size === size; }",
        arg=[part, value, size],
    )


def test_upload_sliders_toggle_download(page, tmp_path):
    rng = np.random.default_rng(1)
    pixels = rng.integers(100, 240, size=(48, 64, 3), dtype=np.uint8)
    app = create_app(object(), session_factory=BrightnessSession)
    with running(app) as url:
        page.goto(url)
        expect = sync_api.expect
        expect(page.get_by_label("Jawline")).to_be_disabled()
        page.get_by_label("Photo").set_input_files(
            {"name": "face.png", "mimeType": "image/png", "buffer": png(pixels)}
        )
        wait_for_render(page, "jawline", 1)
        expect(page.locator("#result")).to_be_visible()
        expect(page.locator("#status")).to_contain_text("1 face found in a 64 × 48 photo")
        full = page.evaluate(MEAN_OF_IMAGE, "result")
        assert full == pytest.approx(pixels.mean(), abs=0.5)

        page.get_by_label("All parts").fill("0.5")
        wait_for_render(page, "inner_lip", 0.5)
        assert page.evaluate(MEAN_OF_IMAGE, "result") == pytest.approx(full / 2, abs=1)
        page.get_by_label("Jawline").fill("0")
        wait_for_render(page, "jawline", 0)
        expected = np.round(pixels * (51 * 0.5 / 68)).astype(np.uint8)  # 17 of 68 landmarks at 0
        assert page.evaluate(MEAN_OF_IMAGE, "result") == pytest.approx(expected.mean(), abs=0.5)
        expect(page.locator("#weight-jawline-value")).to_have_text("0.00")

        toggle = page.locator("#toggle")
        expect(toggle).to_have_accessible_name("Show before")
        toggle.click()
        expect(page.locator("#original")).to_be_visible()
        expect(page.locator("#result")).to_be_hidden()
        expect(toggle).to_have_attribute("aria-pressed", "true")
        assert page.evaluate(MEAN_OF_IMAGE, "original") == pytest.approx(pixels.mean(), abs=0.5)
        page.get_by_role("button", name="Show after").click()
        expect(page.locator("#result")).to_be_visible()
        expect(page.locator("#original")).to_be_hidden()

        with page.expect_download() as info:
            page.get_by_role("link", name="Download result").click()
        download = info.value
        assert download.suggested_filename == "beautified.png"
        target = tmp_path / "download.png"
        download.save_as(target)
        np.testing.assert_array_equal(np.asarray(Image.open(target).convert("RGB")), expected)


def test_api_errors_reach_the_status_line(page):
    app = create_app(object(), session_factory=BrightnessSession, max_upload_bytes=5_000)
    black = png(np.zeros((8, 8, 3), np.uint8))
    cases = [
        ({"name": "notes.txt", "mimeType": "text/plain", "buffer": b"hello"}, "not an image"),
        ({"name": "night.png", "mimeType": "image/png", "buffer": black}, "no face found"),
        (
            {"name": "big.png", "mimeType": "image/png", "buffer": b"\x89PNG" + bytes(6_000)},
            "upload too large",
        ),
    ]
    with running(app) as url:
        page.goto(url)
        for upload, message in cases:
            page.get_by_label("Photo").set_input_files(upload)
            status = page.locator("#status")
            sync_api.expect(status).to_contain_text(message)
            sync_api.expect(status).to_have_class("error")
            sync_api.expect(page.get_by_label("Jawline")).to_be_disabled()


def test_a_full_server_says_so_on_the_page(page):
    httpx = pytest.importorskip("httpx")
    photo = png(np.full((48, 64, 3), 120, np.uint8))
    # room for one session of this photo, and for the upload of one more
    app = create_app(
        object(),
        session_factory=BrightnessSession,
        max_session_bytes=session_bytes(64, 48) + len(photo),
    )
    with running(app) as url:
        other_user = httpx.post(f"{url}/api/sessions", files={"photo": ("a.png", photo)})
        assert other_user.status_code == 201
        page.goto(url)
        page.get_by_label("Photo").set_input_files(
            {"name": "face.png", "mimeType": "image/png", "buffer": photo}
        )
        status = page.locator("#status")
        sync_api.expect(status).to_contain_text("the server is full")
        sync_api.expect(status).to_contain_text("try again in about 10 minutes")
        sync_api.expect(status).to_have_class("error")
        sync_api.expect(page.get_by_label("Jawline")).to_be_disabled()
        sync_api.expect(page.locator("#waiting")).to_be_hidden()


class HeldSession(BrightnessSession):
    """Renders only once `release` is set."""

    release = threading.Event()

    def render(self, weights):
        assert self.release.wait(TIMEOUT_MS / 1000), "the test never released the render"
        return super().render(weights)


def test_the_page_shows_that_it_is_waiting(page):
    pixels = np.full((48, 64, 3), 120, np.uint8)
    app = create_app(object(), session_factory=HeldSession)
    HeldSession.release.clear()
    with running(app) as url:
        try:
            page.goto(url)
            page.get_by_label("Photo").set_input_files(
                {"name": "face.png", "mimeType": "image/png", "buffer": png(pixels)}
            )
            sync_api.expect(page.locator("#status")).to_have_text("Waiting for the server…")
            sync_api.expect(page.locator("#waiting")).to_be_visible()
            sync_api.expect(page.locator("#result")).to_be_hidden()
        finally:
            HeldSession.release.set()
        wait_for_render(page, "jawline", 1)
        sync_api.expect(page.locator("#waiting")).to_be_hidden()
        sync_api.expect(page.locator("#status")).to_contain_text("1 face found")


@pytest.fixture(scope="module")
def real_prior():
    prior_dir = FACES / "300w_prior"
    if not prior_dir.is_dir() or not REAL_PHOTO.is_file():
        pytest.skip(f"face data not found ({prior_dir}, {REAL_PHOTO})")
    for module in ("dlib", "face_recognition_models", "cv2"):
        pytest.importorskip(module, reason=f"the real FaceSession needs {module} (face extra)")
    from shapemetric.face import build_prior, read_pts

    files = sorted(prior_dir.rglob("*.pts"))
    return build_prior([read_pts(f) for f in files], source="300-W (test)")


def test_real_face_session(page, real_prior):
    from shapemetric.face.image_io import read_image
    from shapemetric.face.session import FaceSession

    original = read_image(REAL_PHOTO).pixels.astype(np.float64)
    app = create_app(real_prior, session_factory=FaceSession)
    with running(app) as url:
        page.goto(url)
        page.get_by_label("Photo").set_input_files(str(REAL_PHOTO))
        wait_for_render(page, "jawline", 1)
        sync_api.expect(page.locator("#status")).to_contain_text("1 face found")
        beautified = download(page)
        page.get_by_label("All parts").fill("0")
        wait_for_render(page, "jawline", 0)
        untouched = download(page)
    # Weight 0 everywhere keeps the photo (up to JPEG re-encoding); weight 1 moves the face.
    assert untouched.shape == beautified.shape == original.shape
    assert np.abs(untouched - original).mean() < 2.0
    assert np.abs(beautified - untouched).mean() > 0.5


def download(page) -> np.ndarray:
    """The pixels behind the page's download link."""
    with page.expect_download() as info:
        page.get_by_role("link", name="Download result").click()
    return np.asarray(Image.open(info.value.path()).convert("RGB"), dtype=np.float64)


def two_astronauts() -> np.ndarray:
    """The bundled astronaut's head twice, side by side: (300, 1024, 3) uint8, two faces."""
    from importlib.resources import files

    photo = Image.open(files("shapemetric.data") / "astronaut.jpg").convert("RGB")
    head = np.asarray(photo)[:300]
    return np.concatenate([head, head], axis=1)


def wait_for_faces(page, weights: list[dict]) -> None:
    """Wait until the displayed result was rendered, at full resolution, with these weights
    for each face (the per-face form, `{"faces": [{"weights": ...}, ...]}`)."""
    page.wait_for_function(
        "(faces) => { const img = document.getElementById('result');"
        " const w = img.dataset.weights;"
        " return w !== undefined && img.dataset.size === 'full'"
        " && w === JSON.stringify({ faces: faces.map((f) => ({ weights: f })) }); }",
        arg=weights,
    )


def test_each_face_of_a_photo_has_its_own_sliders(page, bundled_prior):
    """Two faces: the sliders set both, or the one picked on the photo or in the list; a face
    kept at 0 stays pixel for pixel while the other is beautified; Reset resets the face
    picked; the download is what is shown."""
    from shapemetric.face.session import FaceSession

    pixels = two_astronauts()
    app = create_app(bundled_prior, session_factory=FaceSession)
    expect = sync_api.expect
    with running(app) as url:
        page.goto(url)
        picker = page.get_by_label("Face", exact=True)
        expect(page.locator("#face-picker")).to_be_hidden()
        with page.expect_response(re.compile(r"/api/sessions$")) as created:
            page.get_by_label("Photo").set_input_files(
                {"name": "two.png", "mimeType": "image/png", "buffer": png(pixels)}
            )
        boxes = [face["box"] for face in created.value.json()["faces"]]
        assert len(boxes) == 2
        wait_for_render(page, "jawline", 1)
        expect(page.locator("#status")).to_contain_text("2 faces found in a 1024 × 300 photo")
        expect(picker).to_be_visible()
        expect(picker).to_have_value("all")
        expect(page.locator(".face-box")).to_have_count(2)
        page.get_by_label("All parts").fill("0")  # every face
        wait_for_render(page, "jawline", 0)
        np.testing.assert_array_equal(download(page), pixels)

        # the second face, picked on the photo: its sliders alone
        second = page.get_by_role("button", name="Face 2", exact=True)
        second.click()
        expect(picker).to_have_value("1")
        expect(second).to_have_attribute("aria-pressed", "true")
        expect(page.get_by_role("button", name="Face 1", exact=True)).to_have_attribute(
            "aria-pressed", "false"
        )
        page.get_by_label("All parts").fill("1")
        off, on = dict.fromkeys(PARTS, 0), dict.fromkeys(PARTS, 1)
        wait_for_faces(page, [off, on])
        result = download(page)
        first_half = slice(0, 512) if boxes[0][0] < boxes[1][0] else slice(512, 1024)
        second_half = slice(512, 1024) if first_half.start == 0 else slice(0, 512)
        # the first face's side of the photo is untouched, the second face's changed
        np.testing.assert_array_equal(result[:, first_half], pixels[:, first_half])
        x0, y0, x1, y1 = np.round(boxes[1]).astype(int)
        assert np.abs(result - pixels)[y0:y1, x0:x1].mean() > 1.0
        assert np.abs(result - pixels)[:, second_half].max() > 20

        # the list picks the first face: its sliders are still at 0
        picker.select_option("Face 1")
        expect(page.locator("#weight-jawline-value")).to_have_text("0.00")
        expect(page.get_by_role("button", name="Face 1", exact=True)).to_have_attribute(
            "aria-pressed", "true"
        )
        picker.select_option("All faces")  # the faces differ: the sliders say so
        expect(page.locator("#weight-jawline-value")).to_have_text("mixed")
        expect(page.locator("#weight-all-value")).to_have_text("mixed")

        # Reset resets the face picked only
        second.click()
        page.get_by_label("Jawline").fill("0.5")
        wait_for_faces(page, [off, {**on, "jawline": 0.5}])
        page.get_by_role("button", name="Reset face 2").click()
        wait_for_faces(page, [off, on])
        np.testing.assert_array_equal(download(page), result)
        second.click()  # again: back to every face
        expect(picker).to_have_value("all")
        page.get_by_role("button", name="Reset", exact=True).click()
        wait_for_render(page, "jawline", 1)
        beautified = download(page)
        assert np.abs(beautified - pixels)[:, first_half].max() > 20


class PreviewSession(BrightnessSession):
    """Its preview is the render at a quarter of the size; counts previews and renders."""

    calls: list[str] = []

    def preview(self, weights, side=1024):
        self.calls.append("preview")
        return super().render(weights)[::4, ::4]

    def render(self, weights):
        self.calls.append("render")
        return super().render(weights)


# Move a slider without letting it go: 'input' events only ('change' comes on release).
MOVE_SLIDER = """([id, value]) => {
    const input = document.getElementById(id);
    input.value = value;
    input.dispatchEvent(new Event("input", { bubbles: true }));
}"""
RELEASE_SLIDER = """(id) => document.getElementById(id).dispatchEvent(new Event("change",
    { bubbles: true }))"""


def test_a_moving_slider_shows_previews_and_its_release_the_full_photo(page):
    pixels = np.full((96, 128, 3), 200, np.uint8)
    app = create_app(object(), session_factory=PreviewSession)
    PreviewSession.calls.clear()
    with running(app) as url:
        page.goto(url)
        page.get_by_label("Photo").set_input_files(
            {"name": "face.png", "mimeType": "image/png", "buffer": png(pixels)}
        )
        wait_for_render(page, "jawline", 1)
        assert PreviewSession.calls == ["render"]  # an upload shows the full photo
        link = page.get_by_role("link", name="Download result")
        sync_api.expect(link).to_have_attribute("aria-disabled", "false")

        page.evaluate(MOVE_SLIDER, ["weight-jawline", "0.5"])
        wait_for_render(page, "jawline", 0.5, size="preview")
        assert page.evaluate("document.getElementById('result').naturalWidth") == 32
        box = page.locator("#result").bounding_box()
        assert box["width"] == pytest.approx(128, abs=1)  # shown at the photo's size
        sync_api.expect(link).to_have_attribute("aria-disabled", "true")  # not the download
        assert PreviewSession.calls[1:] == ["preview"]

        page.evaluate(RELEASE_SLIDER, "weight-jawline")
        wait_for_render(page, "jawline", 0.5)
        assert page.evaluate("document.getElementById('result').naturalWidth") == 128
        sync_api.expect(link).to_have_attribute("aria-disabled", "false")
        assert PreviewSession.calls[1:] == ["preview", "render"]
        expected = np.round(pixels * ((68 - 17 * 0.5) / 68)).astype(np.uint8)
        np.testing.assert_array_equal(download(page), expected)


# ---- camera mode: Chromium's fake camera plays a Y4M file made from the astronaut ----

CAMERA_SIZE = (640, 480)


def astronaut_frame() -> np.ndarray:
    """The bundled astronaut photo letterboxed into 640 x 480, (480, 640, 3) uint8 RGB."""
    from importlib.resources import files

    photo = np.asarray(
        Image.open(files("shapemetric.data") / "astronaut.jpg").convert("RGB").resize((480, 480))
    )
    frame = np.zeros((480, 640, 3), np.uint8)
    frame[:, 80:560] = photo
    return frame


def write_y4m(path: Path, rgb: np.ndarray, frames: int = 30, rate: int = 30) -> None:
    """A YUV4MPEG2 file (4:2:0, BT.601 limited range, as Chromium reads it) of one picture
    repeated."""
    rgb = rgb.astype(np.float64) / 255
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    luma = 0.299 * r + 0.587 * g + 0.114 * b
    y = 16 + 219 * luma
    u = 128 + 224 * (b - luma) / 1.772
    v = 128 + 224 * (r - luma) / 1.402

    def plane(values, step=1):
        if step == 2:  # 2 x 2 averages
            values = values.reshape(values.shape[0] // 2, 2, values.shape[1] // 2, 2).mean((1, 3))
        return np.clip(np.round(values), 0, 255).astype(np.uint8).tobytes()

    height, width = rgb.shape[:2]
    body = b"FRAME\n" + plane(y) + plane(u, 2) + plane(v, 2)
    header = f"YUV4MPEG2 W{width} H{height} F{rate}:1 Ip A1:1 C420jpeg\n".encode()
    path.write_bytes(header + body * frames)


@pytest.fixture(scope="module")
def camera_context(chromium, tmp_path_factory):
    """Chromium with a fake camera showing the astronaut, the camera allowed."""
    playwright, executable = chromium
    pytest.importorskip("websockets", reason="uvicorn serves WebSockets with websockets")
    folder = tmp_path_factory.mktemp("camera")
    video = folder / "astronaut.y4m"
    write_y4m(video, astronaut_frame())
    args = [
        *CHROMIUM_ARGS,
        "--use-fake-device-for-media-stream",
        "--use-fake-ui-for-media-stream",
        f"--use-file-for-fake-video-capture={video}",
    ]
    context = playwright.chromium.launch_persistent_context(
        str(folder / "profile"), executable_path=executable, args=args, headless=True
    )
    context.set_default_timeout(TIMEOUT_MS)
    try:
        yield context
    finally:
        context.close()


@pytest.fixture
def camera_page(camera_context):
    page = camera_context.new_page()
    yield page
    page.close()


# The <img> with this id as PNG bytes (base64), drawn on a canvas.
PNG_OF_IMAGE = """(id) => {
    const img = document.getElementById(id);
    const canvas = document.createElement("canvas");
    canvas.width = img.naturalWidth;
    canvas.height = img.naturalHeight;
    canvas.getContext("2d").drawImage(img, 0, 0);
    return canvas.toDataURL("image/png").split(",")[1];
}"""


#: the camera result as PNG once a frame newer than ``after`` with these weights is shown and
#: loaded; checked and read in one step, since the next frame may replace the image between two
CAMERA_FRAME_WITH = (
    "([weights, after]) => { const img = document.getElementById('camera-result');"
    " if (!(Number(img.dataset.frames) > after"
    " && img.dataset.weights === JSON.stringify(weights)"
    " && img.complete && img.naturalWidth > 0)) return false;"
    f" return ({PNG_OF_IMAGE})('camera-result'); }}"
)


def camera_frame_with(page, weights: dict) -> np.ndarray:
    """The next camera frame shown that was beautified with these weights."""
    import base64

    shown = page.wait_for_function(
        CAMERA_FRAME_WITH,
        arg=[weights, int(page.locator("#camera-result").get_attribute("data-frames") or 0)],
    )
    data = base64.b64decode(shown.json_value())
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=np.float64)


@pytest.fixture(scope="module")
def bundled_prior():
    for module in ("dlib", "face_recognition_models", "cv2"):
        pytest.importorskip(module, reason=f"the camera's face tracker needs {module}")
    from shapemetric import models
    from shapemetric.face.prior import FacePrior

    return FacePrior.load(models.bundled(models.DEFAULTS["face"]) / "prior.npz")


def test_camera_mode_beautifies_the_live_camera(camera_page, bundled_prior):
    from shapemetric.face.landmarks import DlibDetector

    page = camera_page
    frame = astronaut_frame()
    # dlib also takes the mission patch and the name tag for faces: the largest is the face
    boxes = [np.round(f.box).astype(int) for f in DlibDetector().detect(frame)]
    x0, y0, x1, y1 = max(boxes, key=lambda b: (b[2] - b[0]) * (b[3] - b[1]))
    app = create_app(bundled_prior, session_factory=BrightnessSession)
    with running(app) as url:
        page.goto(url)
        page.get_by_role("button", name="Use the camera").click()
        sync_api.expect(page.get_by_role("button", name="Stop the camera")).to_have_attribute(
            "aria-pressed", "true"
        )
        sync_api.expect(page.get_by_label("Jawline")).to_be_enabled()
        # the page sends its sliders' weights when the connection opens
        beautified = camera_frame_with(page, dict.fromkeys(PARTS, 1))
        sync_api.expect(page.locator("#camera-result")).to_be_visible()
        sync_api.expect(page.locator("#status")).to_contain_text("frames/s, 1 face")
        page.get_by_label("All parts").fill("0")  # the sliders apply live
        untouched = camera_frame_with(page, dict.fromkeys(PARTS, 0))
        page.get_by_label("All parts").fill("1")
        again = camera_frame_with(page, dict.fromkeys(PARTS, 1))  # the same face's target

        page.get_by_role("button", name="Stop the camera").click()
        sync_api.expect(page.locator("#camera-result")).to_be_hidden()
        sync_api.expect(page.locator("#status")).to_contain_text("Camera stopped")
        until_closed = time.monotonic() + 10
        while app.state.cameras and time.monotonic() < until_closed:
            time.sleep(0.02)
        assert not app.state.cameras  # its place is given back

    assert beautified.shape == untouched.shape == frame.shape
    # weights 0: the camera's frame (after the fake camera's YUV and two JPEG encodings)
    assert np.abs(untouched - frame).mean() < 4.0
    inside = (slice(y0, y1), slice(x0, x1))
    change = np.abs(beautified - untouched)
    assert change[inside].mean() > 1.0  # the face is reshaped
    outside = np.ones(frame.shape[:2], bool)
    for bx0, by0, bx1, by1 in boxes:  # away from every face found
        w, h = bx1 - bx0, by1 - by0
        outside[max(0, by0 - h) : by1 + h, max(0, bx0 - w) : bx1 + w] = False
    assert outside.mean() > 0.3
    assert change[outside].mean() < 0.5  # nothing changes far from them
    assert np.abs(again - beautified)[inside].mean() < change[inside].mean() / 2


def test_a_refused_camera_says_why_on_the_page(camera_page):
    app = create_app(object(), session_factory=BrightnessSession, max_cameras=0)
    with running(app) as url:
        camera_page.goto(url)
        camera_page.get_by_role("button", name="Use the camera").click()
        status = camera_page.locator("#status")
        sync_api.expect(status).to_have_text(
            "Camera stopped: camera mode is turned off on this server"
        )
        sync_api.expect(status).to_have_class("error")
        sync_api.expect(camera_page.get_by_role("button", name="Use the camera")).to_be_visible()
        sync_api.expect(camera_page.get_by_label("Jawline")).to_be_disabled()


class Identity:
    """A camera beautifier that changes nothing."""

    def __init__(self, prior) -> None:
        self.weights = None

    def set_weights(self, weights) -> None:
        self.weights = weights

    def process(self, pixels, t):
        return type("Result", (), {"pixels": pixels, "faces": (), "reshaped": False})


def test_camera_frames_flow_when_the_browser_does_not_report_new_ones(camera_page):
    """Frames flow without new-frame callbacks (a browser may give none for a video that is
    not shown); Reset reaches the camera; a snapshot saves the frame shown."""
    camera_page.add_init_script(
        "HTMLVideoElement.prototype.requestVideoFrameCallback = function () { return 0; };"
    )
    app = create_app(object(), session_factory=BrightnessSession, camera_factory=Identity)
    with running(app) as url:
        camera_page.goto(url)
        camera_page.get_by_role("button", name="Use the camera").click()
        camera_page.wait_for_function(
            "() => Number(document.getElementById('camera-result').dataset.frames) >= 3"
        )
        sync_api.expect(camera_page.locator("#status")).to_contain_text("no face in view")
        camera_page.get_by_label("All parts").fill("0")
        camera_frame_with(camera_page, dict.fromkeys(PARTS, 0))
        camera_page.get_by_role("button", name="Reset").click()  # sent to the camera too
        camera_frame_with(camera_page, dict.fromkeys(PARTS, 1))
        snapshot = camera_page.get_by_role("button", name="Save snapshot")
        sync_api.expect(snapshot).to_be_enabled()  # a frame is shown
        with camera_page.expect_download() as info:
            snapshot.click()
        assert info.value.suggested_filename == "shapemetric-snapshot.jpg"
        with Image.open(info.value.path()) as saved:
            assert saved.format == "JPEG" and saved.size == CAMERA_SIZE
            frame = np.asarray(saved.convert("RGB"), dtype=np.float64)
        assert np.abs(frame - astronaut_frame()).mean() < 4.0  # the frame (Identity: as sent)
        camera_page.get_by_role("button", name="Stop the camera").click()
        sync_api.expect(snapshot).to_be_disabled()


def test_a_failed_upload_leaves_nothing_of_the_previous_photo(page):
    """After a photo with no face, the earlier result is gone: not shown, not downloadable,
    the sliders off, no snapshot without a camera; the page's icon is served; Reset puts every
    slider back to 1."""
    rng = np.random.default_rng(2)
    pixels = rng.integers(100, 240, size=(48, 64, 3), dtype=np.uint8)
    app = create_app(object(), session_factory=BrightnessSession)
    expect = sync_api.expect
    with running(app) as url:
        page.goto(url)
        page.get_by_label("Photo").set_input_files(
            {"name": "face.png", "mimeType": "image/png", "buffer": png(pixels)}
        )
        wait_for_render(page, "jawline", 1)
        page.get_by_label("Jawline").fill("0")
        wait_for_render(page, "jawline", 0)
        page.get_by_role("button", name="Reset").click()
        wait_for_render(page, "jawline", 1)
        expect(page.locator("#weight-jawline-value")).to_have_text("1.00")
        expect(page.get_by_role("link", name="Download result")).to_have_attribute(
            "href", re.compile("blob:")
        )
        black = png(np.zeros((8, 8, 3), np.uint8))
        page.get_by_label("Photo").set_input_files(
            {"name": "night.png", "mimeType": "image/png", "buffer": black}
        )
        expect(page.locator("#status")).to_contain_text("no face found")
        expect(page.locator("#result")).to_be_hidden()
        expect(page.locator("#original")).to_be_hidden()
        link = page.locator("#download")  # without an address it is no longer a link at all
        expect(link).to_have_attribute("aria-disabled", "true")
        assert link.get_attribute("href") is None
        expect(page.get_by_label("Jawline")).to_be_disabled()
        expect(page.get_by_role("button", name="Reset")).to_be_disabled()
        # no camera, so no frame to save
        expect(page.get_by_role("button", name="Save snapshot")).to_be_disabled()
        icon = page.request.get(url + "/static/favicon.svg")
        assert icon.status == 200 and b"<svg" in icon.body()


def test_mesh_page_upload_view_download(page, tmp_path):
    """The mesh page: the bunny's map computed, shown in the viewer's frame, downloaded."""
    bunny = Path(__file__).resolve().parents[2] / "src" / "shapemetric" / "data" / "bunny.ply"
    app = create_app(object())
    with running(app) as url:
        page.goto(url)
        page.get_by_role("link", name="Saliency of a mesh").click()
        expect = sync_api.expect
        expect(page).to_have_url(f"{url}/meshes")
        expect(page.get_by_label("Method")).to_have_value("ours")
        page.get_by_label("Mesh").set_input_files(str(bunny))
        page.get_by_label("Method").select_option("mc")
        page.get_by_role("button", name="Compute").click()
        expect(page.locator("#status")).to_contain_text("bunny.ply: 1839 vertices, method mc")
        expect(page.locator("#status")).to_contain_text("done in")
        frame = page.frame_locator("#viewer")
        expect(frame.locator("#title")).to_have_text("bunny.ply: mc")  # the viewer's script ran
        expect(frame.locator("canvas")).to_have_count(1)
        with page.expect_download() as info:
            page.get_by_role("link", name="Download values (.npy)").click()
        target = tmp_path / "values.npy"
        info.value.save_as(target)
        assert info.value.suggested_filename == "bunny-saliency.npy"
        from shapemetric.mesh import load_shape
        from shapemetric.saliency import saliency_map

        expected = saliency_map(load_shape(bunny), "mc").values.astype(np.float32)
        np.testing.assert_array_equal(np.load(target), expected)

        page.get_by_label("Mesh").set_input_files(
            {"name": "broken.ply", "mimeType": "application/octet-stream", "buffer": b"junk"}
        )
        page.get_by_role("button", name="Compute").click()
        expect(page.locator("#status")).to_contain_text("broken.ply: not a readable mesh")
        expect(page.locator("#status")).to_have_class("error")
        expect(page.locator("#viewer")).to_be_hidden()
