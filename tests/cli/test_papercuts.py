"""What a newcomer trips over first: every hint names an option that exists, SIGTERM cleans
up as Ctrl-C does, a rerun into a folder leaves no mix of old and new, one meaning per option
name, and a --json run that fails still prints JSON."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shapemetric
from shapemetric.cli import main
from shapemetric.files import atomic_path

BUNNY = Path(shapemetric.__file__).parent / "data" / "bunny.ply"


def _cli(capsys, *args):
    try:
        code = main([str(a) for a in args])
    except SystemExit as exit_:
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_models_export_says_use_force_and_force_works(tmp_path, capsys):
    out = tmp_path / "prior"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, _, err = _cli(capsys, "models", "export", "face-prior-300w", out)
    assert code == 2 and "use --force" in err
    code, _, err = _cli(capsys, "models", "export", "face-prior-300w", out, "--force", "--quiet")
    assert code == 0, err
    assert (out / "prior.npz").is_file() and (out / "notes.txt").read_text() == "mine"


def test_a_failing_json_run_prints_one_json_object_on_stdout_too(tmp_path, capsys):
    code, out, err = _cli(capsys, "saliency", tmp_path / "missing.ply", "--json")
    assert code == 2 and err.startswith("shapemetric: error:")
    reported = json.loads(out)
    assert reported["status"] == 2 and "missing.ply" in reported["error"]


def test_features_reads_a_map_with_from_values_and_saliency_writes_one_with_values(
    tmp_path, capsys
):
    values = tmp_path / "map.npy"
    np.save(values, np.linspace(0, 1, 1839))
    code, _, err = _cli(
        capsys, "features", BUNNY, "-o", tmp_path / "p.json", "--from-values", values, "--quiet"
    )
    assert code == 0, err
    code, _, err = _cli(capsys, "features", BUNNY, "-o", tmp_path / "q.json", "--values", values)
    assert code == 2 and "--values" in err  # features has no --values: not a second meaning


def test_stale_temporary_files_of_a_dead_process_are_removed_on_the_next_write(tmp_path):
    target = tmp_path / "map.txt"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    pid = int(dead.stdout)
    stale = tmp_path / f".map.txt.{pid}~abc.txt"
    live = tmp_path / f".map.txt.{os.getpid()}~xyz.txt"
    other = tmp_path / ".other.txt.1~q.txt"
    for path in (stale, live, other):
        path.write_text("half")
    with atomic_path(target) as temporary:
        temporary.write_text("done")
    assert target.read_text() == "done"
    assert not stale.exists() and live.exists() and other.exists()


def test_sigterm_removes_the_temporary_file_as_ctrl_c_does(tmp_path):
    script = (
        "import sys, time\n"
        "from shapemetric.cli._common import run_verb\n"
        "from shapemetric.files import atomic_path\n"
        "class Args:\n"
        "    json = False\n"
        "    def run(self, args):\n"
        f"        with atomic_path({str(tmp_path / 'out.txt')!r}) as t:\n"
        "            t.write_text('half'); print('ready', flush=True); time.sleep(60)\n"
        "sys.exit(run_verb(Args()))\n"
    )
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    child.send_signal(signal.SIGTERM)
    assert child.wait(timeout=30) == 130
    assert list(tmp_path.iterdir()) == []  # no hidden half-written file, no output


def test_a_forced_rerun_of_human_sample_leaves_no_earlier_samples(tmp_path):
    pytest.importorskip("torch")
    from shapemetric.human import load_prior, write_samples

    out = tmp_path / "s"
    out.mkdir()
    (out / "posed").mkdir()  # an earlier --posed run's bodies
    (out / "posed" / "body_00007.ply").write_text("old")
    (out / "mine.txt").write_text("kept")
    write_samples(out, load_prior(), 2, seed=0, merge=True)
    assert not (out / "posed").exists()
    assert sorted(p.name for p in (out / "bodies").iterdir()) == [
        "body_00000.ply",
        "body_00001.ply",
    ]
    assert (out / "mine.txt").read_text() == "kept"


@pytest.mark.parametrize(
    "verb",
    [
        "saliency",
        "features",
        "viewpoint",
        "match",
        "evaluate",
        "beautify",
        "human",
        "view",
        "models",
    ],
)
def test_parsing_a_verbs_options_imports_none_of_its_heavy_modules(verb):
    """--help and argument checks cost little: the methods (numba, the distance field, torch,
    dlib) are imported only when the work starts."""
    code = (
        "import sys\n"
        "from shapemetric.cli import build_parser\n"
        f"build_parser([{verb!r}])\n"
        "heavy = [m for m in ('numba', 'torch', 'dlib', 'cv2', 'scipy.sparse',"
        " 'shapemetric.mesh.distance_field', 'shapemetric.saliency.sparse_metric')"
        " if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "", f"{verb}'s options import {done.stdout.strip()}"
