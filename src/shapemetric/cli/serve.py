"""``shapemetric serve``: the face beautification app in the browser."""

from __future__ import annotations

from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts


def _port(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 < value < 65536:
        raise argparse.ArgumentTypeError(f"a port lies in 1-65535, got {value}")
    return value


def _number(low: float, high: float | None = None, integer: bool = False):
    """An argparse type: a number above ``low`` and at most ``high``."""
    import argparse

    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            kind = "a whole number" if integer else "a number"
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
        if not value > low or (high is not None and value > high):
            bound = f"above {low:g}" + (f" and at most {high:g}" if high is not None else "")
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text}")
        return value

    return parse


def _count(text: str) -> int:
    """An argparse type: a whole number >= 0."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def configure(verb: str, p) -> None:
    from shapemetric.web import limits

    p.description = (
        "Serve the beautification app: upload a photo, move the part sliders, download the "
        "result; or beautify the camera live. Stop with Ctrl-C. Photos stay in memory only; a "
        "photo is forgotten after --idle-minutes without use, never sooner, and when "
        "--session-memory is full new uploads are asked to come back later (503). The camera "
        "needs the page opened at localhost or over HTTPS (browsers allow cameras only there)."
    )
    p.add_argument(
        "--prior",
        help="face prior (.npz); the bundled face-prior-300w (research use only) when not given",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=_port, default=8000, help="port to listen on")
    p.add_argument(
        "--max-upload-mb",
        type=_number(0),
        default=limits.MAX_UPLOAD_BYTES // 1_000_000,
        metavar="MB",
        help="largest upload, megabytes",
    )
    p.add_argument(
        "--max-megapixels",
        type=_number(0),
        default=limits.MAX_PIXELS // 1_000_000,
        metavar="MP",
        help="largest photo, megapixels; at most the library's limit for any photo",
    )
    p.add_argument(
        "--session-memory",
        type=_number(0),
        default=limits.MAX_SESSION_BYTES // 1_000_000,
        metavar="MB",
        help="memory for all photos being edited, megabytes; each takes 3 bytes a pixel plus "
        f"{limits.SESSION_OVERHEAD_BYTES / 1e6:g} MB",
    )
    p.add_argument(
        "--idle-minutes",
        type=_number(0),
        default=round(limits.IDLE_SECONDS / 60),
        metavar="MIN",
        help="a photo is forgotten after this long without use, minutes",
    )
    p.add_argument(
        "--workers",
        type=_number(0, integer=True),
        default=limits.WORKERS,
        help="detections and renders at once; renders of photos being edited go first",
    )
    p.add_argument(
        "--max-cameras",
        type=_count,
        default=limits.MAX_CAMERAS,
        metavar="N",
        help="camera streams beautified at once (0 turns camera mode off); one more is "
        "refused until one stops. Camera frames use at most workers - 1 workers (at least 1)",
    )
    opts.add_quiet(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from shapemetric.errors import InvalidInputError
    from shapemetric.face.image_io import MAX_PIXELS
    from shapemetric.web.app import serve

    if args.max_megapixels * 1e6 > MAX_PIXELS:
        raise InvalidInputError(
            f"--max-megapixels {args.max_megapixels:g}: at most {MAX_PIXELS / 1e6:g}, the "
            "library's limit for any photo"
        )
    from shapemetric.face.prior import load_prior

    prior = load_prior(common.resolve_model(args.prior, "face", "--prior"))
    try:
        serve(
            prior,
            host=args.host,
            port=args.port,
            quiet=args.quiet,
            max_upload_bytes=round(args.max_upload_mb * 1e6),
            max_pixels=round(args.max_megapixels * 1e6),
            max_session_bytes=round(args.session_memory * 1e6),
            idle_seconds=args.idle_minutes * 60,
            workers=args.workers,
            max_cameras=args.max_cameras,
        )
    except InvalidInputError as error:
        if str(error).startswith("cannot listen"):
            raise InvalidInputError(f"{error} (choose another --port or --host)") from None
        raise
    return 0
