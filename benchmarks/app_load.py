"""The browser app under load: many people uploading a photo and moving sliders at once.

Run from the repository root (``make app-bench``)::

    python benchmarks/app_load.py [--users 1 10 50] [--photos N] [--moves N] [--page-only]
    python benchmarks/app_load.py --camera-only [--camera-seconds S]   # camera fps, no page

For each number of users, a fresh ``shapemetric serve`` (the real command, with its default
limits and the bundled prior) is started as a subprocess and warmed up with one upload, then
every simulated user starts at the same moment and behaves like the app's page, each with an
HTTP client of its own (httpx): upload a Helen test photo (research-only, read from
``../shared/data``, never copied; a photo without a face is answered 422 and the user tries
the next one), fetch the original and the first render, then ``--moves`` slider moves, each
one part set to a new value after a pause of 0.3-1 s and asked for as the page does: a preview
while the slider moves (``preview=1``, the photo at 1024 pixels), then the full render when it
is let go, one request at a time. A last run repeats the largest number of users with a small
``--session-memory`` so that the server is full: there the only extra answers allowed are
503s with a ``Retry-After``.

Reported per run: p50 / p95 latency (seconds, as the client measures it) of uploads, previews
and full renders, split by the server's ``Server-Timing`` into queueing and work; the answers
by status; the sessions lost (a 404 for a session its user holds); the server's peak resident
memory (``VmHWM``).

Camera mode: a fresh server, one WebSocket client (``websockets``) sending 640 x 480 JPEG
frames of the bundled astronaut photo (public domain; swaying slowly, with sensor-like noise:
``camera_frames``) for ``--camera-seconds``, at most two frames unanswered (one being
beautified, one waiting, as the page does), a slider change every second; alone,
and then while 10 photo users (as above) use the same server. Reported: frames a second,
per-frame round trip and the server's queue and work times; the photo users' latencies beside
it; and the answer to a second camera connection while the first is open (refused with 1013 at
the default limit of one). ``--camera-only`` runs the camera alone and writes
``benchmarks/out/app-load/camera.json`` without touching the page.

Raw per-request records go to ``benchmarks/out/app-load/``; the summary to
``docs/results/app-load.json`` and ``.md`` (``_bench.pages``).
"""

from __future__ import annotations

import asyncio
import json
import os
import random
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from _bench import pages

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["app-load"]
FACES = REPO / ".." / "shared" / "data" / "faces"
PARTS = (
    "jawline",
    "right_brow",
    "left_brow",
    "nose_bridge",
    "nostrils",
    "right_eye",
    "left_eye",
    "outer_lip",
    "inner_lip",
)
FULL_MEMORY_MB = 150
"""``--session-memory`` of the run that fills the server (about a dozen Helen photos)."""
TARGET_RENDER_P95 = 0.5
"""Render p95 target with 10 users, seconds."""
TARGET_PREVIEW_WORK = 0.020
"""Target of a slider change's work on the server (the preview's render), seconds."""
TARGET_CAMERA_FPS = 15.0
"""Camera frames a second at 640 x 480, target."""
CAMERA_SIZE = (640, 480)
CAMERA_USERS = 10
"""Photo users beside the camera in the second camera run."""


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _memory(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM (peak) of a process, bytes (Linux)."""
    fields = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        name, _, value = line.partition(":")
        if name in ("VmRSS", "VmHWM"):
            fields[name] = int(value.split()[0]) * 1024
    return fields


def _server_timing(header: str | None) -> dict[str, float]:
    """``queue;dur=1.0, work;dur=2.0`` -> {"queue": 0.001, "work": 0.002}, seconds."""
    timing = {}
    for part in (header or "").split(","):
        name, _, duration = part.strip().partition(";dur=")
        if duration:
            timing[name] = float(duration) / 1e3
    return timing


class Server:
    """``shapemetric serve`` on a free local port, as a subprocess."""

    def __init__(self, extra: list[str]) -> None:
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        command = [sys.executable, "-m", "shapemetric", "serve", "--port", str(self.port)]
        self.command = [*command, "--quiet", *extra]
        self.process = subprocess.Popen(self.command, stdout=subprocess.DEVNULL)

    def wait_ready(self, httpx, timeout: float = 120) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise SystemExit(f"the server exited with {self.process.returncode}")
            try:
                if httpx.get(self.url, timeout=2).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        raise SystemExit("the server did not start")

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


async def _user(index: int, url: str, photos: list[Path], moves: int, log: list, httpx) -> dict:
    """One person using the page; every request is appended to ``log``."""
    rng = random.Random(index)
    user = {"user": index, "session": None, "lost": False, "tries": 0}
    async with httpx.AsyncClient(base_url=url, timeout=600) as client:

        async def request(kind: str, method: str, path: str, **kwargs):
            started = time.perf_counter()
            response = await client.request(method, path, **kwargs)
            record = {
                "user": index,
                "kind": kind,
                "status": response.status_code,
                "seconds": time.perf_counter() - started,
                "at": started,
                **_server_timing(response.headers.get("server-timing")),
            }
            if response.status_code == 503:
                record["retry_after"] = response.headers.get("retry-after")
            if response.status_code >= 400:
                try:
                    record["error"] = response.json().get("error", "")
                except ValueError:
                    record["error"] = response.text[:200]
            log.append(record)
            return response

        for attempt in range(len(photos)):  # the next photo after one without a face
            photo = photos[(index + attempt) % len(photos)]
            user["tries"] += 1
            response = await request(
                "upload", "POST", "/api/sessions", files={"photo": (photo.name, photo.read_bytes())}
            )
            if response.status_code != 422:
                break
        if response.status_code != 201:
            return user
        session = response.json()["id"]
        user["session"] = session
        base = f"/api/sessions/{session}"
        weights = dict.fromkeys(PARTS, 1.0)
        answers = [await request("original", "GET", f"{base}/original")]
        answers.append(await request("render", "GET", f"{base}/image"))
        for _ in range(moves):
            await asyncio.sleep(rng.uniform(0.3, 1.0))
            weights[rng.choice(PARTS)] = round(rng.randrange(21) * 0.05, 2)
            params = {"weights": json.dumps(weights)}
            # the page: a preview while the slider moves, the full photo when it is let go
            preview = {**params, "preview": "1"}
            answers.append(await request("preview", "GET", f"{base}/image", params=preview))
            answers.append(await request("render", "GET", f"{base}/image", params=params))
        user["lost"] = any(a.status_code == 404 for a in answers)
    return user


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p95": None, "max": None}
    array = np.asarray(values)
    return {
        "p50": float(np.percentile(array, 50)),
        "p95": float(np.percentile(array, 95)),
        "max": float(array.max()),
    }


def _summary(kind: str, log: list[dict], ok: int) -> dict:
    rows = [r for r in log if r["kind"] == kind]
    good = [r for r in rows if r["status"] == ok]
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[str(r["status"])] = statuses.get(str(r["status"]), 0) + 1
    return {
        "requests": len(rows),
        "statuses": dict(sorted(statuses.items())),
        "seconds": _percentiles([r["seconds"] for r in good]),
        "queue_seconds": _percentiles([r.get("queue", 0.0) for r in good]),
        "work_seconds": _percentiles([r.get("work", 0.0) for r in good]),
    }


def _unexpected(log: list[dict]) -> list[dict]:
    """Answers that count as errors: anything but a success, a 204 (render superseded), a
    422 "no face" to an upload, or a 503 with a Retry-After to an upload."""
    bad = []
    for r in log:
        status = r["status"]
        if status in (200, 201, 204):
            continue
        if r["kind"] == "upload" and status == 422 and "no face" in r.get("error", ""):
            continue
        if r["kind"] == "upload" and status == 503 and (r.get("retry_after") or "").isdigit():
            continue
        bad.append(r)
    return bad


def _warm_up(httpx, server: Server, photos: list[Path]) -> None:
    """One upload: loads the detector's models (its session stays)."""
    warm = photos[1 % len(photos)]
    httpx.post(
        f"{server.url}/api/sessions", files={"photo": (warm.name, warm.read_bytes())}, timeout=120
    )


def run_load(users: int, photos: list[Path], moves: int, extra: list[str], out: Path) -> dict:
    """One fresh server, ``users`` people at once; the run's summary."""
    import httpx

    server = Server(extra)
    try:
        server.wait_ready(httpx)
        _warm_up(httpx, server, photos)
        idle = _memory(server.process.pid)
        load = os.getloadavg()[0]
        log: list[dict] = []

        async def everyone():
            return await asyncio.gather(
                *(_user(i, server.url, photos, moves, log, httpx) for i in range(users))
            )

        started = time.perf_counter()
        people = asyncio.run(everyone())
        wall = time.perf_counter() - started
        memory = _memory(server.process.pid)
    finally:
        server.stop()
    out.mkdir(parents=True, exist_ok=True)
    name = f"users-{users}" + ("-full" if extra else "")
    (out / f"{name}.json").write_text(json.dumps({"users": people, "requests": log}, indent=1))
    unexpected = _unexpected(log)
    return {
        "users": users,
        "server_options": extra,
        "load_average_at_start": load,
        "wall_seconds": wall,
        "editing": sum(p["session"] is not None for p in people),
        "lost_sessions": sum(p["lost"] for p in people),
        "refused_full": sum(r["kind"] == "upload" and r["status"] == 503 for r in log),
        "unexpected": len(unexpected),
        "unexpected_examples": unexpected[:5],
        "upload": _summary("upload", log, 201),
        "preview": _summary("preview", log, 200),
        "render": _summary("render", log, 200),
        "original": _summary("original", log, 200),
        "rss_after_warm_up_bytes": idle["VmRSS"],
        "peak_rss_bytes": memory["VmHWM"],
    }


def portrait(size: tuple[int, int] = (640, 480)) -> np.ndarray:
    """The bundled astronaut photo (public domain) letterboxed into ``size`` (w, h), as
    (h, w, 3) uint8."""
    from importlib.resources import files

    import cv2

    from shapemetric.face.image_io import read_image

    pixels = read_image(files("shapemetric.data") / "astronaut.jpg").pixels
    w, h = size
    scale = min(w / pixels.shape[1], h / pixels.shape[0])
    small = cv2.resize(pixels, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    frame = np.zeros((h, w, 3), np.uint8)
    y0, x0 = (h - small.shape[0]) // 2, (w - small.shape[1]) // 2
    frame[y0 : y0 + small.shape[0], x0 : x0 + small.shape[1]] = small
    return frame


def camera_frames(count: int = 50, seed: int = 0) -> list[bytes]:
    """``count`` JPEG frames (quality 80, as the page sends) of the astronaut swaying slowly
    with noise sigma 2, 640 x 480."""
    import cv2

    picture = portrait()
    rng = np.random.default_rng(seed)
    h, w = picture.shape[:2]
    frames = []
    for i in range(count):
        t = i / 25
        matrix = cv2.getRotationMatrix2D((w / 2, h / 2), 2 * np.sin(t), 1 + 0.04 * np.sin(t))
        matrix[:, 2] += (12 * np.sin(0.9 * t), 6 * np.sin(0.7 * t))
        moved = cv2.warpAffine(picture, matrix, (w, h), borderMode=cv2.BORDER_REFLECT)
        noisy = np.clip(moved + rng.normal(0, 2, moved.shape), 0, 255).astype(np.uint8)
        ok, data = cv2.imencode(".jpg", noisy[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 80])
        frames.append(data.tobytes())
    return frames


CAMERA_IN_FLIGHT = 2
"""Frames sent and not yet answered, at most, as the page keeps them (one being beautified,
one waiting)."""


async def _camera(url: str, frames: list[bytes], stop: asyncio.Event, seconds: float) -> dict:
    """One camera client until ``stop`` is set or ``seconds`` have passed; its records.

    As the page: at most `CAMERA_IN_FLIGHT` frames unanswered, a slider change every second.
    A record's ``seconds`` is from the frame's sending to its answer (frames are answered in
    order; a frame the server dropped for a newer one would shift that, and is counted)."""
    from collections import deque

    from websockets.asyncio.client import connect

    rng = random.Random(0)
    records, weights = [], dict.fromkeys(PARTS, 1.0)
    sent_at: deque[float] = deque()
    sent = dropped = 0
    async with connect(url.replace("http://", "ws://") + "/api/camera", max_size=2**24) as ws:
        started = changed = time.perf_counter()
        while True:
            running = not stop.is_set() and time.perf_counter() - started < seconds
            while running and sent - len(records) - dropped < CAMERA_IN_FLIGHT:
                now = time.perf_counter()
                if now - changed >= 1.0:  # a slider moved
                    changed = now
                    weights[rng.choice(PARTS)] = round(rng.randrange(21) * 0.05, 2)
                    await ws.send(json.dumps({"weights": weights}))
                await ws.send(frames[sent % len(frames)])
                sent_at.append(now)
                sent += 1
            if sent - len(records) - dropped == 0:
                break
            info = json.loads(await ws.recv())
            data = await ws.recv()
            now = time.perf_counter()
            dropped = info["dropped"]
            records.append(
                {
                    "at": now - started,
                    "seconds": now - sent_at.popleft(),
                    "queue": info["queue_ms"] / 1e3,
                    "work": info["work_ms"] / 1e3,
                    "faces": info["faces"],
                    "reshaped": info["reshaped"],
                    "dropped": dropped,
                    "bytes": len(data),
                }
            )
        wall = time.perf_counter() - started
    return {"wall_seconds": wall, "frames": records, "sent": sent, "dropped": dropped}


async def _second_camera(url: str) -> dict:
    """What a second camera connection is answered while one is open."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    async with connect(url.replace("http://", "ws://") + "/api/camera") as ws:
        try:
            await asyncio.wait_for(ws.recv(), timeout=10)
        except ConnectionClosed as closed:
            rcvd = closed.rcvd
            return {"code": rcvd.code if rcvd else None, "reason": rcvd.reason if rcvd else ""}
    return {"code": None, "reason": "not closed"}


def _camera_summary(camera: dict) -> dict:
    frames = camera["frames"][1:]  # the first frame searches the whole frame for faces
    wall = camera["wall_seconds"]
    return {
        "frames": len(camera["frames"]),
        "dropped": camera["dropped"],
        "seconds": wall,
        "frames_per_second": len(camera["frames"]) / wall if wall > 0 else 0.0,
        "with_faces": sum(r["faces"] > 0 for r in camera["frames"]),
        "reshaped": sum(r["reshaped"] for r in camera["frames"]),
        "round_trip_seconds": _percentiles([r["seconds"] for r in frames]),
        "queue_seconds": _percentiles([r["queue"] for r in frames]),
        "work_seconds": _percentiles([r["work"] for r in frames]),
    }


def run_camera(photos: list[Path], moves: int, users: int, seconds: float, out: Path) -> dict:
    """One fresh server: a camera client, with ``users`` photo users at once when > 0 (the
    camera then runs while they do); the run's summary."""
    import httpx

    server = Server([])
    frames = camera_frames()
    try:
        server.wait_ready(httpx)
        _warm_up(httpx, server, photos)
        log: list[dict] = []

        async def everything():
            stop = asyncio.Event()
            camera = asyncio.create_task(_camera(server.url, frames, stop, seconds))
            await asyncio.sleep(0.5)  # the camera is open
            second = await _second_camera(server.url)
            people = []
            if users:
                people = await asyncio.gather(
                    *(_user(i, server.url, photos, moves, log, httpx) for i in range(users))
                )
                stop.set()
            return await camera, second, people

        load = os.getloadavg()[0]
        camera, second, people = asyncio.run(everything())
        memory = _memory(server.process.pid)
    finally:
        server.stop()
    out.mkdir(parents=True, exist_ok=True)
    name = f"camera-users-{users}"
    (out / f"{name}.json").write_text(
        json.dumps({"camera": camera, "users": people, "requests": log}, indent=1)
    )
    result = {
        "users": users,
        "load_average_at_start": load,
        "camera": _camera_summary(camera),
        "second_camera": second,
        "peak_rss_bytes": memory["VmHWM"],
    }
    if users:
        result.update(
            lost_sessions=sum(p["lost"] for p in people),
            unexpected=len(_unexpected(log)),
            upload=_summary("upload", log, 201),
            preview=_summary("preview", log, 200),
            render=_summary("render", log, 200),
        )
    return result


def _target(value: float | None, met: bool) -> dict:
    """A measured value against its target, for the page's list of targets."""
    return {"value": value, "met": value is not None and met}


def markdown(result: dict) -> str:
    """The page's body from the results (``templates/app-load.md.j2``)."""
    runs = result["runs"]
    cameras = result.get("camera", [])
    ten = [r for r in runs if r["users"] == 10 and not r["server_options"]]
    one = [r for r in runs if r["users"] == 1 and not r["server_options"] and r.get("preview")]
    alone = [c for c in cameras if c["users"] == 0]
    render_p95 = preview_work = camera_alone = None
    if ten:
        p95 = ten[0]["render"]["seconds"]["p95"]
        render_p95 = _target(p95, p95 is not None and p95 <= TARGET_RENDER_P95)
    if one:
        work = one[0]["preview"]["work_seconds"]["p50"]
        preview_work = _target(work, work is not None and work <= TARGET_PREVIEW_WORK)
    if alone:
        fps = alone[0]["camera"]["frames_per_second"]
        camera_alone = _target(fps, fps >= TARGET_CAMERA_FPS)
    return pages.render_template(
        "app-load",
        result=result,
        runs=runs,
        cameras=cameras,
        render_p95=render_p95,
        preview_work=preview_work,
        camera_alone=camera_alone,
        full_memory_mb=FULL_MEMORY_MB,
        target_render_p95=TARGET_RENDER_P95,
        target_preview_work=TARGET_PREVIEW_WORK,
        target_camera_fps=TARGET_CAMERA_FPS,
        camera_size=CAMERA_SIZE,
        camera_users=CAMERA_USERS,
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument(
        "--users", type=int, nargs="+", default=[1, 10, 50], help="users per run (1 10 50)"
    )
    parser.add_argument("--photos", type=int, default=50, help="Helen photos to use (50)")
    parser.add_argument("--moves", type=int, default=5, help="slider moves per user (5)")
    parser.add_argument("--no-full", action="store_true", help="skip the run that fills the server")
    parser.add_argument(
        "--camera-seconds", type=float, default=15.0, help="length of the camera-alone run (15)"
    )
    parser.add_argument("--no-camera", action="store_true", help="skip the camera runs")
    parser.add_argument(
        "--camera-only",
        action="store_true",
        help="only the camera alone; write benchmarks/out/app-load/camera.json, not the page",
    )
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    try:
        import httpx  # noqa: F401
    except ImportError:
        raise SystemExit("the load benchmark needs httpx: pip install -e '.[dev]'") from None
    from PIL import Image

    record = pages.provenance(PAGE, argv)
    photos = sorted((FACES / "helen_test").glob("*.jpg"))[: args.photos]
    if not photos:
        raise SystemExit(f"no Helen test photos under {FACES / 'helen_test'}")
    sizes = []
    for path in photos:
        with Image.open(path) as image:
            sizes.append(image.size[0] * image.size[1])
    out = PAGE.out_for(args.results)
    if args.camera_only:
        camera = run_camera(photos, args.moves, 0, args.camera_seconds, out)
        (out / "camera.json").write_text(json.dumps(camera, indent=1) + "\n")
        print(json.dumps(camera, indent=1))
        return 0
    runs = []
    plan = [(users, []) for users in args.users]
    if not args.no_full:
        plan.append((max(args.users), ["--session-memory", str(FULL_MEMORY_MB)]))
    for users, extra in plan:
        print(f"{users} users {' '.join(extra)}...", file=sys.stderr, flush=True)
        runs.append(run_load(users, photos, args.moves, extra, out))
    cameras = []
    if not args.no_camera:
        for users in (0, CAMERA_USERS):
            print(f"camera with {users} photo users...", file=sys.stderr, flush=True)
            # beside users: as long as they take (the camera stops when they are done)
            seconds = args.camera_seconds if users == 0 else 600.0
            cameras.append(run_camera(photos, args.moves, users, seconds, out))
    result = {
        "provenance": record,
        "photos": len(photos),
        "median_megapixels": statistics.median(sizes) / 1e6,
        "moves": args.moves,
        "runs": runs,
        "camera": cameras,
    }
    pages.write(PAGE, result, markdown(result), args.results)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
