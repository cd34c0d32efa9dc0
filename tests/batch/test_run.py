"""The batch machinery on a toy job: resume, isolation, the table, interrupts, bytes mode,
a Dask LocalCluster giving the local run's results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shapemetric.batch import Task, run_batch
from shapemetric.batch.record import JOURNAL, read_journal, read_results
from shapemetric.errors import InvalidInputError


def count_job(inputs, outputs, settings):
    """Writes the input's size and its settings; counts its calls in a file beside the input."""
    data = Path(inputs[0]).read_bytes()
    if data.startswith(b"bad"):
        raise InvalidInputError(f"{inputs[0]}: broken on purpose")
    if data.startswith(b"stop"):
        raise KeyboardInterrupt  # as Ctrl-C arrives during this input
    if data.startswith(b"crash"):
        import os

        os._exit(3)  # the worker process dies, as on a segfault or the OOM killer
    if data.startswith(b"bug"):
        raise ZeroDivisionError("division by zero")
    counter = Path(settings["counter"])
    if counter.parent.is_dir():  # the local runs count; the bytes mode sees no such folder
        with open(counter, "a") as handle:
            handle.write(Path(inputs[0]).name + "\n")
    Path(outputs["out"]).write_text(json.dumps({"size": len(data), "scale": settings["scale"]}))
    return {"size": len(data), "warnings": []}


def _tasks(folder: Path, out: Path, names, scale=1):
    return [
        Task(
            name,
            (str(folder / name),),
            {"out": str(out / (name + ".json"))},
            {"scale": scale, "counter": str(folder.parent / "calls.txt")},
        )
        for name in names
    ]


@pytest.fixture
def inputs(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    for name, text in (("a", b"aaaa"), ("b", b"bb"), ("c", b"bad input"), ("d", b"bug")):
        (folder / name).write_bytes(text)
    return folder


def _calls(folder: Path) -> list[str]:
    path = folder.parent / "calls.txt"
    return path.read_text().split() if path.exists() else []


def test_one_failure_never_stops_the_others_and_each_has_its_reason(inputs, tmp_path):
    out = tmp_path / "out"
    report = run_batch(_tasks(inputs, out, "abcd"), count_job, out)
    rows = {r["input"]: r for r in read_results(out / "results.csv")}
    assert [r["status"] for r in report.rows] == ["done", "done", "failed", "failed"]
    assert rows["a"]["size"] == "4" and rows["b"]["size"] == "2"
    assert "broken on purpose" in rows["c"]["error"]
    assert rows["d"]["error"] == "ZeroDivisionError: division by zero"
    assert list(rows["a"])[:4] == ["input", "status", "error", "seconds"]
    assert json.loads((out / "a.json").read_text())["size"] == 4


def test_a_rerun_skips_what_is_done_and_redoes_changes(inputs, tmp_path):
    out = tmp_path / "out"
    run_batch(_tasks(inputs, out, "ab"), count_job, out)
    assert _calls(inputs) == ["a", "b"]
    again = run_batch(_tasks(inputs, out, "ab"), count_job, out)
    assert _calls(inputs) == ["a", "b"]  # nothing recomputed
    assert [r["status"] for r in again.rows] == ["skipped", "skipped"]
    assert [r["status"] for r in read_results(out / "results.csv")] == ["skipped", "skipped"]
    (inputs / "a").write_bytes(b"other content")  # new content: redone
    run_batch(_tasks(inputs, out, "ab"), count_job, out)
    assert _calls(inputs) == ["a", "b", "a"]
    run_batch(_tasks(inputs, out, "ab", scale=2), count_job, out)  # new settings: all redone
    assert _calls(inputs) == ["a", "b", "a", "a", "b"]
    run_batch(_tasks(inputs, out, "ab", scale=2), count_job, out, force=True)
    assert _calls(inputs) == ["a", "b", "a", "a", "b", "a", "b"]
    (out / "b.json").unlink()  # a missing output is redone
    run_batch(_tasks(inputs, out, "ab", scale=2), count_job, out)
    assert _calls(inputs)[-1] == "b" and len(_calls(inputs)) == 8


def test_a_touched_input_of_the_same_content_is_still_skipped(inputs, tmp_path):
    import os

    out = tmp_path / "out"
    run_batch(_tasks(inputs, out, "a"), count_job, out)
    os.utime(inputs / "a", ns=(1, 1))
    assert run_batch(_tasks(inputs, out, "a"), count_job, out).rows[0]["status"] == "skipped"
    assert _calls(inputs) == ["a"]


def test_an_interrupt_keeps_finished_work_and_a_whole_table(inputs, tmp_path):
    out = tmp_path / "out"
    (inputs / "b").write_bytes(b"stop")
    report = run_batch(_tasks(inputs, out, "abc"), count_job, out)
    assert report.interrupted
    assert [r["input"] for r in read_results(out / "results.csv")] == ["a"]
    assert list(read_journal(out)) == ["a"]
    (inputs / "b").write_bytes(b"bb")
    resumed = run_batch(_tasks(inputs, out, "ab"), count_job, out)
    assert [r["status"] for r in resumed.rows] == ["skipped", "done"]


def test_a_line_cut_short_in_the_journal_is_ignored(inputs, tmp_path):
    out = tmp_path / "out"
    run_batch(_tasks(inputs, out, "a"), count_job, out)
    with open(out / JOURNAL, "a") as handle:
        handle.write('{"input": "b", "sta')
    assert list(read_journal(out)) == ["a"]


def test_local_processes_give_the_in_process_results(inputs, tmp_path):
    one = run_batch(_tasks(inputs, tmp_path / "one", "abcd"), count_job, tmp_path / "one")
    two = run_batch(
        _tasks(inputs, tmp_path / "two", "abcd"), count_job, tmp_path / "two", workers=2
    )
    assert [(r["status"], r["error"], r["fields"].get("size")) for r in one.rows] == [
        (r["status"], r["error"], r["fields"].get("size")) for r in two.rows
    ]
    assert (tmp_path / "one" / "a.json").read_text() == (tmp_path / "two" / "a.json").read_text()


def test_a_worker_process_that_dies_fails_its_input_not_the_run(inputs, tmp_path):
    for name in "efgh":
        (inputs / name).write_bytes(name.encode() * 3)
    (inputs / "b").write_bytes(b"crash")
    out = tmp_path / "out"
    report = run_batch(_tasks(inputs, out, "abefgh"), count_job, out, workers=2)
    status = {r["input"]: r["status"] for r in report.rows}
    assert status["b"] == "failed" and "died" in report.rows[1]["error"]
    # the inputs that shared the broken pool with it run again and are not blamed
    assert {k: v for k, v in status.items() if k != "b"} == dict.fromkeys("aefgh", "done")
    assert len(report.rows) == 6
    assert [r["input"] for r in report.rows] == list("abefgh")


def test_two_inputs_that_kill_workers_both_fail_alone(inputs, tmp_path):
    for name in "efgh":
        (inputs / name).write_bytes(name.encode() * 3)
    (inputs / "b").write_bytes(b"crash")
    (inputs / "f").write_bytes(b"crash too")
    out = tmp_path / "out"
    report = run_batch(_tasks(inputs, out, "abefgh"), count_job, out, workers=2)
    status = {r["input"]: r["status"] for r in report.rows}
    assert status == {**dict.fromkeys("aegh", "done"), "b": "failed", "f": "failed"}


def test_the_parquet_table_holds_the_csv_rows_with_numbers_as_numbers(inputs, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "out"
    run_batch(_tasks(inputs, out, "abc"), count_job, out)  # c is a bad input
    table = pq.read_table(out / "results.parquet").to_pylist()
    csv_rows = read_results(out / "results.csv")
    assert [r["input"] for r in table] == [r["input"] for r in csv_rows] == list("abc")
    assert [r["status"] for r in table] == ["done", "done", "failed"]
    assert [r["size"] for r in table] == [4, 2, None]  # an int column, null where it failed
    assert all(isinstance(r["seconds"], float) for r in table)
    assert [str(r["size"] or "") for r in table] == [r["size"] for r in csv_rows]
