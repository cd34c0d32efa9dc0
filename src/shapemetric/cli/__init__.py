"""Command line: parse arguments, call the library, write results. No logic of its own.

One module per verb group; ``_common`` holds what they share, and verbs never import each
other. Only the verb being run is imported (and only its options are built), so that
``shapemetric --help`` and a verb's start-up import nothing they do not use.
"""

from __future__ import annotations

import importlib
import sys

from shapemetric.cli._common import EXIT_BAD_INPUT, Parser, run_verb

#: verb -> (module of shapemetric.cli that configures it, one-line help)
VERBS = {
    "saliency": ("saliency", "per-vertex saliency of a mesh or point cloud (thesis ch. 3)"),
    "features": ("features", "well-separated salient feature points of a mesh (thesis §3.4.5)"),
    "viewpoint": ("viewpoint", "the views of a mesh that show the most saliency (Lee et al. 2005)"),
    "simplify": ("simplify", "fewer faces, detail kept where saliency is high (Lee et al. 2005)"),
    "evaluate": ("evaluate", "measure saliency and matching on benchmark data, and robustness"),
    "face": ("faces", "facial landmarks and face priors (thesis ch. 5)"),
    "beautify": ("faces", "beautify every face in a photo, part by part (thesis ch. 5)"),
    "serve": ("serve", "the face beautification app in the browser"),
    "match": ("match", "vertex correspondence between two shapes (spectral or learned)"),
    "learn": ("learn", "learn the unified saliency + matching metric (thesis ch. 4)"),
    "human": ("human", "human body shape and pose priors (thesis ch. 6)"),
    "models": ("models", "the trained models bundled with shapemetric"),
    "view": ("view", "turn results around in 3D in the browser, or share them as one HTML file"),
}


def build_parser(verbs=None) -> Parser:
    """The ``shapemetric`` parser; the options of ``verbs`` (default: all) are filled in."""
    from shapemetric import __version__

    parser = Parser(
        prog="shapemetric",
        description="Metric representations for shape analysis and synthesis: mesh saliency, "
        "learned saliency and matching, face beautification, human shape and pose priors.",
    )
    parser.add_argument("--version", action="version", version=f"shapemetric {__version__}")
    commands = parser.add_subparsers(
        dest="command", required=True, parser_class=Parser, metavar="COMMAND"
    )
    wanted = set(VERBS) if verbs is None else set(verbs)
    for verb, (module, help_text) in VERBS.items():
        sub = commands.add_parser(verb, help=help_text, description=help_text)
        if verb in wanted:
            importlib.import_module(f"shapemetric.cli.{module}").configure(verb, sub)
    return parser


def _verb(argv: list[str]) -> str | None:
    for token in argv:
        if not token.startswith("-"):
            return token if token in VERBS else None
    return None


def main(argv: list[str] | None = None) -> int:
    """Run ``shapemetric`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status:
    0 done, 2 bad input or a failed item, 130 interrupted."""
    argv = sys.argv[1:] if argv is None else list(argv)
    verb = _verb(argv)
    args = build_parser([] if verb is None else [verb]).parse_args(argv)
    args.argv = argv  # for the verbs that record their command line (learn train)
    return run_verb(args)


__all__ = ["EXIT_BAD_INPUT", "VERBS", "build_parser", "main"]
