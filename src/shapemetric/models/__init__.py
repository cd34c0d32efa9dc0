"""Trained models that ship inside the package, each in a folder with its card.

A bundled model is an ordinary model folder (a face prior file, a learned-metric folder, a
human-prior folder) plus ``MODEL.md`` (the card a person reads) and ``card.json`` (the same
facts for programs: data, the commands that made it, headline scores and the command that
measures them, licence, and the size and SHA-256 of every file). Files are checked against
their checksums before first use; a file that does not match is one clear error naming it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TypeVar

from shapemetric.errors import InvalidInputError

#: the folder the bundled models live in
FOLDER = Path(__file__).resolve().parent
#: the card of each model
CARD = "card.json"
README = "MODEL.md"
#: the model each job uses when none is given (``--model default`` names it too)
DEFAULTS = {
    "face": "face-prior-300w",
    "learned": "learned-metric",
    "human": "human-priors",
    "matching": "matching-descriptors",
}
#: what a user types for "the bundled model of this job"
DEFAULT_NAME = "default"


@dataclass(frozen=True)
class ModelCard:
    """A bundled model's card: ``fields`` is its ``card.json``."""

    name: str
    folder: Path
    fields: dict

    @property
    def job(self) -> str:
        return self.fields.get("job", "")

    @property
    def licence(self) -> str:
        return self.fields.get("licence", "")

    @property
    def size(self) -> int:
        """Bytes of the model's files (the cards not counted)."""
        return sum(int(f["bytes"]) for f in self.fields.get("files", {}).values())

    @property
    def headline(self) -> str:
        scores = self.fields.get("scores", {})
        return ", ".join(f"{k} {v}" for k, v in scores.items())


def _read_card(folder: Path) -> ModelCard:
    try:
        fields = json.loads((folder / CARD).read_text())
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"bundled model {folder.name}: unreadable {CARD} ({exc})") from None
    return ModelCard(folder.name, folder, fields)


def cards() -> list[ModelCard]:
    """The bundled models, by name."""
    return [_read_card(p) for p in sorted(FOLDER.iterdir()) if (p / CARD).is_file()]


def card(name: str) -> ModelCard:
    """The card of bundled model ``name``."""
    known = {c.name: c for c in cards()}
    if name not in known:
        choices = ", ".join(known) or "none in this installation"
        raise InvalidInputError(f"no bundled model {name!r}; bundled: {choices}")
    return known[name]


def sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@cache
def _verified(name: str) -> Path:
    model = card(name)
    files = model.fields.get("files", {})
    if not files:
        raise InvalidInputError(f"bundled model {name}: its card lists no files")
    for relative, entry in files.items():
        path = model.folder / relative
        if not path.is_file():
            raise InvalidInputError(f"bundled model {name}: {relative} is missing; reinstall")
        if sha256(path) != entry["sha256"]:
            raise InvalidInputError(
                f"bundled model {name}: {relative} does not match the checksum in its card "
                "(damaged or changed); reinstall shapemetric"
            )
    return model.folder


def bundled(name: str) -> Path:
    """The folder of bundled model ``name``, its files checked against their checksums once a
    process."""
    return _verified(name)


def default(job: str) -> Path:
    """The folder of the bundled model job ``job`` uses by default."""
    return bundled(DEFAULTS[job])


def export(name: str, target: str | os.PathLike, replace: bool = False) -> Path:
    """Copy bundled model ``name`` (files and cards) into the new or empty folder ``target``,
    an ordinary model folder from then on; ``replace``: into a non-empty folder, the model's
    files replacing those of the same names."""
    from shapemetric.files import atomic_folder

    source = bundled(name)
    with atomic_folder(target, merge=replace) as staging:
        for path in sorted(source.iterdir()):
            if path.name.startswith(("_", ".")):
                continue
            if path.is_dir():
                shutil.copytree(path, staging / path.name)
            else:
                shutil.copy2(path, staging / path.name)
    return Path(target)


def resolve(given: str | os.PathLike | None, job: str, hint: str = "the path of a model") -> Path:
    """The model folder or file of ``job`` that ``given`` names: the path itself, or the bundled
    default model of ``job`` (``DEFAULTS``) when ``given`` is None or ``"default"``.

    ``hint`` says, in the caller's terms, what to give instead when no default is bundled.
    """
    if job not in DEFAULTS:
        raise InvalidInputError(f"no models for job {job!r}; jobs: {', '.join(DEFAULTS)}")
    if given is not None and str(given) != DEFAULT_NAME:
        return Path(given)
    name = DEFAULTS[job]
    if name not in {c.name for c in cards()}:
        raise InvalidInputError(
            f"no {name} model is bundled with this installation, so this needs {hint}"
        )
    return bundled(name)


T = TypeVar("T")

#: (loader, resolved path) -> (stamp of its files, loaded model); the most recent first out
_CACHE: OrderedDict = OrderedDict()
#: loaded models kept at once (a batch worker needs one; a comparison a few)
CACHE_SIZE = 4


#: files up to this size are stamped by their content, larger ones by size and time
STAMP_BYTES = 1 << 20


def _stamp(path: Path) -> tuple:
    """What changes when a model's files do: for the file, or every file in the folder, its
    name, size and modification time, and the digest of a small one (a settings file
    rewritten within the clock's resolution)."""
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
    stamp = []
    for file in files:
        stat = file.stat()
        small = sha256(file) if stat.st_size <= STAMP_BYTES else None
        stamp.append((file.name, stat.st_size, stat.st_mtime_ns, small))
    return tuple(stamp)


def cached(path: str | os.PathLike, load: Callable[[Path], T]) -> T:
    """``load(path)``, read once a process while the files at ``path`` stay unchanged (the one
    model cache of every job: a batch worker reads each model once, not once per input)."""
    path = Path(path).resolve()
    key = (getattr(load, "__module__", ""), getattr(load, "__qualname__", repr(load)), str(path))
    stamp = _stamp(path) if path.exists() else None
    if key in _CACHE and _CACHE[key][0] == stamp and stamp is not None:
        _CACHE.move_to_end(key)
        return _CACHE[key][1]
    value = load(path)
    _CACHE[key] = (stamp, value)
    _CACHE.move_to_end(key)
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


__all__ = [
    "DEFAULTS",
    "DEFAULT_NAME",
    "ModelCard",
    "bundled",
    "cached",
    "card",
    "cards",
    "default",
    "export",
    "resolve",
    "sha256",
]
