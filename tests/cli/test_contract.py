"""The command line's contract as a user meets it: the exit status, one stderr line that names
the problem in the user's terms (their option, their file), no traceback, and no output file
left behind by a failed run."""

import argparse
import errno
import importlib.util
import io
import json
import os
import socket
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import shapemetric
from shapemetric import files as files_module
from shapemetric.cli import build_parser, main
from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_folder, atomic_path

BUNNY = Path(shapemetric.__file__).parent / "data" / "bunny.ply"
#: a tiny, fast saliency setting
FAST = ["--samples", "300", "--grid", "32", "--scales", "0.05"]
FACES = Path(__file__).resolve().parents[3] / "shared" / "data" / "faces"
#: names of the library's internals that must not reach a user
INTERNAL = ("n_samples", "or None", "sphere_density", "Traceback")


def run(*args, cwd=None, timeout=300):
    """The real CLI in a subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "shapemetric", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
    )


def cli(capsys, *args):
    """The real CLI in this process: (exit status, stdout, stderr)."""
    try:
        code = main([str(a) for a in args])
    except SystemExit as exit_:  # argparse's usage errors
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line(code, err, *needles):
    """Exit 2 and exactly one stderr line holding every needle and no internal name."""
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], err
    for name in INTERNAL:
        assert name not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def face_prior(tmp_path_factory):
    """A small face prior from synthetic landmarks (noisy copies of one random face)."""
    from shapemetric.face.prior import build_prior

    rng = np.random.default_rng(0)
    base = rng.uniform(0, 100, (68, 2))
    faces = [base + rng.normal(0, 3, (68, 2)) for _ in range(12)]
    path = tmp_path_factory.mktemp("prior") / "prior.npz"
    build_prior(faces, source="synthetic test faces").save(path)
    return path


# ------------------------------------------------------------------ 1. a closed pipe


def test_a_reader_that_closes_the_pipe_ends_the_run_quietly_with_exit_0():
    process = subprocess.Popen(
        [sys.executable, "-m", "shapemetric", "saliency", str(BUNNY), "--json", *FAST],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    process.stdout.close()  # as `| true` does: the reader is gone before anything is written
    err = process.stderr.read()
    process.stderr.close()
    assert process.wait(timeout=300) == 0, err
    assert err == b""


# ------------------------------------------------------------------ 2. serve's port


def test_serve_refuses_a_port_out_of_range_in_one_line(face_prior):
    result = run("serve", "--prior", face_prior, "--port", "99999")
    one_line(result.returncode, result.stderr, "--port", "1-65535", "99999")


def test_serve_refuses_a_port_in_use_in_one_line(face_prior):
    pytest.importorskip("uvicorn")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = run("serve", "--prior", face_prior, "--port", port, timeout=120)
    one_line(result.returncode, result.stderr, f"127.0.0.1:{port}", "already in use", "--port")
    assert result.stdout == ""


def test_serve_checks_the_port_then_runs_uvicorn(monkeypatch, face_prior):
    uvicorn = pytest.importorskip("uvicorn")
    from shapemetric.face.prior import FacePrior
    from shapemetric.web import serve

    calls = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: calls.append(kwargs))
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    serve(FacePrior.load(face_prior), port=port, quiet=True)
    assert calls == [{"host": "127.0.0.1", "port": port, "log_level": "warning"}]


# ------------------------------------------------------------------ 3. what a file is not


def _wrong_files(folder: Path) -> dict[str, Path]:
    (folder / "junk.npz").write_text("just some text\n")
    np.save(folder / "x.npy", np.zeros(3))
    (folder / "cow.off").write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    np.savez(folder / "other.npz", a=np.zeros(2))
    return {name: folder / name for name in ("junk.npz", "x.npy", "cow.off", "other.npz")}


@pytest.mark.parametrize(
    "name, what, kind",
    [
        ("junk.npz", "not a face prior (.npz) file", "it is a text file"),
        ("x.npy", "not a face prior (.npz) file", "it is a single .npy array"),
        ("cow.off", "not a face prior (.npz) file", "it is an OFF mesh"),
        ("other.npz", "not a face prior file", "no 'kind' entry"),
    ],
)
def test_a_wrong_prior_file_says_what_it_is_not(capsys, tmp_path, face_prior, name, what, kind):
    path = _wrong_files(tmp_path)[name]
    code, out, err = cli(capsys, "serve", "--prior", path)
    line = one_line(code, err, str(path), what, kind)
    assert line.startswith(f"shapemetric: error: {path}: ")
    assert out == ""


@pytest.mark.parametrize(
    "option, name, kind",
    [
        ("--bodies", "cow.off", "not a body (.npz) file: it is an OFF mesh"),
        ("--bodies", "x.npy", "not a body (.npz) file: it is a single .npy array"),
        ("--bodies", "junk.npz", "not a body (.npz) file: it is a text file"),
        ("--bodies", "other.npz", "not a body file"),
        ("--poses", "x.npy", "not a pose file"),
        ("--poses", "junk.npz", "not a CMU exp-map pose (.npz) file: it is a text file"),
    ],
)
def test_wrong_human_data_files_say_what_they_are_not(capsys, tmp_path, option, name, kind):
    path = _wrong_files(tmp_path)[name]
    code, _, err = cli(capsys, "human", "train", option, path, "--out", tmp_path / "model")
    one_line(code, err, str(path), kind)
    assert not (tmp_path / "model").exists()
    if option == "--bodies":  # evaluate checks the data before it reads the models
        model = tmp_path / "m"
        model.mkdir()
        code, _, err = cli(capsys, "human", "evaluate", "--model", model, "--bodies", path,
                           "--heldout-bodies", path, "--out", tmp_path / "eval")  # fmt: skip
        one_line(code, err, str(path), kind)
        assert not (tmp_path / "eval").exists()


# ------------------------------------------------------------------ 4. unwritable outputs


def test_an_unwritable_folder_names_the_users_path(capsys, tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        code, _, err = cli(capsys, "saliency", BUNNY, "--method", "mc", "-o", folder / "out.ply")
        one_line(code, err, str(folder / "out.ply"))
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o700)


_REAL_REPLACE = os.replace


def _refuse_under(folder):
    """os.replace that refuses renames into ``folder`` (the test's outputs) and does the others
    (numba, for one, writes its cache with os.replace)."""

    def replace(source, target, *args, **kwargs):
        if Path(target).resolve().is_relative_to(Path(folder).resolve()):
            raise PermissionError(errno.EACCES, "Permission denied", str(source), None, str(target))
        return _REAL_REPLACE(source, target, *args, **kwargs)

    return replace


def test_a_failed_rename_names_the_target_not_the_temporary_file(monkeypatch, tmp_path):
    target = tmp_path / "out.ply"
    monkeypatch.setattr(files_module.os, "replace", _refuse_under(tmp_path))
    with pytest.raises(PermissionError) as info, atomic_path(target) as temporary:
        temporary.write_text("data")
    assert info.value.filename == str(target) and info.value.filename2 is None
    assert temporary.name not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_temporary_file_names_the_target(monkeypatch, tmp_path):
    target = tmp_path / "out.ply"

    def mkstemp(prefix="", suffix="", dir=None):
        name = os.path.join(dir, f"{prefix}yza7r_3_{suffix}")
        raise PermissionError(errno.EACCES, "Permission denied", name)

    monkeypatch.setattr(files_module.tempfile, "mkstemp", mkstemp)
    with pytest.raises(PermissionError) as info, atomic_path(target):
        pass
    assert info.value.filename == str(target) and "yza7r" not in str(info.value)


def test_a_failed_write_names_the_target(tmp_path):
    target = tmp_path / "out.ply"
    with pytest.raises(OSError) as info, atomic_path(target) as temporary:
        raise OSError(errno.ENOSPC, "No space left on device", str(temporary))
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    with pytest.raises(OSError) as info, atomic_path(target):
        raise OSError(errno.ENOSPC, "No space left on device")  # a writer naming no file
    assert info.value.filename == str(target)
    with pytest.raises(FileNotFoundError) as info, atomic_path(target):
        raise FileNotFoundError(errno.ENOENT, "No such file", "an-input.txt")  # not ours
    assert info.value.filename == "an-input.txt"
    assert list(tmp_path.iterdir()) == []


def test_a_failed_folder_names_the_target_folder(monkeypatch, tmp_path):
    target = tmp_path / "samples"
    with pytest.raises(OSError) as info, atomic_folder(target) as staging:
        (staging / "bodies").mkdir()
        raise OSError(errno.ENOSPC, "No space left", str(staging / "bodies" / "b.ply"))
    assert info.value.filename == str(target / "bodies" / "b.ply")
    monkeypatch.setattr(files_module.os, "replace", _refuse_under(tmp_path))
    with pytest.raises(PermissionError) as info, atomic_folder(target) as staging:
        (staging / "a.txt").write_text("a")
    assert info.value.filename == str(target)
    assert list(tmp_path.iterdir()) == []


def test_the_cli_reports_an_unwritable_output_by_the_users_path(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(files_module.os, "replace", _refuse_under(tmp_path))
    out = tmp_path / "values.npy"
    code, stdout, err = cli(capsys, "saliency", BUNNY, "--method", "mc", "--values", out)
    line = one_line(code, err, f"{out}: Permission denied")
    assert line == f"shapemetric: error: {out}: Permission denied"
    assert list(tmp_path.iterdir()) == [] and stdout == ""


# ------------------------------------------------------------------ 5. huge photos


def _png_claiming(width: int, height: int) -> bytes:
    """A PNG whose header claims width x height (valid CRC) but holds one pixel."""
    buffer = io.BytesIO()
    Image.new("RGB", (1, 1)).save(buffer, format="PNG")
    raw = bytearray(buffer.getvalue())
    header = struct.pack(">II", width, height) + bytes(raw[24:29])
    raw[16:29] = header
    raw[29:33] = struct.pack(">I", zlib.crc32(b"IHDR" + header) & 0xFFFFFFFF)
    return bytes(raw)


@pytest.mark.parametrize(
    "width, height, size",
    [(12000, 12000, "12000 x 12000 = 144 megapixels"), (20000, 20000, "400 megapixels")],
)
def test_a_huge_photo_is_one_line_without_pillows_warning(tmp_path, width, height, size):
    from shapemetric.face.image_io import MAX_PIXELS

    photo = tmp_path / "huge.png"
    photo.write_bytes(_png_claiming(width, height))
    result = run("face", "landmarks", photo, "--render", tmp_path / "drawn.png")
    line = one_line(result.returncode, result.stderr, str(photo), size)
    assert f"the limit is {MAX_PIXELS / 1e6:g} megapixels" in line
    assert "DecompressionBomb" not in result.stderr
    assert not (tmp_path / "drawn.png").exists()


def test_the_pixel_limit_is_a_named_constant(monkeypatch):
    from shapemetric.face import image_io

    buffer = io.BytesIO()
    Image.new("RGB", (30, 20)).save(buffer, format="PNG")
    assert image_io.read_image(buffer.getvalue()).size == (30, 20)
    monkeypatch.setattr(image_io, "MAX_PIXELS", 500)
    with pytest.raises(InvalidInputError, match=r"30 x 20 .*the limit is 0.0005 megapixels"):
        image_io.read_image(buffer.getvalue())


# ------------------------------------------------------------------ 6. options, not internals


@pytest.mark.parametrize(
    "args, option",
    [
        (["saliency", BUNNY, "--json", "--samples", "3"], "--samples"),
        (["saliency", BUNNY, "--json", "--grid", "16"], "--grid"),
        (["saliency", BUNNY, "--json", "--scales", "0.05,2"], "--scales"),
        (["saliency", BUNNY, "--json", "--sigma", "inf"], "--sigma"),
        (["saliency", BUNNY, "--json", "--sparsity", "nan"], "--sparsity"),
        (["saliency", BUNNY, "--json", "--continuation", "1"], "--continuation"),
        (["features", BUNNY, "-o", "{tmp}/f.json", "--separation", "inf"], "--separation"),
        (["match", BUNNY, BUNNY, "-o", "{tmp}/m.txt", "--m", "5000"], "--m 5000"),
        (["match", BUNNY, BUNNY, "-o", "{tmp}/m.txt", "--weight", "nan"], "--weight"),
        (["beautify", BUNNY, "-o", "{tmp}/b.jpg", "--prior", "p", "--weight", "eyes=2"],
         "--weight"),
        (["learn", "train", "--dataset", "vr-gaze", "{tmp}", "--out", "{tmp}/o", "--hidden", "1"],
         "--hidden"),
        (["learn", "train", "--dataset", "vr-gaze", "{tmp}", "--out", "{tmp}/o",
          "--learning-rate", "0"], "--learning-rate"),
        (["learn", "train", "--dataset", "vr-gaze", "{tmp}", "--out", "{tmp}/o", "--extra", "hue"],
         "--extra"),
        (["evaluate", "saliency", "--dataset", "vr-gaze", "{tmp}", "--out", "{tmp}/o",
          "--samples", "2"], "--samples"),
        (["human", "train", "--poses", "{bvh}", "--out", "{tmp}/o", "--fps", "1000"], "--fps"),
        (["human", "train", "--poses", "{bvh}", "--out", "{tmp}/o", "--fps", "nan"], "--fps"),
        (["human", "train", "--poses", "{bvh}", "--out", "{tmp}/o", "--pose-split", "train"],
         "--pose-split all"),
        (["human", "evaluate", "--model", "{tmp}", "--poses", "{bvh}", "--out", "{tmp}/o"],
         "--heldout-poses"),
    ],
)  # fmt: skip
def test_a_bad_option_value_names_the_option(capsys, tmp_path, args, option):
    bvh = _write_bvh(tmp_path / "one.bvh")
    filled = [str(a).format(tmp=tmp_path, bvh=bvh) for a in args]
    code, out, err = cli(capsys, *filled)
    line = one_line(code, err, option)
    if "--json" in filled:  # the failure as one JSON object on stdout too
        assert json.loads(out) == {"error": line.removeprefix("shapemetric: error: "), "status": 2}
    else:
        assert out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.bvh"]


# ------------------------------------------------------------------ 7. landmarks


def _portrait() -> Path:
    helen = FACES / "helen_test" / "297461011_1.jpg"
    if helen.exists():
        return helen
    spec = importlib.util.find_spec("skimage")
    if spec is not None and spec.origin:
        astronaut = Path(spec.origin).parent / "data" / "astronaut.png"
        if astronaut.exists():
            return astronaut  # NASA, public domain
    pytest.skip("no portrait here: neither the shared face data nor scikit-image")


def test_face_landmarks_prints_a_table_and_draws_boxes_and_points(capsys, tmp_path):
    pytest.importorskip("dlib")
    from shapemetric.viz.faces import BOX_COLOUR, POINT_COLOUR

    photo = _portrait()
    drawn = tmp_path / "drawn.png"
    code, table, err = cli(capsys, "face", "landmarks", photo, "--render", drawn)
    assert code == 0, err
    code, document, err = cli(capsys, "face", "landmarks", photo, "--json")
    assert code == 0, err
    faces = json.loads(document)["faces"]
    lines = table.splitlines()
    with Image.open(photo) as original:
        width, height = original.size
        before = np.asarray(original.convert("RGB"))
    assert lines[0] == f"{photo}: {width} x {height} px, {len(faces)} face(s)"
    with Image.open(drawn) as picture:
        assert picture.format == "PNG" and picture.size == (width, height)
        after = np.asarray(picture.convert("RGB"))
    if not faces:  # no face found: a table of none, and the photo unchanged
        assert len(lines) == 1 and np.array_equal(before, after)
        return
    assert "box (left, top, right, bottom)" in lines[1] and "nose tip" in lines[1]
    assert len(lines) == 2 + len(faces)
    for face in faces:
        points = np.asarray(face["landmarks"])
        assert points.shape == (68, 2)
        for x, y in np.round(points).astype(int):
            assert tuple(after[y, x]) == POINT_COLOUR
        left, top, right, bottom = np.round(face["box"]).astype(int)
        middle = (top + bottom) // 2
        edge = after[middle, max(left - 2, 0) : left + 3]
        assert any(tuple(p) == BOX_COLOUR for p in edge)
        assert tuple(after[top, (left + right) // 2]) == BOX_COLOUR


# ------------------------------------------------------------------ 8. human train on one BVH


def _write_bvh(path: Path) -> Path:
    """A three-joint clip of 8 frames at 4 fps, no train/ test/ split."""
    rng = np.random.default_rng(0)
    frames = "\n".join(" ".join(f"{v:.3f}" for v in row) for row in rng.uniform(-40, 40, (8, 15)))
    path.write_text(
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "  JOINT Spine\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "    JOINT Head\n    {\n      OFFSET 0 10 0\n"
        "      CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "      End Site\n      {\n        OFFSET 0 5 0\n      }\n    }\n  }\n"
        "  JOINT Leg\n  {\n    OFFSET 0 -10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "    End Site\n    {\n      OFFSET 0 -10 0\n    }\n  }\n}\n"
        f"MOTION\nFrames: 8\nFrame Time: 0.25\n{frames}\n"
    )
    return path


def test_human_train_takes_one_bvh_without_pose_split(capsys, tmp_path):
    pytest.importorskip("torch")
    bvh = _write_bvh(tmp_path / "one.bvh")
    model = tmp_path / "model"
    code, out, err = cli(capsys, "human", "train", "--poses", bvh, "--out", model, "--steps", 2,
                         "--checkpoint-every", 1, "--json")  # fmt: skip
    assert code == 0, err
    summary = json.loads(out)
    assert summary["model"] == str(model) and summary["steps"] == 2
    assert (model / "config.json").is_file()
    parsed = build_parser(["human"]).parse_args(["human", "train", "--poses", "p", "--out", "o"])
    assert parsed.pose_split == "auto"


# ------------------------------------------------------------------ 9. progress


def test_plain_progress_lines_come_about_every_interval_in_whole_units(capsys):
    from shapemetric.progress import _Lines

    now = [100.0]
    lines = _Lines(5000, "descriptors", "pt", interval=10.0, clock=lambda: now[0])
    for _ in range(16):  # 16 steps of 2.5 s, each an eighth of the work
        now[0] += 2.5
        lines.update(5000 / 16)
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "descriptors: 1250/5000 pt (25 %), 10 s",
        "descriptors: 2500/5000 pt (50 %), 20 s",
        "descriptors: 3750/5000 pt (75 %), 30 s",
        "descriptors: 5000/5000 pt (100 %), 40 s",
    ]
    lines.close()  # the last line already says 100 %: no second one
    assert capsys.readouterr().err == ""


def test_progress_off_a_terminal_is_plain_lines_and_on_one_a_bar_of_whole_units(monkeypatch):
    from shapemetric.progress import LINE_INTERVAL, _Lines, progress_bar

    assert LINE_INTERVAL == 10.0
    assert isinstance(progress_bar(10, "x", True), _Lines)  # pytest's stderr is no terminal

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    with progress_bar(5000, "descriptors", True) as bar:
        bar.update(1874.9999999999998)  # work reported in fractions of a point
        bar.refresh()
    shown = terminal.getvalue()
    assert "1875/5000 pt" in shown and "1874.9" not in shown
    quiet = Terminal()
    monkeypatch.setattr(sys, "stderr", quiet)
    with progress_bar(5, "x", False) as bar:
        bar.update(5)
    assert quiet.getvalue() == ""


def test_the_photo_bar_counts_photos(monkeypatch, capsys, tmp_path):
    import shapemetric.face.landmarks
    import shapemetric.progress

    made = []
    real = shapemetric.progress.progress_bar

    def progress_bar(total, desc, enabled, unit="pt", **kwargs):
        made.append((desc, unit))
        return real(total, desc, enabled, unit=unit, **kwargs)

    monkeypatch.setattr(shapemetric.progress, "progress_bar", progress_bar)
    monkeypatch.setattr(shapemetric.face.landmarks, "detect_faces", lambda pixels: [])
    (tmp_path / "photos").mkdir()
    Image.new("RGB", (40, 40), (90, 90, 90)).save(tmp_path / "photos" / "wall.png")
    code, _, err = cli(capsys, "face", "build-prior", "--images", tmp_path / "photos", "-o",
                       tmp_path / "prior.npz")  # fmt: skip
    one_line(code, err, "no face found")
    assert made == [("photos", "photo")]


# ------------------------------------------------------------------ 10. one overwrite rule


def test_a_non_empty_output_folder_is_refused_unless_force(capsys, tmp_path, face_prior):
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    code, _, err = cli(capsys, "evaluate", "robustness", BUNNY, "--methods", "mc", "--out", full)
    one_line(code, err, f"--out {full}", "not empty", "--force")
    photos = tmp_path / "photos"
    photos.mkdir()
    Image.new("RGB", (40, 40)).save(photos / "a.png")
    code, _, err = cli(capsys, "beautify", photos, "-o", full, "--prior", face_prior)
    one_line(code, err, f"-o {full}", "not empty", "--force")
    code, _, err = cli(capsys, "human", "evaluate", "--model", tmp_path, "--poses", "p", "--out",
                       full)  # fmt: skip
    one_line(code, err, "not empty", "--force")
    code, _, err = cli(capsys, "human", "train", "--poses", "p", "--out", full)
    one_line(code, err, "not empty", "--resume")
    assert [p.name for p in full.iterdir()] == ["keep.txt"]
    # with --force the folder is written into, and files in it are overwritten
    (full / "robustness.md").write_text("old")
    code, out, err = cli(capsys, "evaluate", "robustness", BUNNY, "--methods", "mc", "--out",
                         full, "--force", "--json")  # fmt: skip
    assert code == 0, err
    assert (full / "keep.txt").read_text() == "mine"
    assert (full / "robustness.md").read_text() != "old"
    assert json.loads(out)["output"] == str(full)


@pytest.mark.parametrize(
    "verb, flag",
    [
        (["evaluate", "saliency"], "--force"),
        (["evaluate", "robustness"], "--force"),
        (["evaluate", "matching"], "--force"),
        (["beautify"], "--force"),
        (["human", "sample"], "--force"),
        (["human", "evaluate"], "--force"),
        (["human", "train"], "--resume"),
        (["learn", "train"], "--resume"),
    ],
)
def test_help_states_the_overwrite_rule(verb, flag):
    text = " ".join(_subparser(verb).format_help().split())
    assert flag in text
    assert "new or empty" in text or "non-empty" in text


def test_match_json_names_the_output(capsys, tmp_path):
    from shapemetric.mesh import load_shape

    shape = load_shape(BUNNY)
    order = np.random.default_rng(0).permutation(len(shape.vertices))
    target = tmp_path / "permuted.off"
    with target.open("w") as handle:
        handle.write(f"OFF\n{len(order)} {len(shape.faces)} 0\n")
        np.savetxt(handle, shape.vertices[order], fmt="%.9g")
        np.savetxt(handle, np.c_[np.full(len(shape.faces), 3), np.argsort(order)[shape.faces]],
                   fmt="%d")  # fmt: skip
    out = tmp_path / "map.txt"
    code, stdout, err = cli(capsys, "match", BUNNY, target, "-o", out, "--m", 10, "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["outputs"] == {"map": str(out)} and summary["m"] == 10
    correspondence = np.loadtxt(out, dtype=int)
    assert correspondence.shape == (len(order),)
    assert correspondence.min() >= 0 and correspondence.max() < len(order)


def test_every_verb_with_a_result_has_json():
    for verb in _leaves(build_parser(), []):
        if verb[0] == "serve":
            continue  # serves until stopped: no result to print
        options = {s for a in _subparser(verb)._actions for s in a.option_strings}
        assert "--json" in options and "--quiet" in options, verb


# ------------------------------------------------------------------ 11. help and start-up


def _subparser(path):
    parser = build_parser()
    for name in path:
        (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    return parser


def _leaves(parser, path):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [path]
    return [leaf for name, sub in subs[0].choices.items() for leaf in _leaves(sub, path + [name])]


def test_every_option_of_every_verb_has_help_and_shows_its_default():
    missing, leaves = [], _leaves(build_parser(), [])
    assert len(leaves) >= 15
    for path in leaves:
        parser = _subparser(path)
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                continue
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{' '.join(path)} {'/'.join(action.option_strings) or action.dest}")
        text = " ".join(parser.format_help().split())
        for action in parser._actions:
            hidden = any(action.default is v for v in (None, False, argparse.SUPPRESS))
            if action.option_strings and not hidden:  # an off switch or no default: nothing
                assert f"(default: {action.default})" in text, (path, action.option_strings)
    assert missing == []


def test_the_parser_without_a_verb_imports_no_numpy():
    code = (
        "import sys, shapemetric.cli as c; c.build_parser([]); "
        "heavy = [m for m in ('numpy', 'scipy', 'torch', 'PIL', 'tqdm') if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ""
    help_run = run("--help")
    assert help_run.returncode == 0 and "saliency" in help_run.stdout


# ------------------------------------------------------------------ what a review found


@pytest.mark.parametrize("option", [["--theta", "0.3"], ["--weight", "3"]])
def test_a_learned_option_without_a_model_is_refused(capsys, tmp_path, option):
    code, _, err = cli(capsys, "match", BUNNY, BUNNY, "-o", tmp_path / "m.txt", *option)
    one_line(code, err, f"{option[0]} needs --model")
    assert not (tmp_path / "m.txt").exists()


def test_a_values_file_of_strings_is_one_line(capsys, tmp_path):
    strings = tmp_path / "strings.npy"
    np.save(strings, np.array(["a"] * 1839))
    out = tmp_path / "p.json"
    code, _, err = cli(capsys, "features", BUNNY, "-o", out, "--from-values", strings)
    one_line(code, err, f"--from-values {strings}: not a .npy array of numbers")


@pytest.mark.parametrize("flag", ["-o", "--values", "--render"])
def test_an_output_that_cannot_be_written_fails_before_any_work_or_file(capsys, tmp_path, flag):
    suffix = {"-o": ".ply", "--values": ".npy", "--render": ".png"}[flag]
    good = tmp_path / "good.ply"
    args = ["-o", good] if flag != "-o" else ["--values", tmp_path / "good.npy"]
    code, _, err = cli(capsys, "saliency", BUNNY, *args, flag, f"/proc/x{suffix}", *FAST)
    one_line(code, err, f"{flag} /proc/x{suffix}", "cannot write there")
    assert list(tmp_path.iterdir()) == []  # the other, writable output was not written either


def test_learned_saliency_without_torch_names_the_extra(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch now raises ImportError
    values = tmp_path / "v.npy"
    code, _, err = cli(capsys, "saliency", BUNNY, "--method", "learned", "--values", values)
    one_line(code, err, "needs torch: pip install 'shapemetric[torch]'")
