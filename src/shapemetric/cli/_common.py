"""What every verb shares: the parser, error reporting, output checks, notes on stderr."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

#: the one overwrite rule of every verb, said in its help
FILE_RULE = "Existing output files are overwritten."
OVERWRITE_RULE = (
    "Existing output files are overwritten; a non-empty output folder is refused unless --force."
)
TRAIN_RULE = "The model folder must be new or empty, unless --resume continues the model in it."


class HelpFormatter(argparse.HelpFormatter):
    """Adds ``(default: ...)`` to every option that has a default worth showing (not None, not
    an off switch), so that defaults are written once, in the code."""

    def _get_help_string(self, action) -> str:
        text = action.help or ""
        if (
            "%(default)" in text
            or not action.option_strings
            or any(action.default is v for v in (None, False, argparse.SUPPRESS))
        ):
            return text
        return f"{text} (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line, exit status 2, and shows every
    option's default in its help."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def run_verb(args) -> int:
    """Run the parsed verb; report failures in one line (and, with ``--json``, as one JSON
    object on stdout) and return the exit status. SIGTERM ends a run as Ctrl-C does, so that
    its temporary files are removed on the way out."""
    from shapemetric.errors import InvalidInputError

    previous = _terminate_as_interrupt()
    _RUN["emitted"] = False
    try:
        return args.run(args)
    except BrokenPipeError:  # e.g. piped into `head` or `true`: end quietly
        _silence_stdout()
        return 0
    except (InvalidInputError, ImportError) as exc:
        return _fail(args, str(exc), EXIT_BAD_INPUT)
    except OSError as exc:  # unwritable output, full disk, permission denied
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(args, f"{where}{exc.strerror or exc}", EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        return _fail(args, "interrupted", EXIT_INTERRUPTED, prefix="shapemetric: ")
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _fail(args, message: str, status: int, prefix: str = "shapemetric: error: ") -> int:
    """The failure's line on stderr, and with ``--json`` a JSON object on stdout too (unless
    the run already printed its own, which then says what failed)."""
    print(f"{prefix}{message}", file=sys.stderr)
    if getattr(args, "json", False) and not _RUN["emitted"]:
        import json

        try:
            print(json.dumps({"error": message, "status": status}), flush=True)
        except (BrokenPipeError, ValueError):
            _silence_stdout()
    return status


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _terminate_as_interrupt():
    """Make SIGTERM raise KeyboardInterrupt in the main thread; the previous handler (None
    where signals cannot be set here, e.g. outside the main thread)."""
    try:
        return signal.signal(signal.SIGTERM, _raise_interrupt)
    except (ValueError, OSError):
        return None


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush finds no closed pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


#: what the running verb has done so far: "emitted", whether it printed a result line
_RUN = {"emitted": False}


def emit(text: str) -> None:
    """Print a result line to stdout (a closed pipe ends the run quietly)."""
    _RUN["emitted"] = True
    print(text, flush=True)


def note(args, text: str) -> None:
    """A human-readable summary on stderr, unless ``--quiet`` or ``--json``."""
    if not (getattr(args, "quiet", False) or getattr(args, "json", False)):
        print(text, file=sys.stderr)


def progress(args) -> bool:
    """Whether to show progress: not with --quiet or --json."""
    return not (getattr(args, "quiet", False) or getattr(args, "json", False))


def output(path: str | None, suffix: str, option: str, inputs: list[Path]) -> Path | None:
    """The checked output file of ``option``: right suffix, existing writable folder, not an
    input. An existing file is overwritten."""
    from shapemetric.errors import InvalidInputError

    if path is None:
        return None
    out = Path(path)
    folder = out.parent if str(out.parent) else Path(".")
    if out.suffix.lower() != suffix:
        raise InvalidInputError(f"{option} {out}: the file name should end in {suffix}")
    if not folder.is_dir():
        raise InvalidInputError(f"{option} {out}: the folder {out.parent} does not exist")
    if out.exists() and not out.is_file():
        raise InvalidInputError(f"{option} {out}: exists and is not a file")
    if not os.access(folder, os.W_OK):
        raise InvalidInputError(f"{option} {out}: the folder {folder} is not writable")
    if any(out.resolve() == p.resolve() for p in inputs):
        raise InvalidInputError(f"{option} {out}: refusing to overwrite the input")
    _check_writable(folder, f"{option} {out}")
    return out


def out_folder(
    path: str, option: str = "--out", force: bool = False, hint: str = "--force"
) -> Path:
    """The checked output folder of ``option``: new or empty (any folder with ``force``), with
    an existing parent; ``hint`` names the option that allows a non-empty one."""
    from shapemetric.errors import InvalidInputError

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"{option} {out}: exists and is not a folder")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise InvalidInputError(f"{option} {out}: the folder {out.parent} does not exist")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise InvalidInputError(f"{option} {out}: exists and is not empty (use {hint})")
    _check_writable(out if out.is_dir() else parent, f"{option} {out}")
    return out


def _check_writable(folder: Path, what: str) -> None:
    """Fail now, before any work, when nothing can be created in ``folder`` (a probe, since
    permission bits say nothing for root or for special file systems)."""
    import tempfile

    from shapemetric.errors import InvalidInputError

    try:
        Path(tempfile.mkdtemp(prefix=".shapemetric-probe-", dir=folder)).rmdir()
    except OSError as exc:
        raise InvalidInputError(f"{what}: cannot write there ({exc.strerror or exc})") from None


def resolve_model(given: str | None, job: str, option: str = "--model") -> Path:
    """The model folder or file an option names (``models.resolve``: the bundled one of ``job``
    when not given or ``default``)."""
    from shapemetric import models

    return models.resolve(given, job, f"{option} PATH")


def check_dimension(m: int, path, n_vertices: int) -> None:
    """``--m`` eigenvectors need m + 2 vertices: say so in the option's name."""
    from shapemetric.errors import InvalidInputError

    if m + 2 > n_vertices:
        raise InvalidInputError(
            f"--m {m}: {path} has {n_vertices} vertices, too few for {m} eigenvectors "
            f"(--m is at most {max(n_vertices - 2, 0)} here)"
        )


def check_renderer(picture: Path | None) -> None:
    """Fail at once, before any work, when a picture is asked for and pyvista is missing."""
    if picture is not None:
        from shapemetric.viz.render import _import_pyvista

        _import_pyvista()


def warn(args, warnings) -> None:
    """One ``shapemetric: warning:`` line per warning on stderr, unless ``--quiet``."""
    if not getattr(args, "quiet", False):
        for text in warnings:
            print(f"shapemetric: warning: {text}", file=sys.stderr)
