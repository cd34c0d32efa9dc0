"""Time the face beautification steps (thesis Table 5.1) on real photos.

Run from the repository root (``make bench`` runs it after the saliency timing)::

    python benchmarks/face_timing.py [--photos N] [--page-only]

The prior is built from the shared 300-W annotations and the photos are the shared Helen
test photos (both research-only, read from ``../shared/data``, never copied). For each photo:
one ``FaceSession`` (detect, metric, optimise) and one render (reshape, warp), then
``--renders`` previews with new weights (``FaceSession.preview``, what the app draws while a
slider moves) and as many full renders (what a download gets).

dlib's models are loaded once a process, by the first session, and timed as ``load``, apart
from ``detect``.

Then **as a user runs it**, whole process (Python start, imports, the bundled prior and
dlib's landmark model loaded, decode, detect, warp, encode): ``shapemetric beautify --json``
of one photo (the bundled astronaut and the first Helen photo, median of ``--repeats`` runs
each), and of a folder of the first ``--folder`` Helen photos (seconds a photo, the folder's
default workers); each run's JSON gives its ``load`` and ``detect`` seconds.
Medians over photos go to ``docs/results/face-timing.json`` and ``.md`` (``_bench.pages``;
``--page-only`` re-renders the page from the JSON).
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _bench import pages

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["face-timing"]
FACES = REPO / ".." / "shared" / "data" / "faces"
STEPS = ("detect", "metric", "optimise", "reshape", "warp", "total")
ASTRONAUT = REPO / "src" / "shapemetric" / "data" / "astronaut.jpg"


def _command(arguments: list[str]) -> tuple[float, dict]:
    """Wall seconds of ``shapemetric ARGUMENTS --json --quiet`` in a new process, and its JSON."""
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "shapemetric", *arguments, "--json", "--quiet"],
        capture_output=True,
        text=True,
    )
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"shapemetric {' '.join(arguments)} failed: {done.stderr.strip()}")
    return seconds, json.loads(done.stdout)


def as_a_user(photos: list[Path], repeats: int, folder_size: int) -> dict:
    """Whole-process seconds of one photo (median of ``repeats``, each photo) and of a folder."""
    single = {}
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        for photo in (ASTRONAUT, photos[0]):
            runs = [
                _command(["beautify", str(photo), "-o", str(work / "out.jpg")])
                for _ in range(repeats)
            ]
            single[photo.name] = {
                "median": statistics.median(r[0] for r in runs),
                "runs": [r[0] for r in runs],
                "load": [r[1]["timings"]["load"] for r in runs],
                "detect": [r[1]["timings"]["detect"] for r in runs],
            }
        folder = work / "photos"
        folder.mkdir()
        for photo in photos[:folder_size]:
            shutil.copy(photo, folder / photo.name)
        seconds, report = _command(["beautify", str(folder), "-o", str(work / "beautified")])
    n = min(folder_size, len(photos))
    timings = [p["timings"] for p in report["photos"]]
    return {
        "single": single,
        "folder_photos": n,
        "folder_seconds": seconds,
        "folder_seconds_per_photo": seconds / n,
        # each worker process loads dlib's models once, with its first photo
        "folder_load_seconds": sum(t["load"] for t in timings),
        "folder_median_detect": statistics.median(t["detect"] for t in timings),
    }


def _nme(session, truth_path: Path) -> float | None:
    """Mean landmark error of the detected face nearest the annotated one, divided by the
    annotated outer-eye-corner distance (points 36 and 45); None without annotations."""
    from shapemetric.datasets.pts import read_pts

    if not truth_path.exists():
        return None
    truth = read_pts(truth_path)
    centre = truth.mean(axis=0)
    face = min(session.faces, key=lambda f: np.linalg.norm(f.landmarks.mean(axis=0) - centre))
    error = np.linalg.norm(face.landmarks - truth, axis=1).mean()
    return float(error / np.linalg.norm(truth[36] - truth[45]))


def markdown(result: dict) -> str:
    """The page's body from the results."""
    from shapemetric.face.session import PREVIEW_SIDE

    rows, steps, medians = result["rows"], result["steps"], result["median_seconds"]
    return "\n".join(
        [
            f"{len(rows)} Helen test photos (median "
            f"{statistics.median(r['pixels'] for r in rows) / 1e6:.1f} megapixels; no face "
            f"found in {len(result['missed'])}); prior from {result['prior_faces']} 300-W "
            f"faces, built in {result['prior_build_seconds']:.1f} s. Medians over photos, "
            "seconds.",
            "",
            "| " + " | ".join(steps) + " | slider move (preview) | full re-render |",
            "|" + "---:|" * (len(steps) + 2),
            "| "
            + " | ".join(f"{medians[s]:.3f}" for s in steps)
            + f" | {result['median_preview_seconds']:.3f}"
            + f" | {result['median_render_seconds']:.3f} |",
            "",
            *_load_line(result.get("load_seconds")),
            "Detection is a quick HOG pass at 400 px, and a thorough one at 1000 px when the "
            "quick one finds no face; the warp (Lanczos resampling) includes its fold check. A "
            "slider move in the app redoes only the reshape and the warp, on the photo reduced "
            f"to {PREVIEW_SIDE} pixels a side (`FaceSession.preview`; a smaller photo at its own "
            "size), resampled by OpenCV's cubic kernel; the download is a full re-render. "
            "Decoding and encoding are not counted.",
            "",
            f"Landmarks: a face found on {len(rows)} of {len(rows) + len(result['missed'])} "
            f"photos; mean NME (inter-ocular, points 36-45) {result['mean_nme']:.3f} against the "
            "Helen annotations.",
            *_load_average_lines(result.get("load_average")),
            *_user_lines(result.get("as_a_user")),
        ]
    )


def _load_average_lines(load: dict | None) -> list[str]:
    if not load:
        return []
    return [
        "",
        "The machine is shared: its load average (1 minute) was "
        f"{load['start']:.2f} at the start of the run and {load['end']:.2f} at the end, on "
        f"{load['cores']} cores.",
    ]


def _load_line(seconds: float | None) -> list[str]:
    if seconds is None:
        return []
    return [
        f"Loading dlib's face detector and 68-point landmark model took {seconds:.2f} s, once a "
        "process (the first photo's session); it is timed as `load`, apart from `detect`.",
        "",
    ]


def _user_lines(user: dict | None) -> list[str]:
    if not user:
        return []
    timed = "load" in next(iter(user["single"].values()))
    lines = [
        "",
        "## As a user runs it",
        "",
        "Whole process: Python's start, the imports, the bundled prior and dlib's landmark "
        "model loaded, decode, detect, warp and encode."
        + (
            " `load` (dlib's models) and `detect` are the command's own timings (`--json`), "
            "medians over the runs."
            if timed
            else ""
        ),
        "",
        "| command | seconds | load | detect |" if timed else "| command | seconds |",
        "|---|---:|---:|---:|" if timed else "|---|---:|",
    ]
    for name, row in user["single"].items():
        cells = f"| `shapemetric beautify {name}` (median of {len(row['runs'])}) | "
        cells += f"{row['median']:.2f} |"
        if timed:
            cells += (
                f" {statistics.median(row['load']):.2f} | {statistics.median(row['detect']):.3f} |"
            )
        lines.append(cells)
    cells = (
        f"| `shapemetric beautify` of a folder of {user['folder_photos']} photos, a photo | "
        f"{user['folder_seconds_per_photo']:.2f} |"
    )
    if timed:
        cells += f" {user['folder_load_seconds']:.2f} in all | {user['folder_median_detect']:.3f} |"
    lines.append(cells)
    if timed:
        lines += [
            "",
            "In the folder run each worker process loads the models once, with its first photo; "
            "`load` is their sum, `detect` the median over photos.",
        ]
    return lines


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--photos", type=int, default=20, help="Helen photos to time (20)")
    parser.add_argument("--renders", type=int, default=5, help="re-renders per photo (5)")
    parser.add_argument("--repeats", type=int, default=5, help="runs of one photo's command (5)")
    parser.add_argument("--folder", type=int, default=30, help="photos in the folder run (30)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0

    from shapemetric.datasets.pts import read_pts
    from shapemetric.face.image_io import read_image
    from shapemetric.face.prior import build_prior
    from shapemetric.face.session import FaceSession

    record = pages.provenance(PAGE, argv)
    load_start = os.getloadavg()[0]
    start = time.perf_counter()
    files = sorted((FACES / "300w_prior").rglob("*.pts"))
    prior = build_prior([read_pts(f) for f in files], source=f"{len(files)} 300-W .pts files")
    prior_seconds = time.perf_counter() - start

    rows, renders, previews, missed = [], [], [], []
    rng = np.random.default_rng(0)
    for path in sorted((FACES / "helen_test").glob("*.jpg"))[: args.photos]:
        photo = read_image(path)
        try:
            session = FaceSession(photo, prior)
        except ValueError:  # no face found
            missed.append(path.name)
            continue
        session.render({})
        rows.append(
            {
                "photo": path.name,
                "pixels": photo.pixels.shape[0] * photo.pixels.shape[1],
                "faces": len(session.faces),
                "nme": _nme(session, path.with_suffix(".pts")),
                **session.timings,
            }
        )
        for _ in range(args.renders):
            weights = {"all": float(rng.uniform(0.3, 1.0))}
            tick = time.perf_counter()
            session.preview(weights)
            previews.append(time.perf_counter() - tick)
            tick = time.perf_counter()
            session.render(weights)
            renders.append(time.perf_counter() - tick)

    helen = sorted((FACES / "helen_test").glob("*.jpg"))
    user = as_a_user(helen, args.repeats, args.folder)
    errors = [r["nme"] for r in rows if r["nme"] is not None]
    load_average = {"start": load_start, "end": os.getloadavg()[0], "cores": os.cpu_count()}
    result = {
        "provenance": record,
        "steps": list(STEPS),
        "prior_faces": len(files),
        "prior_build_seconds": prior_seconds,
        "photos": len(rows),
        "missed": missed,
        "median_seconds": {step: statistics.median(r[step] for r in rows) for step in STEPS},
        "median_render_seconds": statistics.median(renders),
        "median_preview_seconds": statistics.median(previews),
        "load_seconds": max(r["load"] for r in rows),
        "mean_nme": float(np.mean(errors)),
        "as_a_user": user,
        "load_average": load_average,
        "rows": rows,
    }
    pages.write(PAGE, result, markdown(result), args.results)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
