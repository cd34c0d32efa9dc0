"""The browser app under load: many people uploading a photo and moving sliders at once.

Run from the repository root (``make app-bench``)::

    python benchmarks/app_load.py [--users 1 10 50] [--photos N] [--moves N] [--page-only]

For each number of users, a fresh ``shapemetric serve`` (the real command, with its default
limits and the bundled prior) is started as a subprocess and warmed up with one upload, then
every simulated user starts at the same moment and behaves like the app's page, each with an
HTTP client of its own (httpx): upload a Helen test photo (research-only, read from
``../shared/data``, never copied; a photo without a face is answered 422 and the user tries
the next one), fetch the original and the first render, then ``--moves`` slider moves, each
one part set to a new value after a pause of 0.3-1 s, one request at a time. A last run
repeats the largest number of users with a small ``--session-memory`` so that the server is
full: there the only extra answers allowed are 503s with a ``Retry-After``.

Reported per run: p50 / p95 latency (seconds, as the client measures it) of uploads and of
renders, split by the server's ``Server-Timing`` into queueing and work; the answers by
status; the sessions lost (a 404 for a session its user holds); the server's peak resident
memory (``VmHWM``). Raw per-request records go to ``benchmarks/out/app-load/``; the summary to
``docs/results/app-load.json`` and ``.md`` (``benchmarks/pages.py``).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import random
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import pages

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


def run_load(users: int, photos: list[Path], moves: int, extra: list[str], out: Path) -> dict:
    """One fresh server, ``users`` people at once; the run's summary."""
    import httpx

    server = Server(extra)
    try:
        server.wait_ready(httpx)
        warm = photos[1 % len(photos)]  # loads the detector's models; its session stays
        httpx.post(
            f"{server.url}/api/sessions",
            files={"photo": (warm.name, warm.read_bytes())},
            timeout=120,
        )
        idle = _memory(server.process.pid)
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
        "wall_seconds": wall,
        "editing": sum(p["session"] is not None for p in people),
        "lost_sessions": sum(p["lost"] for p in people),
        "refused_full": sum(r["kind"] == "upload" and r["status"] == 503 for r in log),
        "unexpected": len(unexpected),
        "unexpected_examples": unexpected[:5],
        "upload": _summary("upload", log, 201),
        "render": _summary("render", log, 200),
        "original": _summary("original", log, 200),
        "rss_after_warm_up_bytes": idle["VmRSS"],
        "peak_rss_bytes": memory["VmHWM"],
    }


def _seconds(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _people(n: int) -> str:
    return f"{n} user" + ("" if n == 1 else "s")


def _statuses(runs: dict) -> str:
    return ", ".join(f"{n} x {status}" for status, n in runs["statuses"].items()) or "-"


def markdown(result: dict) -> str:
    """The page's body from the results."""
    runs = result["runs"]
    lines = [
        f"`shapemetric serve` with its default limits and the bundled prior, started afresh "
        f"for each row and warmed up with one upload; then every simulated user starts at the "
        f"same moment. A user uploads one of the first {result['photos']} Helen test photos "
        f"(median {result['median_megapixels']:.1f} megapixels; after a photo without a face, "
        f"answered 422, the next one), fetches the original and the first render, then moves "
        f"a slider {result['moves']} times, 0.3-1 s apart, one request at a time as the page "
        "does. Latencies in seconds as the client measures them; queue and work from the "
        "server's `Server-Timing`. The last row fills the server on purpose "
        f"(`--session-memory {FULL_MEMORY_MB}`).",
        "",
        "| users | upload p50 | upload p95 | render p50 | render p95 | render queue p95 | "
        "render work p95 | lost sessions | errors | peak memory |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for run in runs:
        label = str(run["users"]) + (" (full)" if run["server_options"] else "")
        up, render = run["upload"], run["render"]
        lines.append(
            f"| {label} | {_seconds(up['seconds']['p50'])} | {_seconds(up['seconds']['p95'])} "
            f"| {_seconds(render['seconds']['p50'])} | {_seconds(render['seconds']['p95'])} "
            f"| {_seconds(render['queue_seconds']['p95'])} "
            f"| {_seconds(render['work_seconds']['p95'])} | {run['lost_sessions']} "
            f"| {run['unexpected']} | {run['peak_rss_bytes'] / 1e6:,.0f} MB |"
        )
    lines += [
        "",
        "Answers by status (uploads; renders; originals):",
        "",
    ]
    for run in runs:
        label = _people(run["users"]) + (" (full)" if run["server_options"] else "")
        lines.append(
            f"- {label}: {_statuses(run['upload'])}; {_statuses(run['render'])}; "
            f"{_statuses(run['original'])}. {_people(run['editing'])} editing, "
            f"{run['refused_full']} uploads refused as full (503 with Retry-After), "
            f"{run['wall_seconds']:.0f} s in all; memory after the warm-up "
            f"{run['rss_after_warm_up_bytes'] / 1e6:,.0f} MB."
        )
    ten = [r for r in runs if r["users"] == 10 and not r["server_options"]]
    lines += [
        "",
        "Targets: no session lost, no error but a 503 with a `Retry-After` when full, render "
        f"p95 at most {TARGET_RENDER_P95} s with 10 users.",
        "",
        f"- lost sessions: {sum(r['lost_sessions'] for r in runs)} in all runs",
        f"- errors (other than 503 with Retry-After): {sum(r['unexpected'] for r in runs)}",
    ]
    if ten:
        p95 = ten[0]["render"]["seconds"]["p95"]
        verdict = "met" if p95 is not None and p95 <= TARGET_RENDER_P95 else "not met"
        lines.append(f"- render p95 with 10 users: {_seconds(p95)} s ({verdict})")
    lines += [
        "",
        "Uploads queue behind one another: face detection holds a global lock, so the "
        "server builds one session at a time, and renders of photos being edited go first. "
        "Peak memory is the server's resident set at its highest (`VmHWM`): the prior and "
        "the detector's models, the sessions (3 bytes a pixel each) and the working memory "
        "of the jobs running.",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--users", type=int, nargs="+", default=[1, 10, 50], help="users per run (1 10 50)"
    )
    parser.add_argument("--photos", type=int, default=50, help="Helen photos to use (50)")
    parser.add_argument("--moves", type=int, default=5, help="slider moves per user (5)")
    parser.add_argument("--no-full", action="store_true", help="skip the run that fills the server")
    pages.add_arguments(parser)
    args = parser.parse_args(argv)
    if args.page_only:
        pages.rerender(PAGE, markdown, args.results)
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
    runs = []
    plan = [(users, []) for users in args.users]
    if not args.no_full:
        plan.append((max(args.users), ["--session-memory", str(FULL_MEMORY_MB)]))
    for users, extra in plan:
        print(f"{users} users {' '.join(extra)}...", file=sys.stderr, flush=True)
        runs.append(run_load(users, photos, args.moves, extra, out))
    result = {
        "provenance": record,
        "photos": len(photos),
        "median_megapixels": statistics.median(sizes) / 1e6,
        "moves": args.moves,
        "runs": runs,
    }
    pages.write(PAGE, result, markdown(result), args.results)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
