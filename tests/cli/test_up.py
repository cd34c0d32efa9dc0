"""--up on the commands that use the learned metric: refused when it is not an axis."""

from __future__ import annotations

import subprocess
import sys

import pytest

from shapemetric.data import BUNNY


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "shapemetric", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


@pytest.mark.parametrize(
    "args",
    [
        ["saliency", BUNNY, "--json", "--method", "learned", "--up", "w"],
        ["features", BUNNY, "--json", "--method", "learned", "--up", "2"],
        ["match", BUNNY, BUNNY, "-o", "map.txt", "--model", "default", "--up", "upward"],
        ["learn", "train", "--out", "m", "--dataset", "vr-gaze", ".", "--up", "yz"],
    ],
)
def test_an_up_that_is_not_an_axis_is_one_line_exit_2(tmp_path, args):
    result = run(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "up axis should be one of x, y, z, -x, -y, -z or auto" in result.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["saliency", BUNNY, "--json", "--up", "z"], "--up is used by method 'learned' only"),
        (["match", BUNNY, BUNNY, "-o", "map.txt", "--up", "z"], "--up needs --model"),
        (
            ["learn", "train", "--out", "m", "--dataset", "vr-gaze", ".", "--up", "auto"],
            "up axis should be one of",
        ),
    ],
)
def test_an_up_where_nothing_reads_it_is_refused(tmp_path, args, message):
    result = run(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert message in result.stderr
