"""Parts matched onto their mirror twins: found by the seams they leave, and sent back
through the shape's own reflection only when that closes the seam."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from shapemetric.datasets.faust import ground_truth_points, read_faust_shape
from shapemetric.evaluate.matching import GeodesicDistances, geodesic_errors
from shapemetric.matching import match_meshes
from shapemetric.matching.orientation import surface
from shapemetric.matching.swapped_parts import (
    SEAM_JUMP,
    cut_parts,
    edges,
    mend_swapped_parts,
    seams,
)
from shapemetric.mesh.area import surface_area

FAUST = Path(__file__).resolve().parents[3] / "shared/data/correspondence/bcicp/Dataset/FAUST"


@pytest.fixture(scope="module")
def sphere():
    """An icosphere (symmetric under x -> -x, vertex for vertex) and its mirror self-map."""
    mesh = trimesh.creation.icosphere(subdivisions=4)
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    distance, mirror = cKDTree(vertices).query(vertices * [-1.0, 1.0, 1.0])
    assert distance.max() < 1e-9
    return vertices, faces, mirror


def _mend(p2p, vertices, faces, reflection):
    """``mend_swapped_parts`` of a map of the sphere onto itself."""
    sphere = surface(vertices, faces)
    return mend_swapped_parts(p2p, sphere, sphere, reflection)


def _swapped_cap(vertices, mirror):
    """The identity, but for the cap x > 0.6 sent onto the other side's cap."""
    cap = np.flatnonzero(vertices[:, 0] > 0.6)
    p2p = np.arange(len(vertices))
    p2p[cap] = mirror[cap]
    return p2p, cap


def test_edges_are_each_unique_edge_once():
    tetrahedron = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3]])
    found = edges(tetrahedron)
    assert found.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]


def test_a_map_without_seams_is_one_part_and_left_alone(sphere):
    vertices, faces, _ = sphere
    identity = np.arange(len(vertices))
    scale = np.sqrt(surface_area(vertices, faces))
    assert not seams(identity, vertices, scale, edges(faces)).any()
    assert cut_parts(identity, vertices, scale, edges(faces), len(vertices)) == []

    def never():
        raise AssertionError("the reflection is asked for only when there are parts")

    mended, swapped = _mend(identity, vertices, faces, never)
    np.testing.assert_array_equal(mended, identity)
    assert swapped == 0


def test_a_cap_on_its_mirror_twin_is_cut_off_and_swapped_back(sphere):
    vertices, faces, mirror = sphere
    p2p, cap = _swapped_cap(vertices, mirror)
    scale = np.sqrt(surface_area(vertices, faces))
    cut = seams(p2p, vertices, scale, edges(faces))
    # the seam runs round the cap's rim: every seam edge has one end in the cap
    in_cap = np.isin(edges(faces)[cut], cap)
    assert cut.any() and np.all(in_cap.sum(axis=1) == 1)
    parts = cut_parts(p2p, vertices, scale, edges(faces), len(vertices))
    assert len(parts) == 1
    np.testing.assert_array_equal(parts[0], cap)
    mended, swapped = _mend(p2p, vertices, faces, lambda: mirror)
    assert swapped == 1
    np.testing.assert_array_equal(mended, np.arange(len(vertices)))


def test_a_swap_that_does_not_close_the_rim_is_not_kept(sphere):
    """Through a 'reflection' that is the identity, the cap stays where it was."""
    vertices, faces, mirror = sphere
    p2p, _ = _swapped_cap(vertices, mirror)
    identity = np.arange(len(vertices))
    mended, swapped = _mend(p2p, vertices, faces, lambda: identity)
    assert swapped == 0
    np.testing.assert_array_equal(mended, p2p)


def test_a_right_part_beside_a_mirrored_rest_is_not_turned_inside_out(sphere):
    """The sphere mirrored but for one cap, which is right: sending the cap through the
    reflection would close its rim, but would reverse the only part that keeps the
    orientation, so it is not kept."""
    vertices, faces, mirror = sphere
    p2p, cap = _swapped_cap(vertices, mirror)
    rest = np.setdiff1d(np.arange(len(vertices)), cap)
    p2p[rest], p2p[cap] = mirror[rest], cap
    mended, swapped = _mend(p2p, vertices, faces, lambda: mirror)
    assert swapped == 0
    np.testing.assert_array_equal(mended, p2p)


def test_two_exchanged_caps_both_come_back(sphere):
    """Caps at +x and -x sent onto each other: both parts are swapped back."""
    vertices, faces, mirror = sphere
    caps = np.flatnonzero(np.abs(vertices[:, 0]) > 0.6)
    p2p = np.arange(len(vertices))
    p2p[caps] = mirror[caps]
    mended, swapped = _mend(p2p, vertices, faces, lambda: mirror)
    assert swapped == 2
    np.testing.assert_array_equal(mended, np.arange(len(vertices)))


def test_no_reflection_leaves_the_map(sphere):
    vertices, faces, mirror = sphere
    p2p, _ = _swapped_cap(vertices, mirror)
    mended, swapped = _mend(p2p, vertices, faces, lambda: None)
    assert swapped == 0
    np.testing.assert_array_equal(mended, p2p)


def test_small_jumps_are_not_seams(sphere):
    """A map that moves every vertex to a neighbour jumps less than ``SEAM_JUMP``."""
    vertices, faces, _ = sphere
    e = edges(faces)
    neighbour = np.arange(len(vertices))
    neighbour[e[:, 0]] = e[:, 1]
    scale = np.sqrt(surface_area(vertices, faces))
    lengths = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    assert 3 * lengths.max() < SEAM_JUMP * scale
    assert not seams(neighbour, vertices, scale, e).any()


@pytest.mark.skipif(not FAUST.is_dir(), reason=f"FAUST_r is not at {FAUST}")
def test_forearms_on_the_wrong_side_come_back_on_a_faust_training_pair():
    """FAUST training shapes 51 and 0 (people 5 and 0): without the step, both forearms of
    the map land on the other side's (mean error 0.17 of sqrt(area)); with it, the map is
    as good as the others (0.012)."""
    source, target = read_faust_shape(FAUST, "tr_reg_051"), read_faust_shape(FAUST, "tr_reg_000")
    found = match_meshes(source.vertices, source.faces, target.vertices, target.faces)
    assert any("mirror twin" in note for note in found.notes)
    target_points, source_points = ground_truth_points(source, target)
    errors = geodesic_errors(
        found.map,
        target_points,
        source_points,
        GeodesicDistances(source.vertices, source.faces, "heat"),
        surface_area(source.vertices, source.faces),
    )
    assert errors.mean() < 0.03
