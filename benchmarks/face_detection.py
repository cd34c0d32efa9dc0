"""Does the face detector find the face? The shared Helen photos as shot, turned and shrunk.

Run from the repository root (``make face-detection``)::

    python benchmarks/face_detection.py [--photos 100] [--page-only]

The photos are the shared Helen test photos with their 68-point annotations (research-only,
read from ``../shared/data``, never copied). Each photo is searched as a user's photo would
be (``face.landmarks.detect_faces``, the defaults ``beautify`` uses: the quick pass, the
turned copies, the thorough pass) in each of the variants below, fixed before any run:

* **as shot**;
* **turned** by +-15, +-30 and +-45 degrees about its centre, on a canvas grown to hold the
  whole photo (the corners black, as a photo turned in an editor);
* **shrunk** to 1/2, 1/4 and 1/8 of its sides (area averaging), the face with it.

The annotated landmarks go through the same turn or scale. The face counts as **found** when
the detected face nearest the annotated one has a normalised mean error (NME: mean landmark
distance over the annotated outer-eye-corner distance, points 36 and 45) of at most 0.1, the
field's failure bound for 68-point landmarks (e.g. Sagonas et al. 2016, 300-W); a detection
elsewhere counts as missed. Per variant: the share found, the NME's median on the found
faces, the annotated face's inter-ocular distance (pixels, median), and the detection
seconds (median and worst) on this machine. dlib's models are loaded once, before the runs.

A contact sheet of the missed photos of each variant (up to 12, the annotated landmarks in
green, those of the nearest detected face in red) goes to ``benchmarks/out/face-detection/``
(the photos are research-only, so the sheets are not published).
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

import numpy as np

from _bench import pages, runs

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["face-detection"]
FACES = REPO / ".." / "shared" / "data" / "faces"
#: NME at which a face counts as found (the field's failure bound)
FOUND_NME = 0.1
#: the variants: name -> (turn in degrees, scale of the sides)
VARIANTS = {
    "as shot": (0.0, 1.0),
    "turned +15": (15.0, 1.0),
    "turned -15": (-15.0, 1.0),
    "turned +30": (30.0, 1.0),
    "turned -30": (-30.0, 1.0),
    "turned +45": (45.0, 1.0),
    "turned -45": (-45.0, 1.0),
    "shrunk 1/2": (0.0, 0.5),
    "shrunk 1/4": (0.0, 0.25),
    "shrunk 1/8": (0.0, 0.125),
}


def variant(pixels: np.ndarray, points: np.ndarray, turn: float, scale: float):
    """(pixels, points) of the photo turned by ``turn`` degrees about its centre on a canvas
    that holds it all, or with its sides scaled by ``scale``; ``points`` (n, 2) x, y pixels."""
    import cv2

    h, w = pixels.shape[:2]
    if turn:
        matrix = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), turn, 1.0)
        cos, sin = abs(matrix[0, 0]), abs(matrix[0, 1])
        size = (int(np.ceil(w * cos + h * sin)), int(np.ceil(w * sin + h * cos)))
        matrix[:, 2] += (np.array(size) - 1) / 2 - np.array([(w - 1) / 2, (h - 1) / 2])
        turned = cv2.warpAffine(pixels, matrix, size, flags=cv2.INTER_LINEAR)
        return np.ascontiguousarray(turned), points @ matrix[:, :2].T + matrix[:, 2]
    if scale != 1.0:
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        small = cv2.resize(pixels, size, interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(small), (points + 0.5) * np.array(size) / [w, h] - 0.5
    return pixels, points


def nme(faces, truth: np.ndarray) -> float | None:
    """NME of the detected face nearest the annotated one (None when no face was found)."""
    if not faces:
        return None
    centre = truth.mean(axis=0)
    face = min(faces, key=lambda f: np.linalg.norm(f.landmarks.mean(axis=0) - centre))
    error = np.linalg.norm(face.landmarks - truth, axis=1).mean()
    return float(error / np.linalg.norm(truth[36] - truth[45]))


#: side (pixels) of a contact sheet's tile
TILE = 320


def tile(image: np.ndarray, truth: np.ndarray, faces, label: str) -> np.ndarray:
    """(TILE, TILE, 3) uint8: the region around the annotated face, its landmarks in green,
    the nearest detected face's in red, and a label."""
    import cv2

    centre, reach = truth.mean(axis=0), 1.5 * np.ptp(truth, axis=0).max()
    x0, y0 = (centre - reach).astype(int)
    x1, y1 = (centre + reach).astype(int)
    h, w = image.shape[:2]
    crop = np.zeros((y1 - y0, x1 - x0, 3), np.uint8)
    ax0, ay0, ax1, ay1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if ax1 > ax0 and ay1 > ay0:
        crop[ay0 - y0 : ay1 - y0, ax0 - x0 : ax1 - x0] = image[ay0:ay1, ax0:ax1]
    scale = TILE / crop.shape[0]
    out = np.ascontiguousarray(cv2.resize(crop, (TILE, TILE), interpolation=cv2.INTER_AREA))
    marks = [(truth, (0, 255, 0))]
    if faces:
        near = min(faces, key=lambda f: np.linalg.norm(f.landmarks.mean(axis=0) - centre))
        marks.append((near.landmarks, (255, 0, 0)))
    for points, colour in marks:
        for x, y in (points - [x0, y0]) * scale:
            cv2.circle(out, (int(x), int(y)), 2, colour, -1)
    cv2.putText(out, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1)
    return out


def summary(rows: list[dict]) -> dict:
    """One variant's figures over its photos."""
    errors = [r["nme"] for r in rows if r["nme"] is not None and r["nme"] <= FOUND_NME]
    seconds = [r["seconds"] for r in rows]
    return {
        "photos": len(rows),
        "found": len(errors),
        "any_face": sum(r["nme"] is not None for r in rows),
        "median_nme": statistics.median(errors) if errors else None,
        "inter_ocular_px": statistics.median(r["inter_ocular"] for r in rows),
        "median_seconds": statistics.median(seconds),
        "worst_seconds": max(seconds),
    }


def markdown(result: dict) -> str:
    """The page's body from the results (``templates/face-detection.md.j2``)."""
    rows = [{"name": name, **result["variants"][name]} for name in result["variants"]]
    missed = {
        name: [r["photo"] for r in result["rows"][name] if not r["found"]]
        for name in result["rows"]
    }
    return pages.render_template(
        "face-detection",
        report=result,
        rows=rows,
        missed=missed,
        found_nme=result["found_nme"],
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--photos", type=int, default=100, help="Helen photos (100)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0

    from shapemetric.datasets.pts import read_pts
    from shapemetric.face.image_io import read_image
    from shapemetric.face.landmarks import detect_faces, load_detector

    record = pages.provenance(PAGE, argv)
    load_start = os.getloadavg()[0]
    load_seconds = load_detector()
    photos = sorted((FACES / "helen_test").glob("*.jpg"))[: args.photos]
    rows = {name: [] for name in VARIANTS}
    missed = {name: [] for name in VARIANTS}  # contact-sheet tiles of the missed photos
    for path in photos:
        pixels = read_image(path).pixels
        truth = read_pts(path.with_suffix(".pts"))
        for name, (turn, scale) in VARIANTS.items():
            image, points = variant(pixels, truth, turn, scale)
            start = time.perf_counter()
            faces = detect_faces(image)
            seconds = time.perf_counter() - start
            error = nme(faces, points)
            if (error is None or error > FOUND_NME) and len(missed[name]) < 12:
                label = f"{path.stem} NME {'-' if error is None else f'{error:.2f}'}"
                missed[name].append(tile(image, points, faces, label))
            rows[name].append(
                {
                    "photo": path.stem,
                    "nme": error,
                    "found": error is not None and error <= FOUND_NME,
                    "inter_ocular": float(np.linalg.norm(points[36] - points[45])),
                    "seconds": seconds,
                }
            )
        print(path.stem, " ".join(f"{r[-1]['found']:d}" for r in rows.values()), flush=True)
    for name, tiles in missed.items():
        if tiles:
            slug = name.replace("+", "plus ").replace("-", "minus ").replace("/", " of ")
            slug = "-".join(slug.split())
            runs.write_sheet(tiles, 4, PAGE.out_for(args.results) / f"missed-{slug}.jpg")
    result = {
        "provenance": record,
        "found_nme": FOUND_NME,
        "load_seconds": load_seconds,
        "variants": {name: summary(rows[name]) for name in VARIANTS},
        "load_average": {"start": load_start, "end": os.getloadavg()[0], "cores": os.cpu_count()},
        "rows": rows,
    }
    pages.write(PAGE, result, markdown(result), args.results)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
