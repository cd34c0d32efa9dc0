"""Atomic output."""

import os

import pytest

from shapemetric.files import atomic_path


def test_success_renames_with_ordinary_permissions(tmp_path):
    target = tmp_path / "out.txt"
    with atomic_path(target) as temporary:
        assert temporary.parent == tmp_path and temporary.suffix == ".txt"
        temporary.write_text("done")
    assert target.read_text() == "done"
    reference = tmp_path / "plain.txt"
    reference.write_text("x")
    assert os.stat(target).st_mode == os.stat(reference).st_mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt", "plain.txt"]


def test_failure_leaves_the_old_target_and_no_temporary(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as temporary:
        temporary.write_text("half")
        raise RuntimeError("writer failed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_missing_folder_is_reported(tmp_path):
    with pytest.raises(FileNotFoundError), atomic_path(tmp_path / "no" / "out.txt"):
        pass


def test_a_merged_folder_keeps_the_files_it_does_not_write(tmp_path):
    from shapemetric.files import atomic_folder

    target = tmp_path / "out"
    (target / "bodies").mkdir(parents=True)
    (target / "mine.txt").write_text("keep me")
    (target / "poses.bvh").write_text("old")
    (target / "bodies" / "stale.ply").write_text("old")
    with atomic_folder(target, merge=True) as staging:
        (staging / "poses.bvh").write_text("new")
        (staging / "bodies").mkdir()
        (staging / "bodies" / "body_00000.ply").write_text("new")
    assert (target / "mine.txt").read_text() == "keep me"
    assert (target / "poses.bvh").read_text() == "new"
    assert sorted(p.name for p in (target / "bodies").iterdir()) == ["body_00000.ply"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging left
