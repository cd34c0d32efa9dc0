"""Content digests of inputs and of settings: what decides that an output is up to date."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

_CHUNK = 1 << 20


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes, hex (read in 1 MiB chunks: memory stays flat)."""
    h = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def bytes_digest(data: bytes) -> str:
    """SHA-256 of bytes, hex: the same as ``file_digest`` of a file holding them."""
    return hashlib.sha256(data).hexdigest()


def combined_digest(digests: list[str]) -> str:
    """One digest for several inputs (a pair): the digest itself for one input."""
    if len(digests) == 1:
        return digests[0]
    return hashlib.sha256("\n".join(digests).encode()).hexdigest()


#: settings that bound how a run goes, not what it writes: left out of the digest, so that
#: a rerun under another memory limit keeps the outputs already made
RUN_ONLY = ("memory_limit",)


def settings_digest(settings: dict) -> str:
    """A short digest of JSON-ready settings, independent of key order (``RUN_ONLY`` left
    out)."""
    kept = {k: v for k, v in settings.items() if k not in RUN_ONLY}
    text = json.dumps(kept, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def stat_key(paths: list[Path]) -> list[list[int]]:
    """(size in bytes, modification time in ns) of each input: a digest recorded with the
    same key is taken without reading the files again."""
    keys = []
    for path in paths:
        st = os.stat(path)
        keys.append([st.st_size, st.st_mtime_ns])
    return keys
