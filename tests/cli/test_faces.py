"""The face commands as a user runs them: real photos, real files, one-line errors."""

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.cli.test_saliency import run

FACES = Path(__file__).resolve().parents[3] / "shared" / "data" / "faces"
HELEN = FACES / "helen_test"
PRIOR_PTS = FACES / "300w_prior"
PHOTO = HELEN / "297461011_1.jpg"

needs_faces = pytest.mark.skipif(
    not (PHOTO.exists() and PRIOR_PTS.is_dir()),
    reason=f"the shared face data ({FACES}) is not here",
)


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    if not PRIOR_PTS.is_dir():
        pytest.skip(f"the 300-W annotations ({PRIOR_PTS}) are not here")
    path = tmp_path_factory.mktemp("prior") / "prior.npz"
    result = run("face", "build-prior", "--landmarks", PRIOR_PTS, "-o", path, "--quiet")
    assert result.returncode == 0, result.stderr
    return path


def _png_claiming(width: int, height: int) -> bytes:
    """A PNG whose header claims width x height (valid CRC) but holds one pixel."""
    raw = bytearray()
    Image.new("RGB", (1, 1)).save(buffer := __import__("io").BytesIO(), format="PNG")
    raw = bytearray(buffer.getvalue())
    ihdr = struct.pack(">II", width, height) + bytes(raw[24:29])
    raw[16:29] = ihdr
    raw[29:33] = struct.pack(">I", zlib.crc32(b"IHDR" + ihdr) & 0xFFFFFFFF)
    return bytes(raw)


def _bad_photos(folder: Path) -> dict[str, tuple[Path, str]]:
    grey = folder / "grey.png"
    Image.new("RGB", (400, 300), (128, 128, 128)).save(grey)
    jpeg = folder / "cut.jpg"
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (200, 200, 3), np.uint8)).save(jpeg)
    jpeg.write_bytes(jpeg.read_bytes()[:2000])
    (folder / "empty.jpg").write_bytes(b"")
    (folder / "text.png").write_text("not an image at all")
    (folder / "huge.png").write_bytes(_png_claiming(20000, 20000))
    return {
        "no face": (grey, "no face"),
        "truncated": (jpeg, "truncated"),
        "empty": (folder / "empty.jpg", "empty"),
        "not an image": (folder / "text.png", "not an image"),
        "huge": (folder / "huge.png", "pixels"),
    }


@pytest.mark.parametrize("case", ["no face", "truncated", "empty", "not an image", "huge"])
def test_beautify_bad_photo_gives_one_line_and_no_output(prior, tmp_path, case):
    photos = _bad_photos(tmp_path)
    source, message = photos[case]
    out = tmp_path / "out" / ("result" + source.suffix)
    out.parent.mkdir()
    result = run("beautify", source, "-o", out, "--prior", prior)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0].lower(), result.stderr
    assert list(out.parent.iterdir()) == []


@needs_faces
@pytest.mark.parametrize(
    "args, message",
    [
        (["--weight", "nose=2"], "[0, 1]"),
        (["--weight", "ears=0.5"], "ears"),
        (["--weight", "eyes"], "PART=VALUE"),
    ],
)
def test_beautify_bad_weights(prior, tmp_path, args, message):
    out = tmp_path / "out.jpg"
    result = run("beautify", PHOTO, "-o", out, "--prior", prior, *args)
    assert result.returncode == 2 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_file_that_is_not_a_prior_is_refused(tmp_path):
    fake = tmp_path / "prior.npz"
    np.savez(fake, x=np.zeros(3))
    grey = tmp_path / "grey.png"
    Image.new("RGB", (64, 64)).save(grey)
    result = run("beautify", grey, "-o", tmp_path / "o.png", "--prior", fake)
    assert result.returncode == 2 and "prior" in result.stderr
    assert not (tmp_path / "o.png").exists()


@needs_faces
def test_landmarks_json(tmp_path):
    result = run("face", "landmarks", PHOTO, "--json")
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert len(document["faces"]) == 1
    face = document["faces"][0]
    points = np.array(face["landmarks"])
    assert points.shape == (68, 2)
    x0, y0, x1, y1 = face["box"]
    assert np.all((points[:, 0] > x0 - 0.2 * (x1 - x0)) & (points[:, 0] < x1 + 0.2 * (x1 - x0)))
    truth = np.loadtxt(PHOTO.with_suffix(".pts"), skiprows=3, max_rows=68) - 1.0
    error = np.linalg.norm(points - truth, axis=1).mean() / np.linalg.norm(truth[36] - truth[45])
    assert error < 0.08


@needs_faces
def test_beautify_keeps_size_and_format_and_reports_every_step(prior, tmp_path):
    out = tmp_path / "beautified.jpg"
    result = run("beautify", PHOTO, "-o", out, "--prior", prior, "--weight", "lips=0", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    steps = {"load", "detect", "metric", "optimise", "reshape", "warp", "total"}
    assert set(report["timings"]) == steps
    before, after = (np.array(report["faces"][0][k]) for k in ("before", "after"))
    np.testing.assert_allclose(after[48:68], before[48:68], atol=1e-6)  # lips held at weight 0
    assert np.abs(after - before).max() > 0.5  # the rest moved
    with Image.open(PHOTO) as a, Image.open(out) as b:
        assert (a.size, a.format) == (b.size, b.format)


@needs_faces
def test_zero_weights_give_the_photo_back(prior, tmp_path):
    out = tmp_path / "same.png"
    png = tmp_path / "photo.png"
    Image.open(PHOTO).save(png)
    result = run("beautify", png, "-o", out, "--prior", prior, "--weight", "all=0")
    assert result.returncode == 0, result.stderr
    np.testing.assert_array_equal(np.asarray(Image.open(out)), np.asarray(Image.open(png)))


@needs_faces
def test_build_prior_from_images_counts_skipped(tmp_path):
    folder = tmp_path / "photos"
    (folder / "more").mkdir(parents=True)
    for name in ("297461011_1", "2993039649_1"):  # one face, then two
        (folder / f"{name}.jpg").write_bytes((HELEN / f"{name}.jpg").read_bytes())
    (folder / "more" / "2973812613_1.jpg").write_bytes((HELEN / "2973812613_1.jpg").read_bytes())
    Image.new("RGB", (300, 300), (90, 90, 90)).save(folder / "wall.png")
    out = tmp_path / "p.npz"
    result = run("face", "build-prior", "--images", folder, "-o", out)
    assert result.returncode == 0, result.stderr
    assert "4 faces" in result.stderr and "1 images without a face skipped" in result.stderr
    source = str(np.load(out)["source"])
    assert source.startswith("4 faces detected in 3 of 4 images")


@needs_faces
def test_a_folder_of_photos_gives_a_folder_of_results(prior, tmp_path):
    photos = tmp_path / "in"
    (photos / "sub").mkdir(parents=True)
    (photos / "a.jpg").write_bytes(PHOTO.read_bytes())
    (photos / "sub" / "b.jpg").write_bytes((HELEN / "2993039649_1.jpg").read_bytes())
    out = tmp_path / "out"
    result = run("beautify", photos, "-o", out, "--prior", prior, "--json", "--quiet")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)["photos"]
    assert [len(r["faces"]) for r in report] == [1, 2]  # every face is processed
    for name in ("a.jpg", "sub/b.jpg"):
        with Image.open(photos / name) as a, Image.open(out / name) as b:
            assert a.size == b.size


@needs_faces
def test_a_bad_photo_in_a_folder_is_named_and_the_rest_is_done(prior, tmp_path):
    photos = tmp_path / "in"
    photos.mkdir()
    (photos / "a.jpg").write_bytes(PHOTO.read_bytes())
    Image.new("RGB", (200, 200), (120, 120, 120)).save(photos / "wall.jpg")
    out = tmp_path / "out"
    result = run("beautify", photos, "-o", out, "--prior", prior, "--json", "--quiet")
    assert result.returncode == 2
    assert "1 of 2 photos" in result.stderr and "wall.jpg" in result.stderr
    report = json.loads(result.stdout)
    assert [r["input"] for r in report["photos"]] == [str(photos / "a.jpg")]
    assert all(face["converged"] in (True, False) for face in report["photos"][0]["faces"])
    for face in report["photos"][0]["faces"]:  # the part of the move made, and so the moves
        before, after = np.array(face["before"]), np.array(face["after"])
        assert 0.0 <= face["fraction"] <= 1.0
        assert (face["fraction"] == 0.0) == np.array_equal(before, after)
    # the photo, and the batch's results table (a row per photo) and journal (resume)
    tables = {"results.parquet"}  # written too where pyarrow is installed
    assert sorted(p.name for p in out.iterdir() if p.name not in tables) == [
        ".shapemetric-batch.jsonl",
        "a.jpg",
        "results.csv",
    ]
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[1].startswith("a.jpg,done,") and rows[2].startswith("wall.jpg,failed,")
    again = run("beautify", photos, "-o", out, "--prior", prior, "--json", "--quiet")
    assert again.returncode == 2 and json.loads(again.stdout)["photos"][0]["faces"]
    assert "a.jpg,skipped," in (out / "results.csv").read_text()
    inside = run("beautify", photos, "-o", photos / "sub", "--prior", prior)
    assert inside.returncode == 2 and "inside the input folder" in inside.stderr


@needs_faces
def test_shape_transfer_and_averaging(prior, tmp_path):
    other = HELEN / "2993039649_1.jpg"
    png = tmp_path / "photo.png"
    Image.open(PHOTO).save(png)
    outputs = {}
    for name, sources in (("one", [other]), ("twice", [other, other]), ("two", [other, PHOTO])):
        out = tmp_path / f"{name}.png"
        args = [a for s in sources for a in ("--from", s)]
        result = run("beautify", png, "-o", out, "--prior", prior, *args, "--quiet")
        assert result.returncode == 0, result.stderr
        outputs[name] = np.asarray(Image.open(out))
    # the mean of one shape twice is that shape; another pair gives another face
    np.testing.assert_array_equal(outputs["one"], outputs["twice"])
    assert not np.array_equal(outputs["one"], outputs["two"])
    assert not np.array_equal(outputs["one"], np.asarray(Image.open(png)))
