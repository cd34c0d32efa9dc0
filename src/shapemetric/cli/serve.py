"""``shapemetric serve``: the face beautification app in the browser."""

from __future__ import annotations

from shapemetric.cli import _common as common


def _port(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 < value < 65536:
        raise argparse.ArgumentTypeError(f"a port lies in 1-65535, got {value}")
    return value


def configure(verb: str, p) -> None:
    p.description = (
        "Serve the beautification app: upload a photo, move the part sliders, download the "
        "result. Stop with Ctrl-C."
    )
    p.add_argument(
        "--prior",
        help="face prior (.npz); the bundled face-prior-300w (research use only) when not given",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=_port, default=8000, help="port to listen on")
    common.add_quiet(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from shapemetric.errors import InvalidInputError
    from shapemetric.web.app import serve

    prior = common.face_prior(args.prior)
    try:
        serve(prior, host=args.host, port=args.port, quiet=args.quiet)
    except InvalidInputError as error:
        if str(error).startswith("cannot listen"):
            raise InvalidInputError(f"{error} (choose another --port or --host)") from None
        raise
    return 0
