"""Time the face beautification steps (thesis Table 5.1) on real photos.

Run from the repository root (``make bench`` runs it after the saliency timing)::

    python benchmarks/face_timing.py [--photos N]

The prior is built from the shared 300-W annotations and the photos are the shared Helen
test photos (both research-only, read from ``../shared/data``, never copied). For each photo:
one ``FaceSession`` (detect, metric, optimise) and one render (reshape, warp), then
``--renders`` renders with new weights alone, the cost of moving a slider in the app.
Medians over photos go to ``benchmarks/results/face_timing.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from machine import cpu_model
from shapemetric.face.image_io import read_image
from shapemetric.face.prior import build_prior
from shapemetric.face.pts import read_pts
from shapemetric.face.session import FaceSession
from shapemetric.files import atomic_path

REPO = Path(__file__).resolve().parent.parent
FACES = REPO / ".." / "shared" / "data" / "faces"
STEPS = ("detect", "metric", "optimise", "reshape", "warp", "total")


def _nme(session: FaceSession, truth_path: Path) -> float | None:
    """Mean landmark error of the detected face nearest the annotated one, divided by the
    annotated outer-eye-corner distance (points 36 and 45); None without annotations."""
    if not truth_path.exists():
        return None
    truth = read_pts(truth_path)
    centre = truth.mean(axis=0)
    face = min(session.faces, key=lambda f: np.linalg.norm(f.landmarks.mean(axis=0) - centre))
    error = np.linalg.norm(face.landmarks - truth, axis=1).mean()
    return float(error / np.linalg.norm(truth[36] - truth[45]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photos", type=int, default=20, help="Helen photos to time (20)")
    parser.add_argument("--renders", type=int, default=5, help="re-renders per photo (5)")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    args = parser.parse_args()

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

    medians = {step: statistics.median(r[step] for r in rows) for step in STEPS}
    errors = [r["nme"] for r in rows if r["nme"] is not None]
    result = {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "machine": f"{cpu_model()}, {platform.machine()}",
        "prior_build_seconds": prior_seconds,
        "photos": len(rows),
        "missed": missed,
        "median_seconds": medians,
        "median_render_seconds": statistics.median(renders),
        "mean_nme": float(np.mean(errors)),
        "rows": rows,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out / "face_timing.json") as temporary:
        temporary.write_text(json.dumps(result, indent=1) + "\n")
    lines = [
        "# Face beautification timing (thesis Table 5.1)",
        "",
        f"{result['date']}, {result['machine']}, {os.cpu_count()} cores. "
        f"{len(rows)} Helen test photos (median "
        f"{statistics.median(r['pixels'] for r in rows) / 1e6:.1f} megapixels; no face found in "
        f"{len(missed)}); prior from {len(files)} 300-W faces, built in "
        f"{prior_seconds:.1f} s. Medians over photos, seconds.",
        "",
        "| " + " | ".join(STEPS) + " | re-render (slider) |",
        "|" + "---:|" * (len(STEPS) + 1),
        "| "
        + " | ".join(f"{medians[s]:.3f}" for s in STEPS)
        + f" | {result['median_render_seconds']:.3f} |",
        "",
        "Detection (dlib HOG at about 1000 px, one upsampling) dominates; a slider move in the "
        "app redoes only the reshape and the warp.",
        "",
        f"Landmarks: a face found on {len(rows)} of {len(rows) + len(missed)} photos; mean NME "
        f"(inter-ocular, points 36-45) {result['mean_nme']:.3f} against the Helen annotations.",
    ]
    with atomic_path(args.out / "face_timing.md") as temporary:
        temporary.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
