"""Atomic output (write beside the target, then rename) and checked reading of .npz files."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto the target on success.

    On any error the temporary file is removed and the target is left as it was.
    The temporary name keeps the target's suffix, for writers that look at it.
    """
    target = Path(target)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: output folder does not exist")
    handle, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=folder)
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes 0600; give what open() gives
        os.replace(temporary, target)
    finally:
        if temporary.exists():
            temporary.unlink()


@contextlib.contextmanager
def atomic_folder(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a new temporary folder beside ``target``; it becomes ``target`` on success.

    ``target`` must not exist or be an empty folder. On any error the temporary folder is
    removed and ``target`` is left as it was.
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise InvalidInputError(f"{target}: exists and is not an empty folder")
    if not parent.is_dir():
        raise InvalidInputError(f"{target}: the folder {parent} does not exist")
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=parent))
    try:
        yield staging
        os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes 0700; give what mkdir() gives
        if target.exists():
            target.rmdir()
        os.replace(staging, target)
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def read_npz(path: str | os.PathLike, what: str) -> dict[str, np.ndarray]:
    """All arrays of an .npz file (no pickles), or a one-line InvalidInputError naming the
    file as not a ``what`` file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise InvalidInputError(f"{path}: {what} file not found") from None
    except (OSError, ValueError, TypeError, AttributeError, EOFError, zipfile.BadZipFile) as exc:
        reason = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise InvalidInputError(f"{path}: not a {what} (.npz) file ({reason})") from None


def read_model_config(directory, fmt: str, version: int, what: str, retrain: str) -> dict:
    """The ``config.json`` of a model folder, checked for its format and version.

    Parameters
    ----------
    directory : the model folder.
    fmt, version : the expected ``"format"`` and ``"version"`` entries.
    what : a name for the model kind in messages, e.g. ``"shapemetric human prior"``.
    retrain : the command that makes a model of this version, for the version message.

    Raises
    ------
    InvalidInputError
        No config.json, an unreadable one, another format or another version (one line).
    """
    import json

    directory = Path(directory)
    path = directory / "config.json"
    if not path.is_file():
        raise InvalidInputError(f"{directory}: not a {what} (no config.json)")
    try:
        config = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise InvalidInputError(f"{path}: unreadable ({error})") from None
    if not isinstance(config, dict) or config.get("format") != fmt:
        raise InvalidInputError(f"{directory}: not a {what}")
    if config.get("version") != version:
        raise InvalidInputError(
            f"{directory}: model format version {config.get('version')!r}, this shapemetric "
            f"reads version {version}: retrain it with `{retrain}`"
        )
    return config


def save_torch(obj, path: str | os.PathLike) -> Path:
    """``torch.save`` onto ``path`` atomically, and byte-for-byte the same for the same
    object: saving to the temporary file directly would record its random name in the
    archive."""
    import io

    import torch

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buffer.getvalue())
    return path
