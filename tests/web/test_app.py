"""The web app's routes, with a fake session (no detector): status codes, limits, traversal,
and the app under load: sessions bounded by memory, idle expiry (a fake clock), the 503 path,
renders ahead of uploads, superseded renders skipped."""

from __future__ import annotations

import asyncio
import io
import json
import struct
import threading
import time
import warnings
import zlib

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("multipart")
Image = pytest.importorskip("PIL.Image")

from shapemetric.errors import InvalidInputError  # noqa: E402
from shapemetric.face.image_io import MAX_PIXELS as LIBRARY_MAX_PIXELS  # noqa: E402
from shapemetric.face.parts import PARTS, part_weights  # noqa: E402
from shapemetric.web import create_app, parse_weights  # noqa: E402
from shapemetric.web.limits import MAX_PIXELS, session_bytes  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # Starlette's notice about httpx vs httpx2
    from starlette.testclient import TestClient


class FakeFace:
    box = (2, 3, 12, 14)


class FakeSession:
    """Renders the photo scaled by the mean per-landmark weight; no face in an all-black photo."""

    def __init__(self, photo, prior) -> None:
        if not photo.pixels.any():
            raise InvalidInputError("no face found")
        self.photo = photo
        self.prior = prior
        self.faces = [FakeFace()]
        self.timings = {"landmarks": 0.5, "mean_shift": 0.25}
        self.calls: list[dict[str, float] | None] = []

    def render(self, weights):
        self.calls.append(weights)
        scale = part_weights(weights).mean()
        return (self.photo.pixels * scale).astype(np.uint8)


PRIOR = object()


def image_bytes(fmt: str = "PNG", size=(16, 12), value: int = 200) -> bytes:
    rng = np.random.default_rng(0)
    pixels = rng.integers(value // 2, value, size=(size[1], size[0], 3), dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format=fmt)
    return buffer.getvalue()


def decode(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


@pytest.fixture
def app():
    return create_app(PRIOR, session_factory=FakeSession, max_upload_bytes=50_000)


@pytest.fixture
def client(app):
    with TestClient(app) as c:
        yield c


def upload(client, data: bytes, name="face.png", content_type="image/png"):
    return client.post("/api/sessions", files={"photo": (name, data, content_type)})


def new_session(client, fmt="PNG") -> dict:
    response = upload(client, image_bytes(fmt))
    assert response.status_code == 201, response.text
    return response.json()


def asgi_get(app, raw_path: bytes) -> int:
    """Status of a GET sent to the ASGI app with exactly this path (clients normalise '..')."""
    messages: list[dict] = []

    async def receive():
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message):
        messages.append(message)

    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "GET",
        "scheme": "http",
        "path": raw_path.decode("latin-1"),
        "raw_path": raw_path,
        "query_string": b"",
        "root_path": "",
        "headers": [(b"host", b"testserver")],
        "server": ("testserver", 80),
        "client": ("127.0.0.1", 1234),
    }
    asyncio.run(app(scope, receive, send))
    return next(m["status"] for m in messages if m["type"] == "http.response.start")


def test_page_and_static_files(client):
    page = client.get("/")
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    assert "/static/app.js" in page.text
    for part in PARTS:  # the page's sliders cover exactly the library's parts
        assert part in client.get("/static/app.js").text
    assert client.get("/static/style.css").status_code == 200
    assert "default-src 'self'" in page.headers["content-security-policy"]
    assert page.headers["x-content-type-options"] == "nosniff"


@pytest.mark.parametrize(
    "path",
    [
        "/static/app.py",
        "/static/%2e%2e/app.py",
        "/static/..%2fapp.py",
        "/static/%2e%2e%2f__init__.py",
        "/static/%2e%2e/%2e%2e/errors.py",
        "/static//etc/passwd",
        "/static/%2Fetc%2Fpasswd",
        "/static/..%5capp.py",
    ],
)
def test_static_refuses_paths_outside_its_folder(client, path):
    assert client.get(path).status_code == 404


@pytest.mark.parametrize("raw", [b"/static/../app.py", b"/static/../../errors.py"])
def test_static_refuses_literal_dot_dot(app, raw):
    assert asgi_get(app, raw) == 404


def test_upload_answers_metadata(client, app):
    info = new_session(client)
    assert set(info) >= {"id", "width", "height", "faces", "parts"}
    assert (info["width"], info["height"]) == (16, 12)
    assert info["faces"] == [{"box": [2.0, 3.0, 12.0, 14.0]}]
    assert info["parts"] == list(PARTS)
    assert info["format"] == "PNG"
    assert info["timings"] == {"landmarks": 0.5, "mean_shift": 0.25}
    assert len(info["id"]) >= 20
    assert len(app.state.sessions) == 1


def test_upload_too_large_by_content_length(client):
    response = upload(client, b"\x89PNG" + b"0" * 60_000)
    assert response.status_code == 413
    assert "limit is 50,000 bytes" in response.json()["error"]


def test_upload_too_large_while_streaming(client):
    # No Content-Length: a chunked body is counted as it arrives.
    boundary = "b0undary"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="photo"; filename="a.png"\r\n'
        "Content-Type: image/png\r\n\r\n"
    ).encode()

    def chunks():
        yield head
        for _ in range(10):
            yield b"0" * 10_000
        yield f"\r\n--{boundary}--\r\n".encode()

    response = client.post(
        "/api/sessions",
        content=chunks(),
        headers={"content-type": f"multipart/form-data; boundary={boundary}"},
    )
    assert "content-length" not in response.request.headers
    assert response.status_code == 413
    assert "too large" in response.json()["error"]


@pytest.mark.parametrize(
    "data",
    [b"", b"hello, not an image", b"GIF89a", image_bytes()[:60]],
    ids=["empty", "text", "bad-header", "truncated"],
)
def test_upload_not_an_image(client, data):
    response = upload(client, data, name="x.txt", content_type="text/plain")
    assert response.status_code == 415
    message = response.json()["error"]
    assert message and "\n" not in message


def test_upload_without_a_face(client):
    response = upload(client, _black_png())
    assert response.status_code == 422
    assert response.json() == {"error": "no face found"}


def _black_png() -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(buffer, format="PNG")
    return buffer.getvalue()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"data": {"photo": "text, not a file"}},
        {"files": {"picture": ("a.png", image_bytes(), "image/png")}},
        {"content": b"raw", "headers": {"content-type": "image/png"}},
        {"content": b"--x\r\nbroken", "headers": {"content-type": "multipart/form-data"}},
    ],
    ids=["text-field", "wrong-field", "not-multipart", "no-boundary"],
)
def test_upload_malformed_form(client, kwargs):
    response = client.post("/api/sessions", **kwargs)
    assert response.status_code == 400
    assert response.json()["error"]


@pytest.mark.parametrize("fmt", ["PNG", "JPEG", "WEBP"])
def test_image_has_the_uploads_format_and_follows_weights(client, fmt):
    info = new_session(client, fmt)
    full = client.get(f"/api/sessions/{info['id']}/image")
    assert full.status_code == 200
    assert full.headers["content-type"] == f"image/{fmt.lower()}"
    assert full.headers["cache-control"] == "no-store"
    assert Image.open(io.BytesIO(full.content)).format == fmt
    original = client.get(f"/api/sessions/{info['id']}/original")
    assert original.status_code == 200
    assert Image.open(io.BytesIO(original.content)).format == fmt
    half = client.get(
        f"/api/sessions/{info['id']}/image", params={"weights": json.dumps({"all": 0.5})}
    )
    assert half.status_code == 200
    ratio = decode(half.content).mean() / decode(full.content).mean()
    assert ratio == pytest.approx(0.5, abs=0.03)
    assert decode(full.content).shape == (12, 16, 3)


def test_original_is_the_upload(client):
    data = image_bytes("PNG")
    info = upload(client, data).json()
    original = client.get(f"/api/sessions/{info['id']}/original")
    np.testing.assert_array_equal(decode(original.content), decode(data))


def test_weights_reach_the_session(client, app):
    info = new_session(client)
    weights = {"jawline": 0.25, "eyes": 0, "inner_lip": 1}
    response = client.get(
        f"/api/sessions/{info['id']}/image", params={"weights": json.dumps(weights)}
    )
    assert response.status_code == 200
    session = app.state.sessions.get(info["id"]).session
    assert session.calls == [{"jawline": 0.25, "eyes": 0.0, "inner_lip": 1.0}]


@pytest.mark.parametrize(
    "weights, fragment",
    [
        ('{"cheeks": 0.5}', "unknown face part 'cheeks'"),
        ('{"jawline": 1.5}', "must be in [0, 1]"),
        ('{"jawline": -0.1}', "must be in [0, 1]"),
        ('{"jawline": NaN}', "must be in [0, 1]"),
        ('{"jawline": "0.5"}', "must be a number"),
        ('{"jawline": true}', "must be a number"),
        ("[0.5]", "JSON object"),
        ("jawline=0.5", "JSON object"),
    ],
)
def test_bad_weights_are_400(client, app, weights, fragment):
    info = new_session(client)
    response = client.get(f"/api/sessions/{info['id']}/image", params={"weights": weights})
    assert response.status_code == 400
    assert fragment in response.json()["error"]
    assert app.state.sessions.get(info["id"]).session.calls == []


class TwoFaceSession(FakeSession):
    """Two faces: the left half of the photo scaled by the first face's mean weight, the right
    half by the second's."""

    def __init__(self, photo, prior) -> None:
        super().__init__(photo, prior)
        self.faces = [FakeFace(), FakeFace()]

    def render(self, weights):
        self.calls.append(weights)
        per_face = weights if isinstance(weights, list) else [weights, weights]
        out = self.photo.pixels.astype(np.float64)
        half = out.shape[1] // 2
        out[:, :half] *= part_weights(per_face[0]).mean()
        out[:, half:] *= part_weights(per_face[1]).mean()
        return out.astype(np.uint8)


def test_per_face_weights_reach_the_session():
    with TestClient(create_app(PRIOR, session_factory=TwoFaceSession)) as client:
        info = new_session(client)
        assert len(info["faces"]) == 2
        url = f"/api/sessions/{info['id']}/image"
        session = client.app.state.sessions.get(info["id"]).session
        photo = decode(client.get(f"/api/sessions/{info['id']}/original").content)
        per_face = {"faces": [{"weights": {"all": 0}}, {"weights": {"jawline": 0.5}}]}
        response = client.get(url, params={"weights": json.dumps(per_face)})
        assert response.status_code == 200, response.text
        assert session.calls[-1] == [{"all": 0.0}, {"jawline": 0.5}]
        pixels = decode(response.content)
        assert not pixels[:, :8].any()  # the first face kept at 0 (here: black)
        assert np.array_equal(pixels[:, 8:], (photo[:, 8:] * (1 - 17 * 0.5 / 68)).astype(np.uint8))
        # by index, the others taking the top-level weights (every part 1 without them)
        by_index = {"faces": [{"face": 1, "weights": {"all": 0}}], "weights": {"eyes": 0.5}}
        assert client.get(url, params={"weights": json.dumps(by_index)}).status_code == 200
        assert session.calls[-1] == [{"eyes": 0.5}, {"all": 0.0}]
        one = {"faces": [{"face": 0, "weights": {"all": 0}}]}
        assert (
            client.get(url, params={"weights": json.dumps(one), "preview": "1"}).status_code == 200
        )
        assert session.calls[-1] == [{"all": 0.0}, None]
        # the same weights for every face: passed as one mapping, as the old form is
        same = {"faces": [{"weights": {"nose": 0.2}}, {"weights": {"nose": 0.2}}]}
        per_face = client.get(url, params={"weights": json.dumps(same)})
        assert session.calls[-1] == {"nose": 0.2}
        old = client.get(url, params={"weights": json.dumps({"nose": 0.2})})
        assert session.calls[-1] == {"nose": 0.2}
        assert per_face.status_code == old.status_code == 200
        assert per_face.content == old.content


@pytest.mark.parametrize(
    "weights, message",
    [
        (
            {"faces": [{"face": 2, "weights": {"all": 0}}]},
            "no face 2: the photo has 2 faces (indices 0-1)",
        ),
        ({"faces": [{}, {}, {"weights": {}}]}, "no face 2: the photo has 2 faces (indices 0-1)"),
        ({"faces": [{"face": -1}]}, "no face -1: the photo has 2 faces (indices 0-1)"),
        ({"faces": [{"face": "1"}]}, "a face index must be a whole number, got '1'"),
        ({"faces": [{"face": 1}, {}]}, "face 1 is given twice"),
        ({"faces": [{}, {"weights": {"ears": 1}}]}, "face 1: unknown face part 'ears'"),
        ({"faces": [{"weights": [1]}]}, "face 0: weights must be a JSON object"),
        ({"faces": {"0": {}}}, "faces must be a list"),
        ({"faces": [0.5]}, "each entry of faces must be"),
        ({"faces": [{"face": 0, "weight": {}}]}, "each entry of faces must be"),
        ({"faces": [], "extra": 1}, "unknown key 'extra' in per-face weights"),
        ({"faces": [], "weights": {"all": 2}}, "must be in [0, 1]"),
    ],
)
def test_bad_per_face_weights_are_400_with_one_line(weights, message):
    with TestClient(create_app(PRIOR, session_factory=TwoFaceSession)) as client:
        info = new_session(client)
        response = client.get(
            f"/api/sessions/{info['id']}/image", params={"weights": json.dumps(weights)}
        )
        assert response.status_code == 400
        body = response.json()
        assert set(body) == {"error"} and "\n" not in body["error"]
        assert message in body["error"]
        assert client.app.state.sessions.get(info["id"]).session.calls == []


def test_a_face_index_beyond_a_one_face_photo_is_400(client, app):
    info = new_session(client)
    weights = {"faces": [{"face": 1, "weights": {"all": 0}}]}
    response = client.get(
        f"/api/sessions/{info['id']}/image", params={"weights": json.dumps(weights)}
    )
    assert response.status_code == 400
    assert response.json() == {"error": "no face 1: the photo has 1 face (index 0)"}


class RefusingSession(FakeSession):
    def render(self, weights):
        raise InvalidInputError("target metric too far from the face's")


def test_render_refusal_is_422():
    with TestClient(create_app(PRIOR, session_factory=RefusingSession)) as client:
        info = new_session(client)
        response = client.get(f"/api/sessions/{info['id']}/image")
    assert response.status_code == 422
    assert response.json() == {"error": "target metric too far from the face's"}


def test_parse_weights():
    assert parse_weights(None) is None
    assert parse_weights("") is None
    assert parse_weights('{"all": 0, "eyes": 1}') == {"all": 0.0, "eyes": 1.0}
    with pytest.raises(InvalidInputError, match="unknown face part"):
        parse_weights('{"ears": 1}')


@pytest.mark.parametrize("route", ["image", "original"])
def test_unknown_session_is_404(client, route):
    response = client.get(f"/api/sessions/not-a-session/{route}")
    assert response.status_code == 404
    assert "upload the photo again" in response.json()["error"]


def test_wrong_methods(client):
    assert client.get("/api/sessions").status_code == 405
    assert client.post("/").status_code == 405


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"max_upload_bytes": 0}, "max_upload_bytes"),
        ({"max_pixels": 0}, "max_pixels"),
        ({"max_pixels": LIBRARY_MAX_PIXELS + 1}, "max_pixels"),
        ({"max_session_bytes": 0}, "max_session_bytes"),
        ({"idle_seconds": 0}, "idle_seconds"),
        ({"workers": 0}, "workers"),
    ],
)
def test_create_app_validates_limits(kwargs, name):
    with pytest.raises(InvalidInputError, match=name):
        create_app(PRIOR, session_factory=FakeSession, **kwargs)


def test_import_shapemetric_does_not_import_the_web_stack():
    import subprocess
    import sys

    code = "import shapemetric, sys; print('starlette' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_serve_runs_uvicorn_on_localhost(monkeypatch):
    import uvicorn

    from shapemetric.face import session as session_module

    calls = []
    monkeypatch.setattr(session_module, "FaceSession", FakeSession)
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: calls.append((app, kwargs)))
    from shapemetric.web import serve

    serve(PRIOR, port=8123)
    ((app, kwargs),) = calls
    assert kwargs == {"host": "127.0.0.1", "port": 8123}
    with TestClient(app) as client:
        assert new_session(client)["faces"]


def test_errors_from_starlette_itself_are_json_too():
    from shapemetric.web.app import create_app

    client = TestClient(create_app(prior=None, session_factory=lambda photo, prior: None))
    for method, url, status in (("get", "/nowhere", 404), ("get", "/api/sessions", 405)):
        response = getattr(client, method)(url)
        assert response.status_code == status
        assert "error" in response.json()


# ------------------------------------------------------------------ limits of a photo


def png_header(width: int, height: int) -> bytes:
    """The first bytes of a PNG of this size: enough for its header, not for its pixels."""

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (
            struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b""))


@pytest.mark.parametrize(
    "width, height, size",
    [
        (6000, 5000, "6000 x 5000 = 30 megapixels"),  # over the app's limit, under the library's
        (12000, 12000, "12000 x 12000 = 144 megapixels"),  # over the library's limit too
        (20000, 20000, "400 megapixels"),  # over twice Pillow's own limit
    ],
)
def test_too_many_pixels_is_413_with_the_apps_limit(client, width, height, size):
    response = upload(client, png_header(width, height))
    assert response.status_code == 413
    assert response.json()["error"] == (
        f"photo too large for the app ({size}); the limit is {MAX_PIXELS / 1e6:g} megapixels"
    )


def test_the_pixel_limit_is_the_apps_own():
    app = create_app(PRIOR, session_factory=FakeSession, max_pixels=100)
    with TestClient(app) as client:
        assert upload(client, image_bytes(size=(10, 10))).status_code == 201
        response = upload(client, image_bytes(size=(11, 10)))
    assert response.status_code == 413
    assert "(11 x 10 = 0 megapixels); the limit is 0.0001 megapixels" in response.json()["error"]


def test_a_photo_bigger_than_all_session_memory_is_413():
    app = create_app(PRIOR, session_factory=FakeSession, max_session_bytes=10_000)
    with TestClient(app) as client:
        response = upload(client, image_bytes())
    assert response.status_code == 413
    assert "the server keeps 0 MB for all photos" in response.json()["error"]


# ------------------------------------------------------------------ memory and idle expiry


class FakeClock:
    """A monotonic clock that moves only when told to."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def room_for(n: int, data: bytes, width: int = 16, height: int = 12) -> int:
    """Session memory for n sessions of this photo and the upload of one more (its bytes
    are counted while it is turned into a session)."""
    return n * session_bytes(width, height) + len(data)


def clocked_app(sessions: int, idle_seconds: float):
    """(app, its fake clock, a photo's bytes): room for ``sessions`` sessions of the photo."""
    clock, data = FakeClock(), image_bytes()
    app = create_app(
        PRIOR,
        session_factory=FakeSession,
        max_session_bytes=room_for(sessions, data),
        idle_seconds=idle_seconds,
        clock=clock,
    )
    return app, clock, data


def test_sessions_used_within_the_idle_time_are_never_dropped():
    app, clock, data = clocked_app(sessions=2, idle_seconds=100)
    with TestClient(app) as client:
        first = upload(client, data).json()["id"]
        second = upload(client, data).json()["id"]
        statuses = []
        for _ in range(5):  # first is used every 99 s, far longer than the idle time in all
            clock.now += 99
            assert client.get(f"/api/sessions/{first}/image").status_code == 200
            statuses.append(upload(client, data).status_code)
        assert client.get(f"/api/sessions/{second}/image").status_code == 404
    # room for one more only once the other session has been idle for over 100 s
    assert statuses == [503, 201, 503, 201, 503]
    assert app.state.sessions.get(first) is not None


def test_a_full_server_answers_503_until_an_idle_session_expires():
    app, clock, data = clocked_app(sessions=2, idle_seconds=100)
    with TestClient(app) as client:
        first = upload(client, data).json()["id"]  # used at 1000
        clock.now = 1010.0
        second = upload(client, data).json()["id"]  # used at 1010, then left alone
        clock.now = 1090.0
        assert client.get(f"/api/sessions/{first}/image").status_code == 200
        clock.now = 1105.0
        full = upload(client, data)
        assert full.status_code == 503
        # second is idle for more than 100 s from 1110 on: retry in 6 s, at 1111
        assert full.headers["retry-after"] == "6"
        message = full.json()["error"]
        assert message.startswith("the server is full: ") and "\n" not in message
        assert message.endswith("try again in 6 seconds")
        assert app.state.sessions.get(first) is not None
        assert app.state.sessions.get(second) is not None
        clock.now = 1111.0
        third = upload(client, data)
        assert third.status_code == 201
        assert client.get(f"/api/sessions/{first}/original").status_code == 200
        assert client.get(f"/api/sessions/{third.json()['id']}/image").status_code == 200
        gone = client.get(f"/api/sessions/{second}/image")
    assert gone.status_code == 404
    assert "upload the photo again" in gone.json()["error"]
    assert len(app.state.sessions) == 2


def test_a_full_server_waits_a_whole_idle_time_when_every_session_is_in_use():
    app, clock, data = clocked_app(sessions=1, idle_seconds=600)
    with TestClient(app) as client:
        first = upload(client, data).json()["id"]
        with app.state.sessions.use(first):  # a request of first is being answered
            clock.now += 10_000
            full = upload(client, data)
        assert full.status_code == 503
        assert full.headers["retry-after"] == "601"
        assert full.json()["error"].endswith("try again in about 10 minutes")
        assert app.state.sessions.get(first) is not None


@pytest.mark.parametrize("bad", [_black_png(), b"not an image"], ids=["no-face", "not-an-image"])
def test_failed_uploads_give_their_memory_back(bad):
    data = image_bytes()
    app = create_app(PRIOR, session_factory=FakeSession, max_session_bytes=room_for(1, data))
    with TestClient(app) as client:
        for _ in range(3):
            assert upload(client, bad).status_code in (415, 422)
        assert upload(client, data).status_code == 201
        assert upload(client, data).status_code == 503
    assert len(app.state.sessions) == 1


# ------------------------------------------------------------------ the pool


class Gates:
    """Events a fake session's work waits on, and the order in which that work ran."""

    def __init__(self) -> None:
        self.events: list[str] = []
        self.started = threading.Event()
        self.release = threading.Event()
        self.lock = threading.Lock()

    def note(self, event: str) -> None:
        with self.lock:
            self.events.append(event)

    def hold(self) -> None:
        self.started.set()
        assert self.release.wait(10), "the test never released the gate"


def gated_factory(gates: Gates):
    """Sessions whose construction (for a photo of value 77) or render (weights 'all': 0.1)
    waits for ``gates.release``; every construction and render is noted."""

    class GatedSession(FakeSession):
        def __init__(self, photo, prior) -> None:
            super().__init__(photo, prior)
            gated = int(photo.pixels.max()) == 76
            gates.note("build-gated" if gated else "build")
            if gated:
                gates.hold()

        def render(self, weights):
            gates.note(f"render {json.dumps(weights)}")
            if weights == {"all": 0.1}:
                gates.hold()
            return super().render(weights)

    return GatedSession


def until(condition, what: str) -> None:
    deadline = time.monotonic() + 10
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


class InThread(threading.Thread):
    """One request in a thread of its own; ``response`` once done."""

    def __init__(self, call) -> None:
        super().__init__(daemon=True)
        self.call, self.response = call, None
        self.start()

    def run(self) -> None:
        self.response = self.call()


def render_in_thread(client, session_id: str, weights: dict) -> InThread:
    url = f"/api/sessions/{session_id}/image"
    return InThread(lambda: client.get(url, params={"weights": json.dumps(weights)}))


def test_a_render_superseded_while_waiting_is_skipped():
    gates, clock = Gates(), FakeClock()
    app = create_app(
        PRIOR, session_factory=gated_factory(gates), workers=1, idle_seconds=100, clock=clock
    )
    work = app.state.work
    with TestClient(app) as client:
        try:
            info = new_session(client)
            session = app.state.sessions.get(info["id"]).session
            first = render_in_thread(client, info["id"], {"all": 0.1})  # runs, held at the gate
            assert gates.started.wait(10)
            second = render_in_thread(client, info["id"], {"all": 0.2})  # waits behind first
            until(lambda: work.waiting == 1, "the second render to wait")
            third = render_in_thread(client, info["id"], {"all": 0.3})  # supersedes second
            second.join(10)
            assert second.response is not None, "the superseded render was not answered"
            assert second.response.status_code == 204 and second.response.content == b""
            assert first.is_alive()  # answered while the first render still runs
            clock.now += 1000  # long past the idle time, but in use: kept
            assert app.state.sessions.get(info["id"]) is not None
            gates.release.set()
            first.join(10)
            third.join(10)
        finally:
            gates.release.set()  # never leave a request held
    assert first.response.status_code == third.response.status_code == 200
    assert session.calls == [{"all": 0.1}, {"all": 0.3}]
    assert work.skipped == 1
    ratio = decode(third.response.content).mean() / decode(first.response.content).mean()
    assert ratio == pytest.approx(3, rel=0.05)


def test_renders_go_ahead_of_waiting_uploads():
    gates = Gates()
    app = create_app(PRIOR, session_factory=gated_factory(gates), workers=1)
    work = app.state.work
    with TestClient(app) as client:
        try:
            info = new_session(client)
            gated = InThread(lambda: upload(client, image_bytes(value=77)))
            assert gates.started.wait(10)
            later = InThread(lambda: upload(client, image_bytes()))
            until(lambda: work.waiting == 1, "the second upload to wait")
            render = render_in_thread(client, info["id"], {"all": 0.5})
            until(lambda: work.waiting == 2, "the render to wait")
            gates.release.set()
            for thread in (gated, later, render):
                thread.join(10)
        finally:
            gates.release.set()  # never leave a request held
    assert [t.response.status_code for t in (gated, later, render)] == [201, 201, 200]
    assert gates.events == ["build", "build-gated", 'render {"all": 0.5}', "build"]


def test_a_worker_is_kept_for_renders_while_uploads_run():
    gates = Gates()
    app = create_app(PRIOR, session_factory=gated_factory(gates), workers=2)
    with TestClient(app) as client:
        try:
            info = new_session(client)
            gated = InThread(lambda: upload(client, image_bytes(value=77)))
            assert gates.started.wait(10)
            later = InThread(lambda: upload(client, image_bytes()))
            until(lambda: app.state.work.waiting == 1, "the second upload to wait")
            response = client.get(f"/api/sessions/{info['id']}/image")  # answered meanwhile
            assert response.status_code == 200
            assert gated.is_alive() and later.is_alive()
            gates.release.set()
            gated.join(10)
            later.join(10)
        finally:
            gates.release.set()  # never leave a request held
    assert gated.response.status_code == later.response.status_code == 201


def test_answers_of_work_carry_server_timing(client):
    info = upload(client, image_bytes())
    image = client.get(f"/api/sessions/{info.json()['id']}/image")
    for response in (info, image):
        names = [
            part.split(";")[0].strip() for part in response.headers["server-timing"].split(",")
        ]
        assert names == ["queue", "work"]


# ---- camera mode (WebSocket /api/camera), with a fake beautifier ----


class FakeBeautifier:
    """Frames scaled by the mean per-landmark weight; counts faces as 1 unless a frame is black.

    ``gate``: when set, each frame of value 10 waits for it (the test's release)."""

    def __init__(self, prior, gate: threading.Event | None = None) -> None:
        self.prior = prior
        self.weights = None
        self.gate = gate
        self.seen: list[int] = []  # each frame's pixel value, in the order worked on
        self.times: list[float] = []

    def set_weights(self, weights) -> None:
        part_weights(weights)
        self.weights = weights

    def process(self, pixels, t):
        self.seen.append(int(np.median(pixels)))
        self.times.append(t)
        if self.gate is not None and self.seen[-1] == 10:
            assert self.gate.wait(10), "the test never released the frame"
        scale = part_weights(self.weights).mean()
        out = np.round(pixels * scale).astype(np.uint8)
        face = bool(pixels.any())
        return type("Result", (), {"pixels": out, "faces": (1,) if face else (), "reshaped": face})


def frame_bytes(value: int, size=(64, 48), fmt="JPEG") -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(np.full((size[1], size[0], 3), value, np.uint8)).save(buffer, format=fmt)
    return buffer.getvalue()


def camera_app(gate: threading.Event | None = None, **kwargs):
    """An app with `FakeBeautifier` cameras; the list of those made, one per connection."""
    made: list[FakeBeautifier] = []

    def factory(prior):
        made.append(FakeBeautifier(prior, gate))
        return made[-1]

    app = create_app(PRIOR, session_factory=FakeSession, camera_factory=factory, **kwargs)
    return app, made


def answer(ws) -> tuple[dict, np.ndarray]:
    info = json.loads(ws.receive_text())
    return info, decode(ws.receive_bytes())


def closed(ws) -> tuple[int, str]:
    """The code and reason the server closed the connection with."""
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as info:
        ws.receive_text()
    return info.value.code, info.value.reason


def test_camera_frames_come_back_beautified_and_follow_the_sliders():
    app, made = camera_app()
    with TestClient(app) as client, client.websocket_connect("/api/camera") as ws:
        ws.send_bytes(frame_bytes(200))
        info, pixels = answer(ws)
        assert pixels.shape == (48, 64, 3)
        assert np.abs(pixels.astype(int) - 200).max() <= 2  # all weights 1: the frame itself
        assert info["frame"] == 1 and info["faces"] == 1 and info["reshaped"] is True
        assert info["weights"] is None and info["dropped"] == 0
        ws.send_text(json.dumps({"weights": {"all": 0.5}}))
        ws.send_bytes(frame_bytes(200, fmt="PNG"))
        info, pixels = answer(ws)
        assert info["frame"] == 2 and info["weights"] == {"all": 0.5}
        assert np.abs(pixels.astype(int) - 100).max() <= 2
        ws.send_bytes(frame_bytes(0))
        info, _ = answer(ws)
        assert info["faces"] == 0 and info["reshaped"] is False
    (beautifier,) = made  # one per connection, kept from frame to frame
    assert beautifier.seen == [200, 200, 0]
    assert beautifier.times == sorted(beautifier.times)


def test_camera_connections_beyond_the_limit_are_refused_with_a_reason():
    app, _ = camera_app(max_cameras=1)
    with TestClient(app) as client:
        with client.websocket_connect("/api/camera") as first:
            first.send_bytes(frame_bytes(120))
            answer(first)
            with client.websocket_connect("/api/camera") as second:
                code, reason = closed(second)
            assert code == 1013
            assert reason == (
                "the camera is in use: this server beautifies 1 camera stream at once; "
                "try again later"
            )
            first.send_bytes(frame_bytes(120))  # the first one goes on
            answer(first)
        until(lambda: not app.state.cameras, "the first camera to close")
        with client.websocket_connect("/api/camera") as again:  # its place is free again
            again.send_bytes(frame_bytes(120))
            assert answer(again)[0]["frame"] == 1


def test_camera_mode_can_be_turned_off():
    app, _ = camera_app(max_cameras=0)
    with TestClient(app) as client, client.websocket_connect("/api/camera") as ws:
        assert closed(ws) == (1013, "camera mode is turned off on this server")


@pytest.mark.parametrize(
    "message, code, fragment",
    [
        (b"not an image", 1003, "must be a JPEG, PNG or WebP image"),
        (frame_bytes(9, fmt="BMP"), 1003, "not BMP"),
        (frame_bytes(9, size=(1281, 721)), 1009, "camera frame too large (1281 x 721)"),
        (bytes(2_000_001), 1009, "camera frame too large (2,000,001 bytes)"),
        ("weights", 1007, 'a text message must be {"weights"'),
        (json.dumps({"weights": {"chin": 1}}), 1007, "chin"),
        (json.dumps({"weights": {"all": 2}}), 1007, "[0, 1]"),
        (json.dumps({"weights": {}, "more": 1}), 1007, 'a text message must be {"weights"'),
    ],
)
def test_bad_camera_messages_close_with_a_code_and_one_line(message, code, fragment):
    app, _ = camera_app()
    with TestClient(app) as client, client.websocket_connect("/api/camera") as ws:
        if isinstance(message, bytes):
            ws.send_bytes(message)
        else:
            ws.send_text(message)
        got, reason = closed(ws)
    assert got == code
    assert fragment in reason and "\n" not in reason and len(reason.encode()) <= 123
    assert not app.state.cameras  # its place is given back


def test_the_camera_keeps_only_the_newest_frame_while_it_is_busy():
    gate = threading.Event()
    app, made = camera_app(gate=gate)
    with TestClient(app) as client, client.websocket_connect("/api/camera") as ws:
        try:
            ws.send_bytes(frame_bytes(10))  # held in the beautifier
            until(lambda: made and made[0].seen == [10], "the first frame to be worked on")
            (stream,) = app.state.cameras
            for value in (20, 30, 40):
                ws.send_bytes(frame_bytes(value))
            until(lambda: stream.dropped == 2, "the server to drop the older frames")
            gate.set()
            first, second = answer(ws), answer(ws)
        finally:
            gate.set()
    assert made[0].seen == [10, 40]
    assert [first[0]["frame"], second[0]["frame"]] == [1, 2]
    assert second[0]["dropped"] == 2


def test_camera_frames_leave_a_worker_for_photos():
    """Two workers: camera frames run one at a time, so renders and uploads still run."""
    gate = threading.Event()
    app, made = camera_app(gate=gate, workers=2, max_cameras=2)
    work = app.state.work
    with TestClient(app) as client:
        try:
            with (
                client.websocket_connect("/api/camera") as one,
                client.websocket_connect("/api/camera") as two,
            ):
                one.send_bytes(frame_bytes(10))  # held
                until(lambda: len(made) == 1 and made[0].seen == [10], "one camera frame")
                two.send_bytes(frame_bytes(10))
                until(lambda: work.waiting == 1, "the second camera's frame to wait")
                assert work.running == 1
                info = new_session(client)  # the other worker: an upload, then a render
                assert client.get(f"/api/sessions/{info['id']}/image").status_code == 200
                assert work.waiting == 1 and len(made) == 1  # the second camera still waits
                gate.set()
                assert answer(one)[0]["frame"] == answer(two)[0]["frame"] == 1
        finally:
            gate.set()


def test_create_app_validates_max_cameras():
    for bad in (-1, 1.5, True):
        with pytest.raises(InvalidInputError, match="max_cameras"):
            create_app(PRIOR, session_factory=FakeSession, max_cameras=bad)


# ---- previews (a slider being moved) ----


class PreviewSession(FakeSession):
    """A fake session whose preview is a quarter-size copy."""

    def preview(self, weights, side=1024):
        self.calls.append(("preview", side, weights))
        full = self.render(weights)
        self.calls.pop()
        return full[::4, ::4]


def test_preview_is_the_sessions_preview_and_full_is_the_render():
    app = create_app(PRIOR, session_factory=PreviewSession)
    with TestClient(app) as client:
        response = upload(client, image_bytes(size=(64, 48)))
        info = response.json()
        session = app.state.sessions.get(info["id"]).session
        url = f"/api/sessions/{info['id']}/image"
        weights = json.dumps({"all": 0.5})
        small = client.get(url, params={"weights": weights, "preview": "1"})
        full = client.get(url, params={"weights": weights, "preview": "0"})
        default = client.get(url, params={"weights": weights})
        bad = client.get(url, params={"preview": "yes"})
    assert small.status_code == full.status_code == default.status_code == 200
    assert small.headers["content-type"] == "image/jpeg"  # shown only: quick to encode
    assert full.headers["content-type"] == default.headers["content-type"] == "image/png"
    assert decode(small.content).shape == (12, 16, 3)
    assert decode(full.content).shape == decode(default.content).shape == (48, 64, 3)
    assert session.calls == [("preview", 1024, {"all": 0.5}), {"all": 0.5}, {"all": 0.5}]
    assert bad.status_code == 400 and bad.json()["error"] == "preview must be 0 or 1, got 'yes'"


def test_a_session_without_preview_renders_in_full():
    app = create_app(PRIOR, session_factory=FakeSession)
    with TestClient(app) as client:
        info = new_session(client)
        response = client.get(f"/api/sessions/{info['id']}/image", params={"preview": "1"})
    assert response.status_code == 200 and decode(response.content).shape == (12, 16, 3)
    assert response.headers["content-type"] == "image/jpeg"


def test_session_memory_counts_the_previews_copy():
    from shapemetric.web.limits import SESSION_OVERHEAD_BYTES, preview_bytes

    assert preview_bytes(1024, 600) == 0  # rendered at its own size: no copy
    assert preview_bytes(4000, 3000) == 3 * 1024 * 768
    assert preview_bytes(3000, 4000) == 3 * 768 * 1024
    assert preview_bytes(10_000, 10) == 3 * 1024 * 1
    assert session_bytes(4000, 3000) == 3 * 4000 * 3000 + 3 * 1024 * 768 + SESSION_OVERHEAD_BYTES


def test_serve_without_a_websocket_library_turns_camera_mode_off(monkeypatch, capsys):
    import uvicorn

    from shapemetric.web import app as app_module

    calls = []
    monkeypatch.setattr(app_module, "_websocket_support", lambda: False)
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: calls.append(app))
    app_module.serve(PRIOR, port=8124, quiet=True, max_cameras=2)
    (app,) = calls
    assert capsys.readouterr().err == (
        "shapemetric: camera mode is off: it needs websockets (pip install 'shapemetric[web]')\n"
    )
    with TestClient(app) as client, client.websocket_connect("/api/camera") as ws:
        assert closed(ws) == (1013, "camera mode is turned off on this server")


def test_a_camera_without_the_face_extra_says_so():
    def factory(prior):
        raise ImportError("face detection needs dlib: pip install 'shapemetric[face]'")

    app = create_app(PRIOR, session_factory=FakeSession, camera_factory=factory)
    with TestClient(app) as client, client.websocket_connect("/api/camera") as ws:
        ws.send_bytes(frame_bytes(100))
        assert closed(ws) == (
            1011,
            "camera mode is not available: face detection needs dlib: "
            "pip install 'shapemetric[face]'",
        )
