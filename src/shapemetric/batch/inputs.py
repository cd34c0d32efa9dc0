"""The inputs of a batch run: a folder (searched recursively), a glob or a list file."""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path

from shapemetric.errors import InvalidInputError

#: suffixes of a text file that lists inputs, one a line
LIST_SUFFIXES = (".txt", ".lst", ".list")
_MAGIC = set("*?[")


@dataclass(frozen=True)
class Input:
    """One input of a batch.

    Attributes
    ----------
    path : Path
        The file as the user's folder, glob or list names it.
    relative : Path
        Its place below the input root: outputs mirror it below the output folder.
    """

    path: Path
    relative: Path


def is_many(spec: str | os.PathLike) -> bool:
    """Whether an input argument names many inputs: a folder, a glob or a list file."""
    text = str(spec)
    path = Path(text)
    if path.is_dir():
        return True
    if any(c in _MAGIC for c in text) and not path.exists():
        return True
    return path.is_file() and path.suffix.lower() in LIST_SUFFIXES


def _glob_root(pattern: str) -> Path:
    """The folder part of a glob before its first wildcard."""
    parts = Path(pattern).parts
    fixed = []
    for part in parts:
        if any(c in _MAGIC for c in part):
            break
        fixed.append(part)
    return Path(*fixed) if fixed else Path(".")


def _common_root(paths: list[Path]) -> Path:
    absolute = [str(p.resolve().parent) for p in paths]
    return Path(os.path.commonpath(absolute))


def read_list(path: Path) -> list[Path]:
    """The files a list file names, one a line; relative names are relative to the list's
    folder; blank lines and lines starting with # are ignored.

    Raises
    ------
    InvalidInputError
        An unreadable list, or one naming files that do not exist (all named at once).
    """
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise InvalidInputError(f"{path}: not a readable list of inputs ({error})") from None
    names = [line.strip() for line in lines if line.strip() and not line.lstrip().startswith("#")]
    files = [Path(n) if Path(n).is_absolute() else path.parent / n for n in names]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        shown = ", ".join(missing[:5]) + (
            f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        )
        raise InvalidInputError(f"{path}: {len(missing)} listed input(s) not found: {shown}")
    return files


def collect_inputs(spec: str | os.PathLike, suffixes: tuple[str, ...], what: str) -> list[Input]:
    """Every input that ``spec`` names, sorted by relative path.

    Parameters
    ----------
    spec : a folder (every file below it with one of ``suffixes``), a glob (``**`` for any
        depth) or a list file (``LIST_SUFFIXES``), one input per line.
    suffixes : lower-case suffixes with the dot, e.g. ``(".ply", ".obj")``; used for folders.
    what : the kind of input in messages, e.g. ``"meshes"``.

    Raises
    ------
    InvalidInputError
        Nothing found, or a list naming missing files.
    """
    text = str(spec)
    path = Path(text)
    if path.is_dir():
        root = path
        files = [p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in suffixes]
        files = [
            p for p in files if not any(part.startswith(".") for part in p.relative_to(root).parts)
        ]
    elif path.is_file() and path.suffix.lower() in LIST_SUFFIXES:
        files = read_list(path)
        root = _common_root(files) if files else path.parent
        files = [f.resolve() for f in files]
    else:
        root = _glob_root(text)
        files = [Path(p) for p in glob.glob(text, recursive=True) if Path(p).is_file()]
    if not files:
        raise InvalidInputError(f"{spec}: no {what} found ({', '.join(suffixes)})")
    found = [Input(p, Path(os.path.relpath(p.resolve(), root.resolve()))) for p in files]
    seen: dict[Path, Path] = {}
    for item in found:
        if item.relative in seen:
            raise InvalidInputError(f"{spec}: {seen[item.relative]} and {item.path} are one input")
        seen[item.relative] = item.path
    return sorted(found, key=lambda i: i.relative.as_posix())


def check_out_folder(out: Path, inputs: list[Input], spec: str | os.PathLike) -> None:
    """Refuse an output folder that is an input folder, lies inside one, or holds an input."""
    out = out.resolve()
    root = Path(str(spec))
    if root.is_dir() or (not root.exists() and "**" in str(spec)):
        base = (root if root.is_dir() else _glob_root(str(spec))).resolve()
        if out == base or base in out.parents:
            raise InvalidInputError(
                f"-o {out}: the output folder may not be inside the input folder"
            )
    for item in inputs:
        if out in item.path.resolve().parents:
            raise InvalidInputError(f"-o {out}: holds the input {item.path}; choose another folder")
