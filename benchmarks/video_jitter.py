"""Does a beautified video stay steady? Landmark jitter on synthetic clips with a known truth.

Run from the repository root (``make video-jitter``)::

    python benchmarks/video_jitter.py [--clips N] [--helen N] [--frames N] [--page-only]

Each clip is made from a still photo: the bundled astronaut (public domain) with ``--clips``
seeded camera paths, and ``--helen`` shared Helen test photos (research only: read from
``../shared/data``, never copied; their frames and clips stay in ``benchmarks/out/``) with one
path each. The still is scaled so that its face's outer eye corners (landmarks 36, 45) are
60 px apart, and its landmarks found once (``DlibDetector``): those are the truth, L0. A path
is a smooth affine camera (pan, zoom between about 1.2 and 2.2, a rotation of up to 10 degrees)
that takes the face out of the frame for about a second and back; frames of 640 x 360, 30 fps,
mild sensor noise, written as H.264 with PyAV, then decoded and beautified frame by frame with
``VideoBeautifier`` (the bundled prior, every part at weight 1), as ``shapemetric beautify``
does. Frame t's true landmarks are L0 mapped by its affine A_t, so every quantity below is
taken back to the still's coordinates by A_t's inverse (the camera undone), in units of the
still's inter-ocular distance (IOD, 60 px):

- **input jitter**: the error of the tracker's raw landmarks (the predictor's, each frame),
  ``e_t = A_t^-1(D_t) - L0``, and its RMS second difference ``e_{t+1} - 2 e_t + e_{t-1}``
  over the landmarks and the frames of each track (the error's frame-to-frame shake; a slow
  drift or a constant bias counts for nothing). The same for the smoothed landmarks S_t.
- **output jitter**: the same RMS second difference of the edit the warp applies,
  ``d_t = A_t^-1(T_t) - A_t^-1(S_t)`` with T_t the warp's landmark targets (where S_t is
  moved to). A feature the warp takes from S_t to T_t is seen at its true place plus d_t, so
  d_t's shake is what a viewer sees added; a steady edit has ``d_t`` constant in the still's
  frame. A frame with the face tracked but not reshaped counts with ``d_t = 0``.
  Target: no larger than the input jitter.
- **re-detected**: the predictor run again, in the tracked face's box, on the input frame
  and on the output frame; the RMS second difference of each's error (the output's truth is
  the true path moved by the intended edit, a constant in the still's frame, which a second
  difference does not see), over the frames that show the whole face (at the frame's edge
  the predictor, given half a face, has outliers on input and output alike).
- **coming back**: where the face left the frame and came back, the last frame showing the
  whole face (every true landmark half an IOD inside the frame) before it left against the
  first after: the distance (RMS over the landmarks) between the two frames' edits, between
  their beautified shapes in the face's own frame (the targets T_t mapped by the similarity
  that best takes S_t onto L0: no camera), and between their detected shapes (S_t, mapped the
  same way: what the predictor's error alone gives); beside the median frame-to-frame change
  of the edit and of the beautified shape within a track.
- **handovers**: a new track of the face in the frame after another one's last (a track lost
  and found again while the face stays in view): the edit's jump there.

The page gives the median over clips; the JSON every clip. Its pictures, of the astronaut's
first clip: a contact sheet of frames (input above, output below, around the exit and the
return), and the raw landmarks' error and the edit, frame by frame.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from _bench import pages
from shapemetric.files import atomic_path

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["video-jitter"]
FACES = REPO / ".." / "shared" / "data" / "faces"
ASTRONAUT = REPO / "src" / "shapemetric" / "data" / "astronaut.jpg"
SIZE = (640, 360)
"""Frame width, height, pixels."""
FPS = 30
IOD = 60.0
"""The still's inter-ocular distance (outer eye corners), pixels, after scaling."""
NOISE = 2.0
"""Sensor-like noise added to every frame, grey levels (sigma)."""
WHOLE_MARGIN = 0.5
"""A frame shows the whole face when every true landmark is this many inter-ocular distances
inside the frame's edges."""
SHEET = "sheet.jpg"
PLOT = "edit.png"


# ---------------------------------------------------------------------- the synthetic clip


def _smootherstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)


def camera_path(n: int, seed: int, landmarks: np.ndarray) -> tuple[np.ndarray, dict]:
    """(n, 2, 3) affines still -> frame, and the path's settings, for a seeded smooth path.

    The camera looks at the face, wanders (pan, zoom, rotation as slow sines of random phase),
    and between about frames 0.35 n and 0.65 n pans the face out of the frame (towards a
    random side), holds it out, and pans back."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    face = landmarks.mean(axis=0)
    radius = float(np.max(np.linalg.norm(landmarks - face, axis=1)))
    zoom = rng.uniform(1.5, 1.8) * (
        1
        + rng.uniform(0.15, 0.25)
        * np.sin(2 * np.pi * t / rng.uniform(4, 7) + rng.uniform(0, 2 * np.pi))
    )
    angle = np.deg2rad(rng.uniform(5, 10)) * np.sin(
        2 * np.pi * t / rng.uniform(3, 6) + rng.uniform(0, 2 * np.pi)
    )
    wander = np.stack(
        [
            rng.uniform(0.2, 0.5)
            * IOD
            * np.sin(2 * np.pi * t / rng.uniform(3, 6) + rng.uniform(0, 2 * np.pi))
            for _ in range(2)
        ],
        axis=1,
    )
    side = ["left", "right", "up", "down"][int(rng.integers(4))]
    direction = {"left": (1, 0), "right": (-1, 0), "up": (0, 1), "down": (0, -1)}[side]
    direction = np.asarray(direction, dtype=np.float64)  # camera moves this way: face the other
    out_at = int(n * rng.uniform(0.33, 0.38))
    ramp = int(rng.integers(20, 36))
    hold = int(rng.integers(25, 40))
    back_at = out_at + ramp + hold
    k = np.arange(n)
    bump = _smootherstep((k - out_at) / ramp) - _smootherstep((k - back_at) / ramp)
    affines = np.empty((n, 2, 3))
    centre = np.array(SIZE, dtype=np.float64) / 2
    for i in range(n):
        s = zoom[i]
        half = (SIZE[0] if direction[0] else SIZE[1]) / 2
        # far enough for every landmark to leave, whatever the rotation
        distance = half / s + 1.3 * radius + 20.0 / s
        look = face + wander[i] + bump[i] * distance * direction
        c, sn = np.cos(angle[i]), np.sin(angle[i])
        linear = s * np.array([[c, -sn], [sn, c]])
        affines[i, :, :2] = linear
        affines[i, :, 2] = centre - linear @ look
    settings = {
        "seed": seed,
        "frames": n,
        "exit_side": side,
        "exit_frame": out_at,
        "return_frame": back_at,
        "ramp_frames": ramp,
        "zoom_range": [float(zoom.min()), float(zoom.max())],
        "max_rotation_degrees": float(np.rad2deg(np.abs(angle).max())),
    }
    return affines, settings


def to_frame(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    return points @ affine[:, :2].T + affine[:, 2]


def to_still(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    return (points - affine[:, 2]) @ np.linalg.inv(affine[:, :2]).T


def write_clip(path: Path, still: np.ndarray, affines: np.ndarray, seed: int) -> None:
    """The still seen through each affine, with noise, as H.264 at FPS (PyAV)."""
    import av
    import cv2

    rng = np.random.default_rng(1000 + seed)
    fill = tuple(int(v) for v in np.median(still.reshape(-1, 3), axis=0))
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=FPS, options={"crf": "18", "preset": "veryfast"})
        stream.width, stream.height = SIZE
        stream.pix_fmt = "yuv420p"
        for k, affine in enumerate(affines):
            frame = cv2.warpAffine(
                still,
                affine,
                SIZE,
                flags=cv2.INTER_CUBIC,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=fill,
            )
            noisy = frame + rng.normal(0.0, NOISE, frame.shape)
            pixels = np.clip(np.round(noisy), 0, 255).astype(np.uint8)
            video = av.VideoFrame.from_ndarray(pixels, format="rgb24")
            video.pts = k
            for packet in stream.encode(video):
                out.mux(packet)
        for packet in stream.encode(None):
            out.mux(packet)


def decoded(path: Path):
    import av

    with av.open(str(path)) as container:
        for frame in container.decode(video=0):
            yield frame.to_ndarray(format="rgb24"), float(frame.time)


def prepared_still(path: Path, detector) -> tuple[np.ndarray, np.ndarray] | None:
    """The photo scaled so that its largest face's IOD is `IOD`, and that face's landmarks
    found again on the scaled photo; None without a face."""
    import cv2

    from shapemetric.face.image_io import read_image

    pixels = read_image(path).pixels
    faces = detector.detect(pixels)
    if not faces:
        return None
    iod = float(np.linalg.norm(faces[0].landmarks[36] - faces[0].landmarks[45]))
    scale = IOD / iod
    h, w = pixels.shape[:2]
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC
    small = cv2.resize(pixels, size, interpolation=interpolation)
    faces = detector.detect(small)
    if not faces:
        return None
    return small, faces[0].landmarks


# ---------------------------------------------------------------------- one clip


def run_clip(path: Path, affines: np.ndarray, truth: np.ndarray, prior, keep_frames=()) -> dict:
    """Beautify the clip frame by frame; per frame, the true face's tracked landmarks."""
    from shapemetric.face.landmarks import DlibDetector
    from shapemetric.face.video import VideoBeautifier

    beautifier = VideoBeautifier(prior)
    checker = DlibDetector()
    frames, kept = [], {}
    start = time.perf_counter()
    for k, (pixels, t) in enumerate(decoded(path)):
        result = beautifier.process(pixels, t)
        true = to_frame(truth, affines[k])
        iod = float(np.linalg.norm(true[36] - true[45]))
        margin = WHOLE_MARGIN * iod
        whole = bool(np.all(true >= margin) and np.all(true <= np.array(SIZE) - 1 - margin))
        record = {"whole": whole, "track": None, "others": 0}
        match = None
        for i, face in enumerate(result.faces):
            if np.linalg.norm(face.landmarks - true, axis=1).mean() < 0.5 * iod:
                match = i
            else:
                record["others"] += 1
        if match is not None:
            face = result.faces[match]
            after = result.landmarks_after[match] if result.reshaped else face.landmarks
            record.update(
                track=face.track_id,
                face=result.face_ids[match],
                raw=face.raw,
                smooth=face.landmarks,
                after=np.asarray(after),
                reshaped=bool(result.reshaped and np.any(after != face.landmarks)),
                redetected_in=checker.landmarks_in(pixels, face.box),
                redetected_out=checker.landmarks_in(result.pixels, face.box),
            )
        frames.append(record)
        if k in keep_frames:
            kept[k] = (pixels, result.pixels)
    seconds = time.perf_counter() - start
    return {"frames": frames, "kept": kept, "seconds": seconds, "counts": dict(beautifier.counts)}


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x**2, axis=-1)))) if len(x) else float("nan")


def _similarity(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(linear (2, 2), offset (2,)) of the similarity that best maps src onto dst (Umeyama)."""
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - ms, dst - md
    u, sv, vt = np.linalg.svd(b.T @ a)
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt))])
    rotation = u @ d @ vt
    scale = float(np.trace(np.diag(sv) @ d) / np.sum(a**2))
    linear = scale * rotation
    return linear, md - linear @ ms


def measures(run: dict, affines: np.ndarray, truth: np.ndarray) -> dict:
    """The clip's jitter, re-entry and coverage numbers (see the module docstring)."""
    frames = run["frames"]
    n = len(frames)
    unit = float(np.linalg.norm(truth[36] - truth[45]))
    series: dict[str, list] = {
        k: [None] * n for k in ("raw", "smooth", "edit", "target", "shape", "redet_in", "redet_out")
    }
    for k, f in enumerate(frames):
        if f["track"] is None:
            continue
        a = affines[k]
        smooth = to_still(f["smooth"], a)
        after = to_still(f["after"], a)
        series["raw"][k] = to_still(f["raw"], a) - truth
        series["smooth"][k] = smooth - truth
        series["edit"][k] = after - smooth
        linear, offset = _similarity(f["smooth"], truth)  # the face's own frame, no camera
        series["target"][k] = f["after"] @ linear.T + offset
        series["shape"][k] = f["smooth"] @ linear.T + offset
        series["redet_in"][k] = to_still(f["redetected_in"], a) - truth
        series["redet_out"][k] = to_still(f["redetected_out"], a) - truth
    tracks = [f["track"] for f in frames]

    def same(*ks):
        return (
            all(0 <= k < n and tracks[k] is not None for k in ks)
            and len({tracks[k] for k in ks}) == 1
        )

    triples = [k for k in range(1, n - 1) if same(k - 1, k, k + 1)]
    pairs = [k for k in range(n - 1) if same(k, k + 1)]

    whole = [k for k in triples if all(frames[j]["whole"] for j in (k - 1, k, k + 1))]

    def jitter(name):
        s = series[name]
        # the predictor run again on half a face at the frame's edge gives outliers (on the
        # input and the output alike) that decide an RMS: re-detections count where the
        # whole face is in the frame
        at = whole if name.startswith("redet") else triples
        return _rms(np.array([s[k + 1] - 2 * s[k] + s[k - 1] for k in at])) / unit

    def step(name):
        s = series[name]
        return _rms(np.array([s[k + 1] - s[k] for k in pairs])) / unit

    per_frame_steps = [
        float(np.sqrt(np.mean(np.sum((series["target"][k + 1] - series["target"][k]) ** 2, 1))))
        / unit
        for k in pairs
    ]
    edit_steps = [
        float(np.sqrt(np.mean(np.sum((series["edit"][k + 1] - series["edit"][k]) ** 2, 1)))) / unit
        for k in pairs
    ]
    order = list(dict.fromkeys(t for t in tracks if t is not None))
    # the face left and came back: its last whole-face frame before a stretch of frames
    # without it, against its first whole-face frame after
    returns = []
    for k in range(1, n):
        if tracks[k] is not None and tracks[k - 1] is None:
            before = [j for j in range(k) if tracks[j] is not None and frames[j]["whole"]]
            after = [j for j in range(k, n) if tracks[j] is not None and frames[j]["whole"]]
            if before and after and (not returns or before[-1] > returns[-1]["first_frame"]):
                kb, ka = before[-1], after[0]
                returns.append(
                    {
                        "last_frame": kb,
                        "first_frame": ka,
                        "same_track": tracks[kb] == tracks[ka],
                        "same_face": frames[ka]["face"] == frames[kb]["face"],
                        "shape_distance": _rms(series["target"][ka] - series["target"][kb]) / unit,
                        "edit_distance": _rms(series["edit"][ka] - series["edit"][kb]) / unit,
                        "detected_distance": _rms(series["shape"][ka] - series["shape"][kb]) / unit,
                    }
                )
    # a new track of the face in the frame after another one's last: the edit's jump
    handovers = [
        {"frame": k + 1, "edit_jump": _rms(series["edit"][k + 1] - series["edit"][k]) / unit}
        for k in range(n - 1)
        if tracks[k] is not None and tracks[k + 1] is not None and tracks[k] != tracks[k + 1]
    ]
    visible = sum(f["whole"] for f in frames)
    tracked_visible = sum(f["whole"] and f["track"] is not None for f in frames)
    edit_size = [_rms(series["edit"][k]) / unit for k in range(n) if series["edit"][k] is not None]
    return {
        "jitter": {name: jitter(name) for name in series if name not in ("target", "shape")},
        "step": {name: step(name) for name in series},
        "shape_step_median": statistics.median(per_frame_steps) if pairs else None,
        "edit_step_median": statistics.median(edit_steps) if pairs else None,
        "edit_step_max": max(edit_steps) if pairs else None,
        "edit_size_median": statistics.median(edit_size) if edit_size else None,
        "returns": returns,
        "handovers": handovers,
        "frames": n,
        "frames_visible": visible,
        "frames_visible_tracked": tracked_visible,
        "frames_tracked_partly_out": sum(
            (not f["whole"]) and f["track"] is not None for f in frames
        ),
        "frames_reshaped": sum(bool(f.get("reshaped")) for f in frames),
        "face_tracks": len(order),
        "other_tracks_frames": sum(f["others"] > 0 for f in frames),
        "seconds": run["seconds"],
        "counts": run["counts"],
    }


# ---------------------------------------------------------------------- the page


def _median(values):
    values = [v for v in values if v is not None and v == v]
    return statistics.median(values) if values else float("nan")


def summary(clips: list[dict]) -> dict:
    """Medians over clips (jitter), and over every return and handover of every clip."""
    m = [c["measures"] for c in clips]
    out = {
        name: _median(x["jitter"][name] for x in m)
        for name in ("raw", "smooth", "edit", "redet_in", "redet_out")
    }
    out["ratio"] = _median(x["jitter"]["edit"] / x["jitter"]["raw"] for x in m)
    out["ratio_max"] = max(x["jitter"]["edit"] / x["jitter"]["raw"] for x in m)
    returns = [r for x in m for r in x["returns"]]
    for name in ("shape", "detected", "edit"):
        values = [r[f"{name}_distance"] for r in returns]
        out[f"return_{name}"] = _median(values)
        out[f"return_{name}_max"] = max(values) if values else float("nan")
    out["returns"] = len(returns)
    out["returns_kept"] = sum(r["same_face"] for r in returns)
    jumps = [h["edit_jump"] for x in m for h in x["handovers"]]
    out["handovers"] = len(jumps)
    out["handover_jump"] = _median(jumps)
    out["handover_jump_max"] = max(jumps) if jumps else float("nan")
    out["shape_step"] = _median(x["shape_step_median"] for x in m)
    out["edit_step"] = _median(x["edit_step_median"] for x in m)
    out["edit_step_max"] = max(x["edit_step_max"] for x in m)
    out["edit_size"] = _median(x["edit_size_median"] for x in m)
    return out


def markdown(report: dict) -> str:
    """The page's body from the results (``templates/video-jitter.md.j2``)."""
    clips = report["clips"]
    return pages.render_template(
        "video-jitter",
        report=report,
        clips=clips,
        s=report["summary"],
        helen=sum(c["still"] != "astronaut" for c in clips),
        size=SIZE,
        fps=FPS,
        sheet=f"{PAGE.name}/{SHEET}",
        plot=f"{PAGE.name}/{PLOT}",
    )


def plot_clip(run: dict, affines: np.ndarray, truth: np.ndarray, path: Path) -> None:
    """The raw landmarks' error and the edit's size, frame by frame (still's frame / IOD)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    unit = float(np.linalg.norm(truth[36] - truth[45]))
    n = len(run["frames"])
    error, edit = np.full(n, np.nan), np.full(n, np.nan)
    for k, f in enumerate(run["frames"]):
        if f["track"] is not None:
            smooth = to_still(f["smooth"], affines[k])
            error[k] = _rms(to_still(f["raw"], affines[k]) - truth) / unit
            edit[k] = _rms(to_still(f["after"], affines[k]) - smooth) / unit
    figure, axis = plt.subplots(figsize=(8, 3), dpi=100)
    axis.plot(error, color="tab:red", lw=1, label="raw landmarks: error (RMS / IOD)")
    axis.plot(edit, color="tab:blue", lw=1.5, label="output: the edit (RMS / IOD)")
    gone = np.isnan(edit)
    axis.fill_between(
        np.arange(n),
        0,
        1,
        where=gone,
        color="0.9",
        transform=axis.get_xaxis_transform(),
        label="face not tracked",
    )
    axis.set_xlabel(f"frame ({FPS} fps)")
    axis.set_ylim(0, max(np.nanmax(error), np.nanmax(edit)) * 1.15)
    axis.legend(loc="upper left", fontsize=8, frameon=False)
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png")
    plt.close(figure)


def contact_sheet(kept: dict, path: Path) -> None:
    import cv2

    columns = []
    for k in sorted(kept):
        before, after = kept[k]
        column = np.vstack([before, after])
        column = cv2.resize(
            column, (column.shape[1] // 2, column.shape[0] // 2), interpolation=cv2.INTER_AREA
        )
        cv2.putText(
            column,
            f"frame {k}",
            (6, 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
        columns.append(column)
    sheet = np.hstack(columns)
    from shapemetric.face.image_io import write_image

    write_image(path, sheet)


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--clips", type=int, default=4, help="astronaut paths (4)")
    parser.add_argument("--helen", type=int, default=3, help="Helen photos, one path each (3)")
    parser.add_argument("--frames", type=int, default=240, help="frames a clip (240: 8 s)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0

    from shapemetric import models
    from shapemetric.face.image_io import write_image
    from shapemetric.face.landmarks import DlibDetector
    from shapemetric.face.prior import FacePrior

    record = pages.provenance(PAGE, argv)
    out = PAGE.out_for(args.results)
    out.mkdir(parents=True, exist_ok=True)
    prior = FacePrior.load(models.bundled(models.DEFAULTS["face"]) / "prior.npz")
    detector = DlibDetector()
    stills = [("astronaut", ASTRONAUT, seed) for seed in range(args.clips)]
    helen = sorted((FACES / "helen_test").glob("*.jpg"))
    stills += [(p.stem, p, 100 + i) for i, p in enumerate(helen[: args.helen])]
    clips = []
    for name, source, seed in stills:
        prepared = prepared_still(source, detector)
        if prepared is None:
            print(f"{name}: no face in the still; skipped")
            continue
        still, truth = prepared
        affines, path = camera_path(args.frames, seed, truth)
        clip = out / f"{name}_{seed}.mp4"
        write_clip(clip, still, affines, seed)
        n = args.frames
        keep = ()
        if name == "astronaut" and seed == 0:
            e, r, ramp = path["exit_frame"], path["return_frame"], path["ramp_frames"]
            keep = (e - 10, e + ramp // 3, r + ramp // 2, r + ramp + 2, min(n - 1, r + ramp + 40))
        run = run_clip(clip, affines, truth, prior, keep)
        m = measures(run, affines, truth)
        for k, (before, after) in run["kept"].items():
            write_image(out / f"{name}_{seed}_frame{k:03d}.png", np.vstack([before, after]))
        if run["kept"]:
            contact_sheet(run["kept"], PAGE.picture(SHEET, args.results))
            plot_clip(run, affines, truth, PAGE.picture(PLOT, args.results))
        clips.append({"still": name, "path": path, "measures": m})
        j = m["jitter"]
        returns = [
            (round(r["shape_distance"], 4), round(r["edit_distance"], 4)) for r in m["returns"]
        ]
        jumps = [(h["frame"], round(h["edit_jump"], 4)) for h in m["handovers"]]
        print(
            f"{name} seed {seed}: raw {j['raw']:.4f} smooth {j['smooth']:.4f} edit "
            f"{j['edit']:.4f}; returns (shape, edit) {returns}; handovers {jumps}; edit step "
            f"median {m['edit_step_median']:.4f} max {m['edit_step_max']:.4f}; "
            f"{m['face_tracks']} tracks ({m['seconds']:.0f} s)",
            flush=True,
        )
    report = {
        "provenance": record,
        "frames": args.frames,
        "summary": summary(clips),
        "clips": clips,
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
