"""The web app's routes, with a fake session (no detector): status codes, limits, traversal."""

from __future__ import annotations

import asyncio
import io
import json
import warnings

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("multipart")
Image = pytest.importorskip("PIL.Image")

from shapemetric.errors import InvalidInputError  # noqa: E402
from shapemetric.face.parts import PARTS, part_weights  # noqa: E402
from shapemetric.web import create_app, parse_weights  # noqa: E402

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
    return create_app(PRIOR, session_factory=FakeSession, max_upload_bytes=50_000, max_sessions=3)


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


def test_sessions_are_an_lru(client, app):
    first, second, third = (new_session(client)["id"] for _ in range(3))
    assert client.get(f"/api/sessions/{first}/image").status_code == 200  # first is now recent
    fourth = new_session(client)["id"]  # evicts second, the least recently used
    assert len(app.state.sessions) == 3
    assert client.get(f"/api/sessions/{second}/image").status_code == 404
    for kept in (first, third, fourth):
        assert client.get(f"/api/sessions/{kept}/original").status_code == 200
    assert len({first, second, third, fourth}) == 4


def test_wrong_methods(client):
    assert client.get("/api/sessions").status_code == 405
    assert client.post("/").status_code == 405


@pytest.mark.parametrize("kwargs", [{"max_upload_bytes": 0}, {"max_sessions": 0}])
def test_create_app_validates_limits(kwargs):
    with pytest.raises(InvalidInputError):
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
