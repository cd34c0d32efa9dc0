"""The app's mesh page over HTTP: upload the bundled bunny, poll its map to done, download the
values and the coloured PLY (the same as the library and the command line give), the viewer
page, and bad input refused in one line."""

from __future__ import annotations

import io
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("multipart")
plyfile = pytest.importorskip("plyfile")

from shapemetric.errors import InvalidInputError  # noqa: E402
from shapemetric.mesh import load_shape  # noqa: E402
from shapemetric.saliency import saliency_map  # noqa: E402
from shapemetric.saliency.parameters import METHODS  # noqa: E402
from shapemetric.web import create_app  # noqa: E402
from shapemetric.web.meshes import offered_methods  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # Starlette's notice about httpx vs httpx2
    from starlette.testclient import TestClient

BUNNY = Path(__file__).resolve().parents[2] / "src" / "shapemetric" / "data" / "bunny.ply"


class Clock:
    """A fake monotonic clock the tests move by hand."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def client(clock):
    app = create_app(object(), max_upload_bytes=2_000_000, clock=clock)
    with TestClient(app) as c:
        yield c


def upload(client, name="bunny.ply", data=None, method="mc"):
    data = BUNNY.read_bytes() if data is None else data
    fields = {} if method is None else {"method": method}
    return client.post("/api/meshes", files={"mesh": (name, data)}, data=fields)


def wait_done(client, job_id: str, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        status = client.get(f"/api/meshes/{job_id}")
        assert status.status_code == 200
        body = status.json()
        assert body["status"] in ("queued", "running", "done", "error")
        if body["status"] in ("done", "error"):
            return body
        assert time.monotonic() < deadline, "the map never finished"
        time.sleep(0.05)


def one_line_error(response, status: int) -> str:
    assert response.status_code == status
    message = response.json()["error"]
    assert "\n" not in message and "Traceback" not in message
    return message


def test_the_page_and_its_methods(client):
    page = client.get("/meshes")
    assert page.status_code == 200
    assert 'id="mesh"' in page.text and "/static/meshes.js" in page.text
    assert client.get("/static/meshes.js").status_code == 200
    assert 'href="/meshes"' in client.get("/").text  # linked from the main page
    body = client.get("/api/meshes/methods").json()
    names = [m["name"] for m in body["methods"]]
    assert body["default"] == "ours"
    assert names == [n for n in METHODS if n != "learned" or "learned" in offered_methods()]
    assert {"ours", "mc", "ms", "si"} <= set(names)


@pytest.mark.parametrize("method", ["mc", "si"])
def test_bunny_to_done_values_and_ply(client, method):
    created = upload(client, method=method)
    assert created.status_code == 202
    job = created.json()
    assert job["status"] in ("queued", "running")
    assert (job["name"], job["method"], job["vertices"]) == ("bunny.ply", method, 1839)
    done = wait_done(client, job["id"])
    assert done["status"] == "done", done
    assert done["details"]["method"] == method

    expected = saliency_map(load_shape(BUNNY), method).values.astype(np.float32)
    npy = client.get(f"/api/meshes/{job['id']}/values.npy")
    assert npy.status_code == 200
    assert 'filename="bunny-saliency.npy"' in npy.headers["content-disposition"]
    values = np.load(io.BytesIO(npy.content), allow_pickle=False)
    assert values.dtype == np.float32
    np.testing.assert_array_equal(values, expected)

    csv = client.get(f"/api/meshes/{job['id']}/values.csv")
    assert csv.headers["content-type"].startswith("text/csv")
    np.testing.assert_array_equal(np.loadtxt(io.StringIO(csv.text), dtype=np.float32), expected)

    ply = client.get(f"/api/meshes/{job['id']}/saliency.ply")
    assert ply.status_code == 200
    read = plyfile.PlyData.read(io.BytesIO(ply.content))
    shape = load_shape(BUNNY)
    vertex = read["vertex"]
    np.testing.assert_array_equal(vertex["quality"], expected)
    positions = np.stack([vertex[a] for a in "xyz"], axis=1)
    np.testing.assert_array_equal(positions, shape.vertices)
    faces = np.stack(read["face"]["vertex_indices"])
    np.testing.assert_array_equal(faces, shape.faces)
    assert {"red", "green", "blue", "alpha"} <= {p.name for p in vertex.properties}


def test_the_default_method_and_the_cli_file(client, tmp_path):
    """No method given: the default (the command line's); its PLY is the command line's."""
    from shapemetric.cli import main

    created = upload(client, method=None)
    assert created.status_code == 202 and created.json()["method"] == "ours"
    assert wait_done(client, created.json()["id"])["status"] == "done"
    ply = client.get(f"/api/meshes/{created.json()['id']}/saliency.ply").content
    out = tmp_path / "cli.ply"
    assert main(["saliency", str(BUNNY), "-o", str(out), "--quiet"]) == 0
    assert ply == out.read_bytes()


def test_the_viewer_page(client):
    job = upload(client).json()
    assert client.get(f"/api/meshes/{job['id']}/viewer").status_code in (200, 409)
    assert wait_done(client, job["id"])["status"] == "done"
    viewer = client.get(f"/api/meshes/{job['id']}/viewer")
    assert viewer.status_code == 200
    assert viewer.headers["content-type"].startswith("text/html")
    assert "bunny.ply: mc" in viewer.text
    policy = viewer.headers["content-security-policy"]
    assert "frame-ancestors 'self'" in policy and "connect-src" not in policy
    assert "default-src 'none'" in policy  # nothing fetched: three.js is inside the page
    assert "http://" not in viewer.text.split('id="data"')[0].split("importmap")[1][:200]


@pytest.mark.parametrize(
    ("name", "data", "status", "message"),
    [
        ("broken.ply", b"not a ply at all", 415, "broken.ply: not a readable mesh or point cloud"),
        ("empty.obj", b"", 415, "empty.obj: the file is empty"),
        ("notes.txt", b"hello", 415, "notes.txt: not a mesh file; give one of PLY"),
        ("../../etc/x.off", b"OFF\n0 0 0\n", 415, "x.off: "),
    ],
)
def test_bad_files_are_one_line(client, name, data, status, message):
    response = upload(client, name=name, data=data)
    text = one_line_error(response, status)
    assert text.startswith(message), text
    assert "/tmp" not in text and "shapemetric-mesh" not in text  # the upload's name only


def test_unknown_method_and_bad_forms(client):
    text = one_line_error(upload(client, method="magic"), 400)
    assert text.startswith("unknown method 'magic'; choose from ours, mc, ms, si")
    no_file = client.post("/api/meshes", data={"method": "mc"}, files={"other": ("a", b"x")})
    assert one_line_error(no_file, 400) == "no file in the form field 'mesh'"
    not_form = client.post("/api/meshes", content=b"x", headers={"content-type": "text/plain"})
    assert "multipart/form-data in a field named 'mesh'" in one_line_error(not_form, 400)
    big = upload(client, data=b"ply\n" + bytes(2_100_000))
    assert one_line_error(big, 413) == "upload too large; the limit is 2,000,000 bytes"


def test_unknown_ids_and_expiry(client, clock):
    assert "unknown or expired mesh" in one_line_error(client.get("/api/meshes/nope"), 404)
    for suffix in ("viewer", "saliency.ply", "values.npy", "values.csv"):
        one_line_error(client.get(f"/api/meshes/nope/{suffix}"), 404)
    job = upload(client).json()
    assert wait_done(client, job["id"])["status"] == "done"
    clock.now += 599
    assert client.get(f"/api/meshes/{job['id']}").status_code == 200  # a use: expiry restarts
    clock.now += 601
    one_line_error(client.get(f"/api/meshes/{job['id']}"), 404)


@pytest.mark.parametrize(
    ("raised", "message"),
    [
        (InvalidInputError("the saliency map is zero everywhere"), "the saliency map is zero"),
        (ZeroDivisionError("deep inside\nsecond line"), "internal error (ZeroDivisionError)"),
    ],
)
def test_a_failed_map_is_an_error_status(client, monkeypatch, raised, message):
    """The method fails: status error with one line, never a traceback; downloads 409."""
    import shapemetric.saliency.methods as methods

    def failing(*args, **kwargs):
        raise raised

    monkeypatch.setattr(methods, "saliency_map", failing)
    created = upload(client)
    assert created.status_code == 202
    done = wait_done(client, created.json()["id"])
    assert done["status"] == "error"
    assert done["error"] == message if "internal" in message else done["error"].startswith(message)
    text = one_line_error(client.get(f"/api/meshes/{created.json()['id']}/values.npy"), 409)
    assert text.startswith("the map failed: ")
    one_line_error(client.get(f"/api/meshes/{created.json()['id']}/viewer"), 409)


def test_full_store_is_503(clock):
    app = create_app(object(), clock=clock)
    from shapemetric.web.meshes import MAX_JOBS

    with TestClient(app) as client:
        ids = [upload(client).json()["id"] for _ in range(MAX_JOBS)]
        for job_id in ids:
            wait_done(client, job_id)
        full = upload(client)
        assert "the server is busy" in one_line_error(full, 503)
        assert full.headers["retry-after"] == "601"
        clock.now += 601
        assert upload(client).status_code == 202


def test_a_running_map_reports_its_stage_its_share_done_and_its_end(client, monkeypatch):
    """While the method counts its work, the status says which stage and how far (0-1)."""
    import threading

    import shapemetric.saliency.methods as methods
    from shapemetric.progress import progress_bar

    halfway, release = threading.Event(), threading.Event()
    after, finish = threading.Event(), threading.Event()
    real = methods.saliency_map

    def counting(shape, method, **kwargs):
        with progress_bar(10, "descriptors", False) as bar:
            bar.update(4)
            halfway.set()
            assert release.wait(30)
            bar.update(6)
        after.set()
        assert finish.wait(30)
        return real(shape, method, **kwargs)

    monkeypatch.setattr(methods, "saliency_map", counting)
    created = upload(client)
    job_id = created.json()["id"]
    assert halfway.wait(30)
    running = client.get(f"/api/meshes/{job_id}").json()
    assert running["status"] == "running"
    assert running["progress"] == {"stage": "descriptors", "fraction": 0.4}
    release.set()
    assert after.wait(30)
    ended = client.get(f"/api/meshes/{job_id}").json()  # the stage over, the work not yet
    assert ended["progress"] == {"stage": "descriptors", "fraction": None}
    finish.set()
    done = wait_done(client, job_id)
    assert done["status"] == "done" and "progress" not in done
