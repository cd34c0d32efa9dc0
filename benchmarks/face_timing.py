"""Time the face beautification steps (thesis Table 5.1) on real photos.

Run from the repository root (``make bench`` runs it after the saliency timing)::

    python benchmarks/face_timing.py [--photos N] [--page-only]

The prior is built from the shared 300-W annotations and the photos are the shared Helen
test photos (both research-only, read from ``../shared/data``, never copied). For each photo:
one ``FaceSession`` (detect, metric, optimise) and one render (reshape, warp), then
``--renders`` renders with new weights alone, the cost of moving a slider in the app.
Medians over photos go to ``docs/results/face-timing.json`` and ``.md`` (``benchmarks/pages.py``;
``--page-only`` re-renders the page from the JSON).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import pages

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["face-timing"]
FACES = REPO / ".." / "shared" / "data" / "faces"
STEPS = ("detect", "metric", "optimise", "reshape", "warp", "total")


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
    rows, steps, medians = result["rows"], result["steps"], result["median_seconds"]
    return "\n".join(
        [
            f"{len(rows)} Helen test photos (median "
            f"{statistics.median(r['pixels'] for r in rows) / 1e6:.1f} megapixels; no face "
            f"found in {len(result['missed'])}); prior from {result['prior_faces']} 300-W "
            f"faces, built in {result['prior_build_seconds']:.1f} s. Medians over photos, "
            "seconds.",
            "",
            "| " + " | ".join(steps) + " | re-render (slider) |",
            "|" + "---:|" * (len(steps) + 1),
            "| "
            + " | ".join(f"{medians[s]:.3f}" for s in steps)
            + f" | {result['median_render_seconds']:.3f} |",
            "",
            "Detection is a quick HOG pass at 400 px, and a thorough one at 1000 px when the "
            "quick one finds no face; the warp includes its fold check. A slider move in the "
            "app redoes only the reshape and the warp. Decoding and encoding are not counted.",
            "",
            f"Landmarks: a face found on {len(rows)} of {len(rows) + len(result['missed'])} "
            f"photos; mean NME (inter-ocular, points 36-45) {result['mean_nme']:.3f} against the "
            "Helen annotations.",
        ]
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photos", type=int, default=20, help="Helen photos to time (20)")
    parser.add_argument("--renders", type=int, default=5, help="re-renders per photo (5)")
    pages.add_arguments(parser)
    args = parser.parse_args(argv)
    if args.page_only:
        pages.rerender(PAGE, markdown, args.results)
        return 0

    from shapemetric.datasets.pts import read_pts
    from shapemetric.face.image_io import read_image
    from shapemetric.face.prior import build_prior
    from shapemetric.face.session import FaceSession

    record = pages.provenance(PAGE, argv)
    start = time.perf_counter()
    files = sorted((FACES / "300w_prior").rglob("*.pts"))
    prior = build_prior([read_pts(f) for f in files], source=f"{len(files)} 300-W .pts files")
    prior_seconds = time.perf_counter() - start

    rows, renders, missed = [], [], []
    rng = np.random.default_rng(0)
    for path in sorted((FACES / "helen_test").glob("*.jpg"))[: args.photos]:
        photo = read_image(path)
        try:
            session = FaceSession(photo, prior)
        except ValueError:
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
            session.render(weights)
            renders.append(time.perf_counter() - tick)

    errors = [r["nme"] for r in rows if r["nme"] is not None]
    result = {
        "provenance": record,
        "steps": list(STEPS),
        "prior_faces": len(files),
        "prior_build_seconds": prior_seconds,
        "photos": len(rows),
        "missed": missed,
        "median_seconds": {step: statistics.median(r[step] for r in rows) for step in STEPS},
        "median_render_seconds": statistics.median(renders),
        "mean_nme": float(np.mean(errors)),
        "rows": rows,
    }
    pages.write(PAGE, result, markdown(result), args.results)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
