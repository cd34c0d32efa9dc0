"""A folder, a glob or a list file names the inputs; bad ones are one error before work."""

from pathlib import Path

import pytest

from shapemetric.batch.inputs import check_out_folder, collect_inputs, is_many
from shapemetric.errors import InvalidInputError


@pytest.fixture
def tree(tmp_path):
    root = tmp_path / "scans"
    (root / "sub").mkdir(parents=True)
    for name in ("a.ply", "sub/b.obj", "notes.md", ".hidden/c.ply"):
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text("x")
    return root


def test_a_folder_is_searched_recursively_by_suffix(tree):
    found = collect_inputs(tree, (".ply", ".obj"), "meshes")
    assert [i.relative.as_posix() for i in found] == ["a.ply", "sub/b.obj"]
    assert is_many(tree) and not is_many(tree / "a.ply")


def test_a_glob_keeps_paths_below_its_fixed_part(tree):
    found = collect_inputs(f"{tree}/**/*.obj", (".ply",), "meshes")
    assert [i.relative.as_posix() for i in found] == ["sub/b.obj"]
    assert is_many(f"{tree}/*.ply")


def test_a_list_file_names_its_inputs_and_a_missing_one_is_refused(tree):
    listing = tree.parent / "list.txt"
    listing.write_text("# my scans\nscans/a.ply\n\nscans/sub/b.obj\n")
    found = collect_inputs(listing, (".ply",), "meshes")
    assert [i.relative.as_posix() for i in found] == ["a.ply", "sub/b.obj"]
    listing.write_text("scans/a.ply\nscans/gone.ply\n")
    with pytest.raises(InvalidInputError, match="1 listed input.*gone.ply"):
        collect_inputs(listing, (".ply",), "meshes")


def test_an_output_folder_inside_the_input_folder_is_refused(tree):
    found = collect_inputs(tree, (".ply",), "meshes")
    with pytest.raises(InvalidInputError, match="inside the input folder"):
        check_out_folder(tree / "out", found, tree)
    check_out_folder(tree.parent / "out", found, tree)


def test_nothing_found_is_one_error(tmp_path):
    with pytest.raises(InvalidInputError, match="no meshes found"):
        collect_inputs(tmp_path, (".ply",), "meshes")
    assert Path(tmp_path).is_dir()
