"""The FAUST (BCICP layout) reader: files the test writes, and the shared data when present."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from shapemetric.datasets.faust import (
    faust_shapes,
    ground_truth_map,
    ground_truth_points,
    read_faust_shape,
    read_pairs,
    read_vts,
)
from shapemetric.errors import InvalidInputError
from shapemetric.evaluate.matching import GeodesicDistances, geodesic_errors, surface_area

FAUST = Path(__file__).resolve().parents[3] / "shared" / "data" / "correspondence" / "bcicp"
FAUST = FAUST / "Dataset" / "FAUST"


def _write_set(root: Path) -> Path:
    """Two tiny shapes (an octahedron each), 4 shared points, a pairs file."""
    mesh = trimesh.creation.icosphere(subdivisions=0)  # 12 vertices
    folder = root / "FAUST" / "vtx_5k"
    (folder / "corres").mkdir(parents=True)
    for name in ("tr_reg_000", "tr_reg_001"):
        mesh.export(folder / f"{name}.off")
    # point i lies at these 1-based vertices; tr_reg_001 puts points 0 and 1 on one vertex
    (folder / "corres" / "tr_reg_000.vts").write_text("1\n2\n3\n4\n")
    (folder / "corres" / "tr_reg_000.sym.vts").write_text("2\n1\n4\n3\n")
    (folder / "corres" / "tr_reg_001.vts").write_text("5\n5\n7\n12\n")
    (folder / "corres" / "sampleID.vts").write_text("1\n2\n3\n4\n")
    (root / "FAUST" / "test_pairs.txt").write_text(
        "tr_reg_000\ttr_reg_001\ntr_reg_001\ttr_reg_000\n\n"
    )
    return root / "FAUST"


def test_reads_the_written_layout(tmp_path):
    root = _write_set(tmp_path)
    assert faust_shapes(root) == ["tr_reg_000", "tr_reg_001"]
    assert faust_shapes(root / "vtx_5k") == ["tr_reg_000", "tr_reg_001"]
    a = read_faust_shape(root, "tr_reg_000")
    b = read_faust_shape(root, "tr_reg_001")
    assert a.vertices.shape == (12, 3) and a.faces.shape == (20, 3)
    np.testing.assert_array_equal(a.points, [0, 1, 2, 3])  # 0-based
    np.testing.assert_array_equal(a.symmetric_points, [1, 0, 3, 2])
    assert b.symmetric_points is None
    assert read_pairs(root) == [("tr_reg_000", "tr_reg_001"), ("tr_reg_001", "tr_reg_000")]
    assert read_pairs(root / "test_pairs.txt") == read_pairs(root)


def test_ground_truth_map_through_the_shared_points(tmp_path):
    root = _write_set(tmp_path)
    a = read_faust_shape(root, "tr_reg_000")
    b = read_faust_shape(root, "tr_reg_001")
    target, source = ground_truth_points(a, b)
    np.testing.assert_array_equal(target, [4, 4, 6, 11])
    np.testing.assert_array_equal(source, [0, 1, 2, 3])
    mapping = ground_truth_map(a, b)  # target b -> source a
    expected = np.full(12, -1)
    expected[[4, 6, 11]] = [0, 2, 3]  # vertex 4 holds points 0 and 1: the first wins
    np.testing.assert_array_equal(mapping, expected)
    filled = ground_truth_map(a, b, fill=True)
    assert np.all(filled >= 0) and np.all(filled[[4, 6, 11]] == [0, 2, 3])
    nearest = np.argmin(np.linalg.norm(b.vertices[[4, 6, 11]] - b.vertices[0], axis=1))
    assert filled[0] == [0, 2, 3][nearest]
    mirrored = ground_truth_map(a, b, symmetric=True)
    np.testing.assert_array_equal(mirrored[[4, 6, 11]], [1, 3, 2])
    with pytest.raises(InvalidInputError, match="no .sym.vts"):
        ground_truth_map(b, a, symmetric=True)


@pytest.mark.parametrize(
    ("content", "words"),
    [("1\n2\nx\n", "'x' is not an integer"), ("1\n13\n", "out of range"), ("", "no vertex ids")],
)
def test_bad_vts_one_line(tmp_path, content, words):
    path = tmp_path / "a.vts"
    path.write_text(content)
    with pytest.raises(InvalidInputError) as info:
        read_vts(path, 12)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_bad_layout_one_line(tmp_path):
    root = _write_set(tmp_path)
    (tmp_path / "pairs3.txt").write_text("a b c\n")
    (tmp_path / "empty.txt").write_text("\n# nothing\n")
    (root / "vtx_5k" / "corres" / "tr_reg_000.sym.vts").write_text("1\n2\n")
    cases = [
        (lambda: faust_shapes(tmp_path / "nowhere"), "no such folder"),
        (lambda: faust_shapes(tmp_path), "not a FAUST folder"),
        (lambda: read_faust_shape(root, "tr_reg_999"), "no such shape"),
        (lambda: read_faust_shape(root, "tr_reg_000"), "but tr_reg_000.vts has 4"),
        (lambda: read_pairs(tmp_path / "pairs3.txt"), "expected two shape names"),
        (lambda: read_pairs(tmp_path / "empty.txt"), "lists no pairs"),
        (lambda: read_pairs(tmp_path / "none.txt"), "no such pairs file"),
    ]
    for call, words in cases:
        with pytest.raises(InvalidInputError) as info:
            call()
        assert words in str(info.value) and "\n" not in str(info.value)


@pytest.mark.skipif(not FAUST.is_dir(), reason=f"the shared FAUST data are absent ({FAUST})")
def test_the_shared_faust_data():
    names = faust_shapes(FAUST)
    assert len(names) == 100 and names[0] == "tr_reg_000"
    pairs = read_pairs(FAUST)
    assert len(pairs) == 300 and all(s in names and t in names for s, t in pairs)
    source = read_faust_shape(FAUST, pairs[0][0])
    target = read_faust_shape(FAUST, pairs[0][1])
    assert len(source.points) == len(target.points) == 5000
    assert 4990 < len(source.vertices) < 5010 and source.symmetric_points is not None
    # the true map scores 0, its mirror image far from 0 (50 points, exact geodesics)
    target_ids, source_ids = ground_truth_points(source, target)
    mapping = np.zeros(len(target.vertices), dtype=np.int64)
    pick = np.unique(target_ids, return_index=True)[1][:50]
    mapping[target_ids[pick]] = source_ids[pick]
    distances = GeodesicDistances(source.vertices, source.faces, "exact")
    area = surface_area(source.vertices, source.faces)
    assert np.all(
        geodesic_errors(mapping, target_ids[pick], source_ids[pick], distances, area) == 0
    )
    mirror = ground_truth_points(source, target, symmetric=True)[1]
    flipped = geodesic_errors(mapping, target_ids[pick], mirror[pick], distances, area)
    assert np.median(flipped) > 0.05
