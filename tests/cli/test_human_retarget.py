"""`shapemetric human retarget`: a clip on a body, and each bad input in one line (exit 2,
nothing written)."""

import json

import numpy as np
import pytest

from shapemetric.cli import main
from shapemetric.human.bvh import Motion, Skeleton, format_bvh
from tests.cli.test_human_motion import _error
from tests.human.test_retarget_clip import walking_clip

pytest.importorskip("torch")


def _text(frames=61):
    return format_bvh(walking_clip(frames=frames))


def _renamed(text):
    """The clip with every joint named otherwise."""
    clip = walking_clip()
    for name in clip.skeleton.names:
        text = text.replace(f" {name}\n", f" mb_{name}\n")
    return text


def _without_toe_sites(text):
    """The clip with its toes' End Sites dropped."""
    clip = walking_clip()
    k = clip.skeleton
    sites = [None if "ToeBase" in n else e for n, e in zip(k.names, k.end_sites, strict=True)]
    skeleton = Skeleton(k.names, k.parents, k.offsets, k.channels, sites)
    return format_bvh(Motion(skeleton, clip.values, clip.frame_time))


def _nan(text):
    head, motion = text.split("MOTION\n")
    rows = motion.splitlines()
    values = rows[5].split()
    values[7] = "nan"
    rows[5] = " ".join(values)
    return head + "MOTION\n" + "\n".join(rows) + "\n"


def _frames(text, count):
    head, motion = text.split("MOTION\n")
    rows = motion.splitlines()
    if count == 0:
        return head + f"MOTION\nFrames: 0\n{rows[1]}\n"
    return head + "MOTION\n" + "\n".join([f"Frames: {count}"] + rows[1:]) + "\n"


BAD_CLIPS = {
    "other joint names": (_renamed, "none of its joints (mb_Hips"),
    "toes without end sites": (_without_toe_sites, "no End Site after LeftToeBase"),
    "zero frames": (lambda t: _frames(t, 0), "zero frames"),
    "a huge frame count": (lambda t: _frames(t, 10**7), "more than the 100000 read"),
    "NaN channels": (_nan, "'nan' is not a finite number"),
    "not a BVH file": (lambda t: "ply\nformat ascii 1.0\nend_header\n", "not a BVH file"),
}


@pytest.mark.parametrize("case", sorted(BAD_CLIPS))
def test_each_bad_clip_is_one_line_and_nothing_is_written(tmp_path, capsys, case):
    change, needle = BAD_CLIPS[case]
    clip = tmp_path / "clip.bvh"
    clip.write_text(change(_text()))
    out = tmp_path / "out.glb"
    message = _error(capsys, ["human", "retarget", str(clip), "-o", str(out)])
    assert needle in message and str(clip) in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.bvh"]


def test_a_missing_limb_is_named(tmp_path, capsys):
    clip = tmp_path / "clip.bvh"
    clip.write_text(_text().replace("LeftForeArm", "LeftElbow"))
    message = _error(capsys, ["human", "retarget", str(clip), "-o", str(tmp_path / "o.glb")])
    assert "cannot be retargeted" in message and "the left arm: LeftForeArm" in message
    assert not (tmp_path / "o.glb").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["-o", "{tmp}/out.fbx"], ".glb or .bvh"),
        (["-o", "{tmp}/no/out.glb"], "does not exist"),
        (["-o", "{tmp}/out.glb", "--fps", "0"], "should be a number > 0"),
        (["-o", "{tmp}/out.glb", "--fps", "1e6"], "more than the 30000 written"),
        (["-o", "{tmp}/out.glb", "--seed", "1", "--body", "{tmp}/b.ply"], "not allowed"),
        (["-o", "{tmp}/out.glb", "--body", "{tmp}/b.ply", "--model", "m"], "--model draws"),
    ],
)
def test_bad_requests_are_one_line_and_nothing_is_written(tmp_path, capsys, args, needle):
    clip = tmp_path / "clip.bvh"
    clip.write_text(_text())
    args = [a.format(tmp=tmp_path) for a in args]
    assert needle in _error(capsys, ["human", "retarget", str(clip), *args])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.bvh"]


def test_a_missing_clip_is_one_line(tmp_path, capsys):
    missing = tmp_path / "missing.bvh"
    message = _error(capsys, ["human", "retarget", str(missing), "-o", str(tmp_path / "o.glb")])
    assert message.endswith(f"{missing}: no such file")
    assert not any(tmp_path.iterdir())


def _anny():
    from tests.human.conftest import _anny_is_quick

    pytest.importorskip("anny")
    if not _anny_is_quick():
        pytest.skip("anny's cache is not built; set SHAPEMETRIC_ANNY_TESTS=1")


def test_a_clip_on_a_sampled_body(tmp_path, capsys):
    _anny()
    from shapemetric.human.bvh import read_bvh

    clip = tmp_path / "clip.bvh"
    clip.write_text(_text())
    out = tmp_path / "clip.glb"
    args = ["human", "retarget", str(clip), "-o", str(out), "--fps", "30", "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["output"] == str(out) and out.stat().st_size > 100_000
    assert summary["frames"] == 16 and summary["fps"] == 30 and summary["seconds"] == 0.5
    assert summary["joints_mapped"] == 25 and summary["body"] == "seed 0"
    bvh = tmp_path / "clip.bvh.bvh"
    assert main(["human", "retarget", str(clip), "-o", str(bvh), "--seed", "2", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    motion = read_bvh(bvh)
    assert motion.n_frames == 61 and motion.skeleton.names[0] == "root"
    assert np.isfinite(motion.values).all()


def test_a_clip_on_a_body_human_sample_wrote(tmp_path, capsys):
    _anny()
    assert main(["human", "sample", "--n", "1", "-o", str(tmp_path / "s"), "--quiet"]) == 0
    body = tmp_path / "s" / "bodies" / "body_00000.ply"
    clip = tmp_path / "clip.bvh"
    clip.write_text(_text(frames=13))
    out = tmp_path / "clip.glb"
    assert main(["human", "retarget", str(clip), "-o", str(out), "--body", str(body)]) == 0
    assert "13 frames at 120 fps" in capsys.readouterr().err and out.is_file()


def test_a_posed_body_is_one_line_and_nothing_is_written(tmp_path, capsys):
    _anny()
    import trimesh

    assert main(["human", "sample", "--n", "1", "-o", str(tmp_path / "s"), "--quiet"]) == 0
    mesh = trimesh.load(tmp_path / "s" / "bodies" / "body_00000.ply", process=False)
    mesh.vertices[mesh.vertices[:, 0] > 0.3, 2] += 0.2
    mesh.export(tmp_path / "posed.ply")
    clip = tmp_path / "clip.bvh"
    clip.write_text(_text(frames=13))
    out = tmp_path / "clip.glb"
    message = _error(
        capsys,
        ["human", "retarget", str(clip), "-o", str(out), "--body", str(tmp_path / "posed.ply")],
    )
    assert "not an anny body in its rest pose" in message and not out.exists()
