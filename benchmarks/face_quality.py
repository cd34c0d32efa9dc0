"""Does a beautified photo look right? Measures of damage on the shared Helen photos.

Run from the repository root (``make face-quality``)::

    python benchmarks/face_quality.py [--photos N] [--page-only]

Each of the 100 shared Helen test photos (research only: read from ``../shared/data``, never
copied) is beautified with the defaults (the bundled prior, every part at weight 1), and then:

- **squeezed**: the fraction of face pixels (inside the convex hull of each face's input
  landmarks) where the output's area ratio, the Jacobian determinant of the map from input
  to output, is below 0.5 (squeezed to less than half, or folded). The map is the one the
  photo was warped with (`shapemetric.face.render.face_warp`), differentiated per pixel.
- **bending**: the RMS second derivative of the displacement over the face pixels, times the
  inter-ocular distance (dimensionless; 0 for a move that is affine over the face).
- **roughness**: of the jaw contour, before and after: the curve through the jaw landmarks
  (Catmull-Rom), mapped through the warp, resampled to 100 points by arc length; the RMS of
  the change of its turning angle from one point to the next (radians).
- **identity**: the distance between dlib's face descriptors (``dlib_face_recognition_resnet_
  model_v1`` of face-recognition-models) of the face in the input and in the output; the same
  person is below 0.6.
- **re-detection**: the mean distance between the landmarks detected on the output and the
  intended ones, over the inter-ocular distance.
- **reached**: how far the face's metric went towards its target M*:
  ``1 - |M(P_out) - M*| / |M(P) - M*|`` (Frobenius) with P_out the landmarks detected on the
  output (1: all the way, 0: not at all).
- **move made**: the fraction of the intended move the safe warp made.
- **detail**: fine detail kept (skin texture, eyelashes, stubble): the variance of the
  Laplacian of the grey image over the largest face's box in the input, and over the same
  content in the output (`shapemetric.face.warp.detail_kept`: the output pixels whose source
  lies in the box), output over input (1: all kept; a resampling blur lowers it, and so does
  a region the warp enlarges). Its contact sheet shows 1:1 crops where the most detail was
  lost, the input's at the same content, as an editor would look.
- **detail_fixed_box**: the same over the box's own pixels in both (the measure until now):
  it also counts content the warp moves across the box's edge, so a bit-exact copy moved by
  whole pixels can read well below or above 1.

Contact sheets of the 12 worst photos by each measure (before and after crops) go to
``benchmarks/out/face-quality/`` (not committed: the photos are research-only data).
"""

from __future__ import annotations

import statistics
import warnings
from pathlib import Path

import numpy as np

from _bench import pages, runs

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["face-quality"]
FACES = REPO / ".." / "shared" / "data" / "faces"
SQUEEZE = 0.5
"""Area ratio below which a pixel counts as squeezed."""

MEASURES = {
    "squeezed": ("fraction of face pixels squeezed below half their area or folded", "max"),
    "bending": ("RMS second derivative of the displacement x inter-ocular distance", "max"),
    "roughness_increase": ("jaw roughness after minus before, radians", "max"),
    "identity": ("face descriptor distance, input to output", "max"),
    "redetection": ("re-detected vs intended landmarks, NME", "max"),
    "reached": ("way to the target metric reached, 0-1", "min"),
    "move_made": ("fraction of the intended move made", "min"),
    "detail": ("Laplacian variance of the face box's content, output over input", "min"),
    "detail_fixed_box": ("the same over the box's own pixels (content moving across it)", "min"),
}
"""name -> (what it is, which end is worst)."""


def _dlib_models():
    import dlib

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        import face_recognition_models as frm
    return (
        dlib,
        dlib.shape_predictor(frm.pose_predictor_model_location()),
        dlib.face_recognition_model_v1(frm.face_recognition_model_location()),
    )


def _descriptor(models, pixels, box) -> np.ndarray:
    dlib, predictor, recogniser = models
    rect = dlib.rectangle(*[int(round(v)) for v in box])
    shape = predictor(np.ascontiguousarray(pixels), rect)
    return np.array(recogniser.compute_face_descriptor(np.ascontiguousarray(pixels), shape))


def _hull_mask(shape, landmark_sets) -> np.ndarray:
    import cv2

    mask = np.zeros(shape, np.uint8)
    for points in landmark_sets:
        hull = cv2.convexHull(np.round(points).astype(np.int32))
        cv2.fillConvexPoly(mask, hull, 1)
    return mask.astype(bool)


def _bending(mx, my, mask, iod) -> float:
    h, w = mx.shape
    dx = mx - np.arange(w)[None]
    dy = my - np.arange(h)[:, None]
    total = np.zeros((h, w))
    for d in (dx, dy):
        gy, gx = np.gradient(d)
        gyy, gyx = np.gradient(gy)
        gxy, gxx = np.gradient(gx)
        total += gxx**2 + gxy**2 + gyx**2 + gyy**2
    return float(np.sqrt(total[mask].mean()) * iod)


def _sample(m, points):
    from scipy.ndimage import map_coordinates

    return map_coordinates(m, [points[:, 1], points[:, 0]], order=1, mode="nearest")


def _forward(mx, my, points, iterations=30):
    """Output positions of input points: solve B(v) = x by fixed-point iteration."""
    v = points.copy()
    for _ in range(iterations):
        b = np.column_stack([_sample(mx, v), _sample(my, v)])
        v = v - (b - points)
    return v


def _jaw_curve(landmarks, per_segment=8):
    from shapemetric.face.moves import _catmull_rom_weights

    c = landmarks[0:17]
    ext = np.vstack([2 * c[0] - c[1], c, 2 * c[-1] - c[-2]])
    weights = _catmull_rom_weights(per_segment)
    out = [c[:1]]
    for i in range(16):
        out.append(weights @ ext[i : i + 4])
        out.append(c[i + 1 : i + 2])
    return np.vstack(out)


def _roughness(curve, n=100) -> float:
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    resampled = np.column_stack([np.interp(t, s, curve[:, 0]), np.interp(t, s, curve[:, 1])])
    d = np.diff(resampled, axis=0)
    angle = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    turning = np.diff(angle)
    return float(np.sqrt(np.mean(np.diff(turning) ** 2)))


def _crop(pixels, box, side=240):
    import cv2

    x0, y0, x1, y1 = box
    c, half = np.array([(x0 + x1) / 2, (y0 + y1) / 2]), 0.7 * max(x1 - x0, y1 - y0)
    h, w = pixels.shape[:2]
    a = np.clip(np.round(c - half).astype(int), 0, [w, h])
    b = np.clip(np.round(c + half).astype(int), 0, [w, h])
    return cv2.resize(pixels[a[1] : b[1], a[0] : b[0]], (side, side))


def _native_crop(pixels, centre, side=240):
    """A ``side`` x ``side`` crop about ``centre`` (x, y), at 1:1 (no resampling)."""
    h, w = pixels.shape[:2]
    cx = int(np.clip(round(centre[0]) - side // 2, 0, max(w - side, 0)))
    cy = int(np.clip(round(centre[1]) - side // 2, 0, max(h - side, 0)))
    crop = np.zeros((side, side, 3), dtype=np.uint8)
    part = pixels[cy : cy + side, cx : cx + side]
    crop[: part.shape[0], : part.shape[1]] = part
    return crop


def _most_lost(before, after, warp, box, side=61) -> tuple[np.ndarray, np.ndarray]:
    """Where the box's content lost the most detail: the output pixel (x, y) whose
    neighbourhood (``side`` pixels) has the largest drop of squared Laplacian below its
    source's, and that source in the input."""
    import cv2

    def energy(pixels):
        grey = cv2.cvtColor(np.ascontiguousarray(pixels), cv2.COLOR_RGB2GRAY)
        return cv2.blur(cv2.Laplacian(grey, cv2.CV_32F) ** 2, (side, side))

    mx, my = warp.full(before.shape[:2])
    source = cv2.remap(energy(before), mx, my, cv2.INTER_LINEAR)
    loss = np.where(warp.sources_inside(before.shape[:2], box), source - energy(after), -np.inf)
    y, x = np.unravel_index(int(np.argmax(loss)), loss.shape)
    return np.array([x, y], dtype=float), np.array([mx[y, x], my[y, x]], dtype=float)


def _detail(pixels, box) -> float:
    """Variance of the Laplacian of the grey image inside ``box`` (pixels)."""
    import cv2

    x0, y0, x1, y1 = (int(round(v)) for v in box)
    h, w = pixels.shape[:2]
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    grey = cv2.cvtColor(np.ascontiguousarray(pixels[y0:y1, x0:x1]), cv2.COLOR_RGB2GRAY)
    return float(cv2.Laplacian(grey, cv2.CV_64F).var())


def _contact_sheet(rows, measure, worst, out: Path) -> None:
    import cv2

    ranked = sorted(rows, key=lambda r: r[measure], reverse=worst == "max")[:12]
    tiles = []
    native = measure.startswith("detail")  # fine detail is judged at 1:1
    for r in ranked:
        before, after = (
            (r["_before_1to1"], r["_after_1to1"]) if native else (r["_before"], r["_after"])
        )
        pair = np.hstack([before, after]).copy()
        label = f"{r['photo']} {measure}={r[measure]:.3g}"
        cv2.putText(pair, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1)
        tiles.append(pair)
    runs.write_sheet(tiles, 3, out / f"worst-{measure}.jpg")


def _measure(path, prior, models, detector) -> dict | None:
    from shapemetric.errors import InvalidInputError
    from shapemetric.face.image_io import read_image
    from shapemetric.face.metric import projection_metric
    from shapemetric.face.render import face_warp
    from shapemetric.face.session import FaceSession
    from shapemetric.face.warp import detail_kept

    photo = read_image(path)
    try:
        session = FaceSession(photo, prior, detector)
    except InvalidInputError:
        return None
    out = session.render()
    faces = session.faces
    shape = photo.pixels.shape[:2]
    moving = [i for i, f in enumerate(faces) if np.any(f.landmarks != f.landmarks_after)]
    warp = face_warp(  # the map the photo was warped with (the moving faces' support)
        shape,
        [f.box for f in faces],
        [f.landmarks for f in faces],
        [f.landmarks_after for f in faces],
        moving=moving or None,  # none moving: an identity map either way
    )
    mx, my = warp.full(shape)
    gy_x, gx_x = np.gradient(mx)
    gy_y, gx_y = np.gradient(my)
    det = gx_x * gy_y - gy_x * gx_y  # backward map; the area ratio is its reciprocal
    mask = _hull_mask(shape, [f.landmarks for f in faces])
    squeezed = (det > 1.0 / SQUEEZE) | (det <= 0.0)
    face = faces[0]  # the largest face: the one the per-face measures describe
    p, after = face.landmarks, face.landmarks_after
    iod = float(np.linalg.norm(p[36] - p[45]))
    jaw_before = _jaw_curve(p)
    jaw_after = _forward(mx, my, jaw_before)
    found = detector.detect(out)
    if found:
        near = min(found, key=lambda f: np.linalg.norm(f.landmarks.mean(0) - after.mean(0)))
        redetected = near.landmarks
    else:
        redetected = after
    m_star = face.beautified.metric_star
    start = np.linalg.norm(projection_metric(p) - m_star)
    reached = 1.0 - np.linalg.norm(projection_metric(redetected) - m_star) / max(start, 1e-12)
    rough_before, rough_after = _roughness(jaw_before), _roughness(jaw_after)
    lost_at, lost_from = _most_lost(photo.pixels, out, warp, face.box)
    return {
        "photo": path.name,
        "faces": len(faces),
        "squeezed": float(squeezed[mask].mean()),
        "smallest_area_ratio": float(1.0 / det[mask].max()) if det[mask].min() > 0 else 0.0,
        "bending": _bending(mx, my, mask, iod),
        "roughness_before": rough_before,
        "roughness_after": rough_after,
        "roughness_increase": rough_after - rough_before,
        "identity": float(
            np.linalg.norm(
                _descriptor(models, photo.pixels, face.box) - _descriptor(models, out, face.box)
            )
        ),
        "redetection": float(np.linalg.norm(redetected - after, axis=1).mean() / iod),
        "reached": float(reached),
        "move_made": float(face.fraction),
        "detail": detail_kept(photo.pixels, out, warp, face.box),
        "detail_fixed_box": _detail(out, face.box) / max(_detail(photo.pixels, face.box), 1e-12),
        "_before": _crop(photo.pixels, face.box),
        "_before_1to1": _native_crop(photo.pixels, lost_from),
        "_after_1to1": _native_crop(out, lost_at),
        "_after": _crop(out, face.box),
    }


def markdown(result: dict) -> str:
    """The page's body from the results (``templates/face-quality.md.j2``)."""
    rows = result["rows"]
    measures = []
    for name, (what, worst) in MEASURES.items():
        values = [r[name] for r in rows]
        end = max(values) if worst == "max" else min(values)
        measures.append(
            {"name": name, "median": statistics.median(values), "worst": end, "what": what}
        )
    medians = {
        name: statistics.median(r[name] for r in rows)
        for name in ("identity", "roughness_before", "roughness_after")
    }
    counts = {
        "squeezed": sum(r["squeezed"] > 0 for r in rows),
        "another_person": sum(r["identity"] >= 0.6 for r in rows),
        "whole_move": sum(r["move_made"] == 1.0 for r in rows),
        "detail_85": sum(r["detail"] < 0.85 for r in rows),
        "detail_92": sum(r["detail"] < 0.92 for r in rows),
        "fixed_box_85": sum(r["detail_fixed_box"] < 0.85 for r in rows),
        "fixed_box_92": sum(r["detail_fixed_box"] < 0.92 for r in rows),
    }
    return pages.render_template(
        "face-quality",
        report=result,
        found=len(rows),
        measures=measures,
        medians=medians,
        counts=counts,
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--photos", type=int, default=100, help="Helen photos (100)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0

    from shapemetric.face import load_prior
    from shapemetric.face.landmarks import DlibDetector
    from shapemetric.progress import progress_bar

    record = pages.provenance(PAGE, argv)
    prior = load_prior()
    models, detector = _dlib_models(), DlibDetector()
    paths = sorted((FACES / "helen_test").glob("*.jpg"))[: args.photos]
    rows = []
    with progress_bar(len(paths), "photos", True, unit="photo") as bar:
        for path in paths:
            row = _measure(path, prior, models, detector)
            if row is not None:
                rows.append(row)
            bar.update(1)
    out = PAGE.out_for(args.results)
    for name, (_, worst) in MEASURES.items():
        _contact_sheet(rows, name, worst, out)
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    result = {"provenance": record, "photos": len(paths), "rows": clean}
    pages.write(PAGE, result, markdown(result), args.results)
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
