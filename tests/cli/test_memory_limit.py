"""--memory-limit: learned work that would not fit is refused up front, in one line."""

from __future__ import annotations

import pytest

from shapemetric.data import BUNNY
from tests.cli.test_contract import one_line, run


@pytest.mark.parametrize(
    "args, needles",
    [
        (
            ["saliency", BUNNY, "-o", "out.ply", "--method", "learned", "--memory-limit", "300"],
            ("learned saliency on draws of", "more than the memory limit of 300 MB"),
        ),
        (
            ["features", BUNNY, "-o", "out.json", "--method", "learned", "--memory-limit", "300"],
            ("learned saliency on draws of", "300 MB"),
        ),
        (
            ["match", BUNNY, BUNNY, "-o", "map.txt", "--model", "default", "--memory-limit", "300"],
            ("the learned embedding of 1,839 vertices", "300 MB", "simplify the mesh"),
        ),
    ],
)
def test_learned_work_over_the_limit_is_refused_and_writes_nothing(tmp_path, args, needles):
    pytest.importorskip("torch")
    result = run(*args, cwd=tmp_path)
    one_line(result.returncode, result.stderr, *needles)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["saliency", BUNNY, "--json", "--memory-limit", "900"], "it needs --method learned"),
        (["match", BUNNY, BUNNY, "-o", "map.txt", "--memory-limit", "900"], "needs --model"),
        (["saliency", BUNNY, "--json", "--method", "learned", "--memory-limit", "0"], "> 0"),
        (
            ["saliency", BUNNY, "--json", "--method", "learned", "--memory-limit", "lots"],
            "megabytes",
        ),
    ],
)
def test_a_memory_limit_where_it_bounds_nothing_or_not_a_size_is_refused(tmp_path, args, message):
    result = run(*args, cwd=tmp_path)
    one_line(result.returncode, result.stderr, message)
    assert list(tmp_path.iterdir()) == []


def test_learned_saliency_under_the_limit_runs(tmp_path):
    pytest.importorskip("torch")
    result = run(
        "saliency",
        BUNNY,
        "--values",
        "v.npy",
        "--method",
        "learned",
        "--memory-limit",
        "8000",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "v.npy").is_file()
