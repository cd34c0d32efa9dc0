"""Atomic output (write beside the target, then rename) and checked reading of .npz files."""

from __future__ import annotations

import contextlib
import errno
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


def _naming(error: OSError, target: Path) -> OSError:
    """``error`` again, naming ``target`` (the user's path) instead of a temporary one."""
    return OSError(error.errno, error.strerror or str(error), str(target))


def _is_under(name, folder: Path) -> bool:
    """Whether the file name of an OSError is ``folder`` or lies in it."""
    if not isinstance(name, (str, os.PathLike)):
        return False
    return Path(name) == folder or folder in Path(name).parents


#: separates the writing process's id from mkstemp's random part in a temporary file's name
_OWNER = "~"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _remove_stale(folder: Path, target: Path) -> None:
    """Remove the temporary files of ``target`` that a process which no longer runs left
    behind (killed before it could clean up)."""
    prefix = f".{target.name}."
    with contextlib.suppress(OSError):
        for path in folder.iterdir():
            name = path.name
            if not (name.startswith(prefix) and name.endswith(target.suffix)):
                continue
            owner = name[len(prefix) :].split(_OWNER, 1)[0]
            if owner.isdigit() and _OWNER in name and not _alive(int(owner)):
                with contextlib.suppress(OSError):
                    path.unlink()


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto the target on success.

    On any error the temporary file is removed and the target is left as it was.
    The temporary name keeps the target's suffix, for writers that look at it. An OSError
    while creating, writing (one naming the temporary file, or naming no file) or renaming
    names ``target``, never the temporary file.
    """
    target = Path(target)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(
            errno.ENOENT, f"the output folder {folder} does not exist", str(target)
        )
    _remove_stale(folder, target)
    try:
        handle, name = tempfile.mkstemp(
            prefix=f".{target.name}.{os.getpid()}{_OWNER}", suffix=target.suffix, dir=folder
        )
        os.close(handle)
    except OSError as error:
        raise _naming(error, target) from error
    temporary = Path(name)
    try:
        try:
            yield temporary
        except OSError as error:
            if _is_under(error.filename, temporary) or (
                error.filename is None and error.errno is not None
            ):
                raise _naming(error, target) from error
            raise
        try:
            os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes 0600; as open() makes
            os.replace(temporary, target)
        except OSError as error:
            raise _naming(error, target) from error
    finally:
        with contextlib.suppress(OSError):
            temporary.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_folder(
    target: str | os.PathLike, merge: bool = False, owned: tuple[str, ...] = ()
) -> Iterator[Path]:
    """Yield a new temporary folder beside ``target``; it becomes ``target`` on success.

    ``target`` must not exist or be an empty folder, unless ``merge``: then, on success, each
    entry of the temporary folder replaces the entry of the same name in ``target``, the
    entries named in ``owned`` (what this kind of writer writes) that this run did not write
    are removed, so that no earlier run's output is left beside this one's, and the other
    entries of ``target`` stay. On any error the temporary folder is removed and
    ``target`` is left as it was. An OSError while creating, writing (naming a file in the
    temporary folder) or renaming names ``target`` (or the file's place in it).
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    if target.exists() and not target.is_dir():
        raise InvalidInputError(f"{target}: exists and is not a folder")
    if target.exists() and any(target.iterdir()) and not merge:
        raise InvalidInputError(f"{target}: exists and is not an empty folder")
    if not parent.is_dir():
        raise InvalidInputError(f"{target}: the folder {parent} does not exist")
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=parent))
    except OSError as error:
        raise _naming(error, target) from error
    try:
        try:
            yield staging
        except OSError as error:
            if _is_under(error.filename, staging):
                inside = target / Path(error.filename).relative_to(staging)
                raise _naming(error, inside) from error
            raise
        if merge and target.is_dir() and any(target.iterdir()):
            try:
                written = {entry.name for entry in staging.iterdir()}
                for name in sorted(set(owned) - written):  # an earlier run's, not this one's
                    place = target / name
                    if place.is_dir() and not place.is_symlink():
                        shutil.rmtree(place)
                    elif place.exists() or place.is_symlink():
                        place.unlink()
                for entry in sorted(staging.iterdir()):
                    place = target / entry.name
                    if place.is_dir() and not place.is_symlink():
                        shutil.rmtree(place)
                    os.replace(entry, place)
            except OSError as error:
                raise _naming(error, target) from error
            return
        old = None
        try:
            os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes 0700; as mkdir() makes
            if target.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=parent))
                os.replace(target, old / target.name)
            os.replace(staging, target)
        except OSError as error:
            if old is not None and (old / target.name).exists():
                with contextlib.suppress(OSError):
                    os.replace(old / target.name, target)  # put the old folder back
            raise _naming(error, target) from error
        finally:
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def read_npz(path: str | os.PathLike, what: str) -> dict[str, np.ndarray]:
    """All arrays of an .npz file (no pickles), or a one-line InvalidInputError that names
    the file and says what it is not."""
    path = Path(path)
    if not path.exists():
        raise InvalidInputError(f"{path}: {what} file not found")
    if not path.is_file():
        raise InvalidInputError(f"{path}: is a folder, not a {what} (.npz) file")
    if not zipfile.is_zipfile(path):
        raise InvalidInputError(f"{path}: not a {what} (.npz) file: it is {_what_file(path)}")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except ValueError:
        raise InvalidInputError(
            f"{path}: not a {what} (.npz) file: it holds pickled Python objects, never read"
        ) from None
    except (OSError, TypeError, AttributeError, EOFError, zipfile.BadZipFile):
        raise InvalidInputError(f"{path}: not a {what} (.npz) file: a damaged archive") from None


#: the first bytes of files that are often given where an .npz is wanted -> what they are
_MAGIC = (
    (b"\x93NUMPY", "a single .npy array"),
    (b"ply", "a PLY file"),
    (b"OFF", "an OFF mesh"),
    (b"glTF", "a glTF (.glb) file"),
    (b"\x89PNG", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"HIERARCHY", "a BVH motion file"),
    (b"PK", "a damaged zip archive"),
    (b"\x80", "a Python pickle"),
)


def _what_file(path: Path) -> str:
    """What a file that is not an .npz archive seems to be, for messages."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(512)
    except OSError as error:
        return f"unreadable ({error.strerror})"
    if not head:
        return "empty"
    for magic, kind in _MAGIC:
        if head.startswith(magic):
            return kind
    if b"\0" in head:
        return "not an .npz archive of arrays"
    return "a text file, not an .npz archive of arrays"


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
