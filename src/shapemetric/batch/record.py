"""What a batch folder remembers: a journal of finished inputs (resume) and the results
table (``results.csv``, and ``results.parquet`` when pyarrow is installed).

The journal ``.shapemetric-batch.jsonl`` gets one JSON line per finished input, appended and
flushed as each finishes, so an interrupted run keeps everything done before it; the last
line of an input wins. ``results.csv`` is written atomically from the journal at the end of a
run, interrupted or not, so it is always whole.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

from shapemetric.files import atomic_path

JOURNAL = ".shapemetric-batch.jsonl"
RESULTS = "results.csv"
PARQUET = "results.parquet"

#: the columns every results table starts with
COLUMNS = ("input", "status", "error", "seconds")
#: kept in the journal for resume, at the end of the table
RECORD_COLUMNS = ("digest", "settings")


def is_batch_folder(folder: Path) -> bool:
    """Whether ``folder`` holds the journal of an earlier batch run."""
    return (folder / JOURNAL).is_file()


def read_journal(folder: Path) -> dict[str, dict]:
    """input key -> its last record; a line cut short by a crash is ignored."""
    path = folder / JOURNAL
    records: dict[str, dict] = {}
    if not path.is_file():
        return records
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            try:
                record = json.loads(line)
            except ValueError:
                continue
            if isinstance(record, dict) and "input" in record:
                records[record["input"]] = record
    return records


class Journal:
    """Appends records to the journal of ``folder``, one flushed line each."""

    def __init__(self, folder: Path):
        self.path = folder / JOURNAL
        self._handle = open(self.path, "a", encoding="utf-8")  # noqa: SIM115

    def add(self, record: dict) -> None:
        self._handle.write(json.dumps(record, default=str) + "\n")
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()


def compact_journal(folder: Path, records: dict[str, dict]) -> None:
    """Rewrite the journal with one line per input (atomically)."""
    with atomic_path(folder / JOURNAL) as tmp:
        with open(tmp, "w", encoding="utf-8") as handle:
            for record in records.values():
                handle.write(json.dumps(record, default=str) + "\n")


def _flatten(fields: dict, prefix: str = "") -> dict:
    """Nested dicts -> ``a_b`` columns; lists -> ``; ``-joined text; None -> empty; keys
    starting with ``_`` are left out."""
    flat = {}
    for key, value in fields.items():
        if key.startswith("_"):  # kept in the journal only
            continue
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "_"))
        elif isinstance(value, (list, tuple)):
            flat[name] = "; ".join(str(v) for v in value)
        elif value is None:
            flat[name] = ""
        else:
            flat[name] = value
    return flat


def table_rows(rows: list[dict]) -> tuple[list[str], list[dict]]:
    """Columns and flat rows of the results table: ``COLUMNS``, then every field in the
    order first seen, then ``RECORD_COLUMNS``."""
    flat = []
    for row in rows:
        item = {
            "input": row["input"],
            "status": row["status"],
            "error": row.get("error") or "",
            "seconds": round(float(row.get("seconds") or 0.0), 3),
        }
        item.update(_flatten(row.get("fields") or {}))
        item["digest"] = row.get("digest") or ""
        item["settings"] = row.get("settings") or ""
        flat.append(item)
    columns = list(COLUMNS)
    for item in flat:
        columns += [k for k in item if k not in columns and k not in RECORD_COLUMNS]
    return columns + list(RECORD_COLUMNS), flat


def write_results(folder: Path, rows: list[dict]) -> Path:
    """Write ``results.csv`` (atomically) and, with pyarrow, ``results.parquet``."""
    columns, flat = table_rows(rows)
    target = folder / RESULTS
    with atomic_path(target) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=columns, restval="")
            writer.writeheader()
            writer.writerows(flat)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return target
    table = pa.table({c: pa.array(_typed_column([r.get(c, "") for r in flat])) for c in columns})
    with atomic_path(folder / PARQUET) as tmp:
        pq.write_table(table, os.fspath(tmp))
    return target


def _typed_column(values: list) -> list:
    """A column for parquet: numbers stay numbers (an empty cell is null) when every filled
    cell is one; otherwise all text."""
    filled = [v for v in values if v != ""]
    if filled and all(isinstance(v, bool) for v in filled):
        return [None if v == "" else v for v in values]
    if filled and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in filled):
        as_float = any(isinstance(v, float) for v in filled)
        return [None if v == "" else (float(v) if as_float else v) for v in values]
    return [str(v) for v in values]


def read_results(path: str | os.PathLike) -> list[dict]:
    """The rows of a ``results.csv`` as dicts of text."""
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


class KeyedJournal:
    """Results already made in a folder, one flushed journal line per entry, each reused only
    under the same key (a digest of its input and settings): what lets a long evaluation
    resume where it stopped. ``fresh`` forgets the folder's earlier lines."""

    def __init__(self, folder: Path, fresh: bool = False):
        folder = Path(folder)
        if fresh and (folder / JOURNAL).exists():
            (folder / JOURNAL).unlink()
        self.earlier = read_journal(folder)
        self._journal = Journal(folder)

    def get(self, entry: str, key: str) -> dict | None:
        """The record of ``entry`` made under ``key``, or None."""
        found = self.earlier.get(entry)
        return found if found is not None and found.get("key") == key else None

    def add(self, entry: str, key: str, **payload) -> None:
        record = {"input": entry, "key": key, **payload}
        self._journal.add(record)
        self.earlier[entry] = record

    def close(self) -> None:
        self._journal.close()
