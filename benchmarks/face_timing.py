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
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _bench import pages, runs

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["face-timing"]
FACES = REPO / ".." / "shared" / "data" / "faces"
STEPS = ("detect", "metric", "optimise", "reshape", "warp", "total")
ASTRONAUT = REPO / "src" / "shapemetric" / "data" / "astronaut.jpg"


def _command(arguments: list[str]) -> tuple[float, dict]:
    """Wall seconds of ``shapemetric ARGUMENTS --json --quiet`` in a new process, and its JSON."""
    seconds, out = runs.timed(
        [sys.executable, "-m", "shapemetric", *arguments, "--json", "--quiet"]
    )
    return seconds, json.loads(out)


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
    """The page's body from the results (``templates/face-timing.md.j2``)."""
    from shapemetric.face.session import PREVIEW_SIDE

    rows = result["rows"]
    user = result.get("as_a_user")
    timed, single = False, []
    if user:
        timed = "load" in next(iter(user["single"].values()))
        for name, row in user["single"].items():
            line = {"name": name, "runs": len(row["runs"]), "median": row["median"]}
            if timed:
                line["load"] = statistics.median(row["load"])
                line["detect"] = statistics.median(row["detect"])
            single.append(line)
    return pages.render_template(
        "face-timing",
        report=result,
        found=len(rows),
        megapixels=statistics.median(r["pixels"] for r in rows) / 1e6,
        steps=result["steps"],
        medians=result["median_seconds"],
        load_seconds=result.get("load_seconds"),
        load_average=result.get("load_average"),
        preview_side=PREVIEW_SIDE,
        user=user,
        timed=timed,
        single=single,
    )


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
