"""`shapemetric human animate` and `human sample --posed`: outputs and bad input."""

import json

import numpy as np
import pytest

from shapemetric.cli import main
from shapemetric.human.bvh import Skeleton, motion_from_rotations, read_bvh, write_bvh
from shapemetric.human.poses import cmu_expmap_skeleton
from tests.human.conftest import _anny_is_quick

pytest.importorskip("torch")


def _error(capsys, args):
    try:
        status = main(args)
    except SystemExit as exit:  # argparse's usage errors
        status = exit.code
    assert status == 2
    message = capsys.readouterr().err.strip()
    assert "\n" not in message
    return message


def test_animate_writes_a_smooth_bvh(tmp_path, capsys):
    from shapemetric.human.motion import frame_steps, step_bound

    out = tmp_path / "motion.bvh"
    assert main(["human", "animate", "--frames", "24", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    clip = read_bvh(out)
    assert clip.n_frames == 24 and clip.fps == pytest.approx(30)
    assert summary["max_step_deg"] <= step_bound(30)
    assert frame_steps(clip.local_rotations()[:, 1:]).max() <= step_bound(30)


def _clip(tmp_path, skeleton, name="keys.bvh", frames=2):
    rotations = np.tile(np.eye(3), (frames, skeleton.n_joints, 1, 1))
    path = tmp_path / name
    write_bvh(path, motion_from_rotations(skeleton, rotations, None, 1 / 30))
    return path


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--frames", "0"], "at least 2 frames"),
        (["--frames", "-3"], "at least 2 frames"),
        (["--frames", "10", "--keys", "1"], "at least 2 key poses"),
    ],
)
def test_bad_motion_requests_are_one_line(tmp_path, capsys, args, needle):
    message = _error(capsys, ["human", "animate", "-o", str(tmp_path / "m.bvh"), *args])
    assert needle in message


def test_a_motion_file_must_be_glb_or_bvh(tmp_path, capsys):
    message = _error(capsys, ["human", "animate", "--frames", "5", "-o", str(tmp_path / "m.fbx")])
    assert ".glb or .bvh" in message


def test_key_poses_of_another_skeleton_are_refused(tmp_path, capsys):
    cmu = cmu_expmap_skeleton()
    keep = 5  # the hips and the left leg: no arms, no spine
    small = Skeleton(
        cmu.names[:keep],
        cmu.parents[:keep],
        cmu.offsets[:keep],
        cmu.channels[:keep],
        cmu.end_sites[:keep],
    )
    keys = _clip(tmp_path, small)
    out = str(tmp_path / "m.glb")
    message = _error(capsys, ["human", "animate", "--frames", "9", "-o", out, "--poses", str(keys)])
    assert "cannot be retargeted" in message and "the left arm: LeftArm" in message
    out = str(tmp_path / "m.bvh")
    message = _error(capsys, ["human", "animate", "--frames", "9", "-o", out, "--poses", str(keys)])
    assert "another skeleton than the model's" in message


def test_given_key_poses_drive_the_motion(tmp_path, capsys):
    keys = _clip(tmp_path, cmu_expmap_skeleton(), frames=2)
    out = tmp_path / "m.bvh"
    assert main(["human", "animate", "--frames", "8", "-o", str(out), "--poses", str(keys)]) == 0
    assert read_bvh(out).n_frames == 8


@pytest.mark.skipif(not _anny_is_quick(), reason="anny is not cached here (minutes to build)")
def test_sample_posed_writes_meshes_and_rigged_glb(tmp_path, capsys):
    pytest.importorskip("pygltflib")
    import trimesh

    out = tmp_path / "s"
    picture = tmp_path / "posed.png"
    args = ["human", "sample", "--n", "2", "-o", str(out), "--posed", "--quiet"]
    assert main([*args, "--render", str(picture)]) == 0
    rest = trimesh.load(out / "bodies" / "body_00001.ply", process=False)
    posed = trimesh.load(out / "posed" / "body_00001.ply", process=False)
    assert len(posed.vertices) == len(rest.vertices)
    assert np.abs(posed.vertices - rest.vertices).max() > 0.05  # it is posed
    glb = trimesh.load(out / "posed" / "body_00001.glb")
    assert len(glb.geometry) == 1
    assert picture.stat().st_size > 0


@pytest.mark.skipif(not _anny_is_quick(), reason="anny is not cached here (minutes to build)")
def test_animate_glb_checks_its_sampled_keys(tmp_path, capsys):
    pytest.importorskip("pygltflib")
    out = tmp_path / "m.glb"
    assert main(["human", "animate", "--frames", "45", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["keys_redrawn"] >= 0 and out.stat().st_size > 0
    bvh = tmp_path / "m.bvh"  # no body, no check
    assert main(["human", "animate", "--frames", "45", "-o", str(bvh), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["keys_redrawn"] == 0
