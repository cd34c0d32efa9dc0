"""Frames per second of video beautification (``shapemetric beautify clip.mp4 -o out.mp4``).

Run from the repository root::

    python benchmarks/video_timing.py [--frames 250] [--repeats 3] [--helen [NAME]]

The clip is made here, 640 x 480 at 25 frames/s with a mono AAC sound track, H.264: the
bundled astronaut photo (public domain), moving a little (a slow sway and zoom) with sensor-like
noise; with ``--helen``, a shared Helen test photo instead (297461011_1.jpg unless named;
research-only, read from ``../shared/data``, never copied). Each repeat runs `beautify_video`
on it end to end (decode, track, reshape, warp, encode, audio copy) after the detector's
models are loaded (their one-off load is reported apart). Printed, and written to
``benchmarks/out/video_timing/result.json``: frames/s of each repeat and their median, and the
median seconds per frame of each step.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from importlib.resources import files
from pathlib import Path

import numpy as np

from machine import describe

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "benchmarks" / "out" / "video_timing"
HELEN = REPO / ".." / "shared" / "data" / "faces" / "helen_test"
SIZE = (640, 480)
FPS = 25


def portrait(helen: str | None) -> np.ndarray:
    """The picture the clip is made of, letterboxed into 640 x 480, (480, 640, 3) uint8."""
    import cv2

    from shapemetric.face.image_io import read_image

    if helen:
        source = HELEN / helen
    else:
        source = files("shapemetric.data") / "astronaut.jpg"
    pixels = read_image(source).pixels
    w, h = SIZE
    scale = min(w / pixels.shape[1], h / pixels.shape[0])
    small = cv2.resize(pixels, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    frame = np.zeros((h, w, 3), np.uint8)
    y0, x0 = (h - small.shape[0]) // 2, (w - small.shape[1]) // 2
    frame[y0 : y0 + small.shape[0], x0 : x0 + small.shape[1]] = small
    return frame


def make_clip(path: Path, picture: np.ndarray, frames: int, seed: int = 0) -> None:
    """Write the benchmark clip: the picture swaying and zooming slowly, noise sigma 2."""
    import av
    import cv2

    rng = np.random.default_rng(seed)
    h, w = picture.shape[:2]
    with av.open(str(path), "w") as out:
        video = out.add_stream("libx264", rate=FPS, options={"crf": "18", "preset": "veryfast"})
        video.width, video.height, video.pix_fmt = w, h, "yuv420p"
        audio = out.add_stream("aac", rate=44100, layout="mono")
        for i in range(frames):
            t = i / FPS
            matrix = cv2.getRotationMatrix2D((w / 2, h / 2), 2 * np.sin(t), 1 + 0.04 * np.sin(t))
            matrix[:, 2] += (12 * np.sin(0.9 * t), 6 * np.sin(0.7 * t))
            moved = cv2.warpAffine(picture, matrix, (w, h), borderMode=cv2.BORDER_REFLECT)
            noisy = np.clip(moved + rng.normal(0, 2, moved.shape), 0, 255).astype(np.uint8)
            frame = av.VideoFrame.from_ndarray(noisy, format="rgb24")
            frame.pts = i
            for packet in video.encode(frame):
                out.mux(packet)
        rate = 44100
        tone = 0.2 * np.sin(2 * np.pi * 440 * np.arange(rate * frames // FPS) / rate)
        for k in range(0, len(tone), 1024):
            chunk = av.AudioFrame.from_ndarray(
                tone[None, k : k + 1024].astype(np.float32), format="fltp", layout="mono"
            )
            chunk.sample_rate, chunk.pts = rate, k
            for packet in audio.encode(chunk):
                out.mux(packet)
        for stream in (video, audio):
            for packet in stream.encode(None):
                out.mux(packet)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=250, help="frames in the clip")
    parser.add_argument("--repeats", type=int, default=3, help="runs over the clip")
    parser.add_argument(
        "--helen",
        nargs="?",
        const="297461011_1.jpg",
        help="a Helen test photo (file name), not the astronaut",
    )
    args = parser.parse_args(argv)

    from shapemetric import models
    from shapemetric.face.landmarks import DlibDetector
    from shapemetric.face.prior import FacePrior
    from shapemetric.face.video import beautify_video

    OUT.mkdir(parents=True, exist_ok=True)
    clip = OUT / "clip.mp4"
    make_clip(clip, portrait(args.helen), args.frames)
    prior = FacePrior.load(models.bundled(models.DEFAULTS["face"]) / "prior.npz")
    t0 = time.perf_counter()
    DlibDetector._load()
    load_seconds = time.perf_counter() - t0

    runs = []
    for k in range(args.repeats):
        report = beautify_video(clip, OUT / "beautified.mp4", prior).to_dict()
        runs.append(report)
        print(
            f"run {k + 1}: {report['frames']} frames, {report['frames_per_second']:.1f} frames/s "
            f"({report['frames_with_faces']} with a face, {report['faces_tracked']} tracked)",
            flush=True,
        )
    steps = [s for s in runs[0]["timings"] if s != "total"]
    per_frame = {
        s: statistics.median(r["timings"][s] / r["frames"] for r in runs) for s in [*steps, "total"]
    }
    result = {
        "machine": describe(),
        "clip": {
            "picture": f"helen {args.helen}" if args.helen else "astronaut",
            "width": SIZE[0],
            "height": SIZE[1],
            "frame_rate": FPS,
            "frames": args.frames,
        },
        "model_load_seconds": load_seconds,
        "frames_per_second": [r["frames_per_second"] for r in runs],
        "median_frames_per_second": statistics.median(r["frames_per_second"] for r in runs),
        "median_seconds_per_frame": per_frame,
        "runs": runs,
    }
    (OUT / "result.json").write_text(json.dumps(result, indent=1))
    print(
        f"median {result['median_frames_per_second']:.1f} frames/s at {SIZE[0]} x {SIZE[1]}; "
        "ms per frame: "
        + ", ".join(f"{s} {1000 * v:.1f}" for s, v in per_frame.items())
        + f"; model load {load_seconds:.1f} s (once)"
    )
    print(f"wrote {OUT / 'result.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
