"""Matching meshes as users give them: upsampling, large meshes, mirror images, bad input."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
import trimesh
from threadpoolctl import threadpool_limits

from shapemetric import cores
from shapemetric.errors import InvalidInputError
from shapemetric.matching.correspond import match
from shapemetric.matching.embedding import mesh_embedding, reduced_mesh_embedding
from shapemetric.matching.meshes import match_meshes
from shapemetric.matching.zoomout import zoomout
from tests.shapes import make_bumpy_sphere, random_rotation

#: these tests exercise the matcher's intrinsic engine on purpose
pytestmark = pytest.mark.filterwarnings(
    "ignore::shapemetric.matching.correspond.IntrinsicMatchWarning"
)


@pytest.fixture(scope="module")
def sphere():
    """A bumpy ellipsoid, 642 vertices: no symmetry, not even approximately."""
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    return vertices * [1.3, 1.0, 0.8], faces


def test_a_mesh_matched_to_a_subdivided_copy_recovers_the_identity(sphere):
    """The map is carried from the sample to every vertex through the functional map; the
    copy is also 50 times larger (subdivision keeps the old vertices first)."""
    vertices, faces = sphere
    fine, fine_faces = trimesh.remesh.subdivide(vertices, faces)  # 2,562 vertices
    found = match_meshes(fine * 50.0, fine_faces, vertices, faces, m=60, descriptors="wks")
    assert (found.map == np.arange(len(vertices))).mean() > 0.99
    assert found.orientation == "kept" and found.agreement > 0.9 and not found.reduced


def test_the_descriptor_refinement_keeps_a_subdivided_copy_within_an_edge(sphere):
    """The learned descriptors of a coarse and a fine copy differ a little (a shape unlike
    the bodies they were learned on, meshed twice): the refinement they pull may move a
    vertex to a neighbour of the finer mesh, never further."""
    vertices, faces = sphere
    fine, fine_faces = trimesh.remesh.subdivide(vertices, faces)
    found = match_meshes(fine * 50.0, fine_faces, vertices, faces, m=60)
    moved = np.linalg.norm(fine[found.map] - fine[: len(vertices)], axis=1)
    edge = np.linalg.norm(vertices[faces[:, 0]] - vertices[faces[:, 1]], axis=1).mean()
    assert moved.max() < edge and moved.mean() < 0.15 * edge
    assert (found.map == np.arange(len(vertices))).mean() > 0.7
    assert found.orientation == "kept" and found.agreement > 0.9
    back = match_meshes(vertices, faces, fine, fine_faces, m=60).map
    assert (back[: len(vertices)] == np.arange(len(vertices))).mean() > 0.99


def test_large_meshes_take_the_reduced_basis_and_still_match(sphere):
    vertices, faces = sphere
    fine, fine_faces = trimesh.remesh.subdivide(*trimesh.remesh.subdivide(vertices, faces))
    found = match_meshes(fine, fine_faces, vertices, faces, m=40, large=5000)
    assert found.reduced
    # within one coarse edge of the truth: the reduced basis is an approximation
    distance = np.linalg.norm(fine[found.map] - vertices, axis=1)
    edge = np.linalg.norm(vertices[faces[:, 0]] - vertices[faces[:, 1]], axis=1).mean()
    assert np.median(distance) < 0.5 * edge and np.mean(distance < edge) > 0.95


def test_the_reduced_basis_spans_the_low_eigenfunctions(sphere):
    vertices, faces = sphere
    fine, fine_faces = trimesh.remesh.subdivide(vertices, faces)
    exact = mesh_embedding(fine, fine_faces, m=10)
    reduced = reduced_mesh_embedding(fine, fine_faces, m=10, samples=800)
    overlap = exact.basis.T @ (exact.mass[:, None] * reduced.basis)  # (10, 10), orthogonal
    assert np.linalg.svd(overlap[:6, :8], compute_uv=False).min() > 0.95
    np.testing.assert_allclose(reduced.eigenvalues[:6], exact.eigenvalues[:6], rtol=0.2)


def test_zoomout_keeps_a_true_map_and_improves_a_noisy_one(sphere):
    vertices, faces = sphere
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(vertices))
    moved = (vertices @ random_rotation(1).T)[perm]
    source = mesh_embedding(vertices, faces, m=30)
    target = mesh_embedding(moved, np.argsort(perm)[faces], m=30)
    np.testing.assert_array_equal(zoomout(source, target, perm, 4), perm)
    noisy = perm.copy()
    wrong = rng.random(len(perm)) < 0.3
    noisy[wrong] = rng.integers(0, len(perm), wrong.sum())
    assert (zoomout(source, target, noisy, 4) == perm).mean() > 0.95 > (noisy == perm).mean()


def test_a_mirrored_copy_is_detected(sphere):
    """The only intrinsic map onto a mirror image of a shape without symmetry reverses the
    orientation: the matcher finds no map that keeps it, says so and returns that map."""
    vertices, faces = sphere
    found = match_meshes(vertices, faces, vertices * [-1.0, 1.0, 1.0], faces, m=40)
    assert found.orientation == "not found" and found.agreement < -0.9
    assert (found.map == np.arange(len(vertices))).mean() > 0.99


def test_holes_and_extra_pieces_still_match_and_say_so(sphere):
    vertices, faces = sphere
    holed = faces[np.linalg.norm(vertices[faces].mean(axis=1) - vertices[0], axis=1) > 0.15]
    found = match_meshes(vertices, faces, vertices, holed, m=40)
    kept = np.unique(holed)
    assert (found.map[kept] == kept).mean() > 0.95
    extra = np.r_[vertices, vertices[:3] + 5.0]
    found = match_meshes(vertices, faces, extra, np.r_[faces, [[642, 643, 644]]], m=40)
    assert found.notes and "largest" in found.notes[0] and "2 separate pieces" in found.notes[0]
    assert (found.map[:642] == np.arange(642)).mean() > 0.99
    assert found.map[642:].max() < len(vertices)


def test_non_manifold_input_matches_or_says_why_in_one_line(sphere):
    vertices, faces = sphere
    a, b = faces[0, :2]  # a fin on an existing edge: three faces share it
    fin = np.r_[vertices, [vertices[a] + 0.3 * (vertices[a] - vertices[faces[0, 2]])]]
    finned = np.r_[faces, [[a, b, len(vertices)]]]
    found = match_meshes(vertices, faces, fin, finned, m=40)
    assert (found.map[: len(vertices)] == np.arange(len(vertices))).mean() > 0.95
    flat = np.c_[vertices[:, :2], np.zeros(len(vertices))][:3]
    with pytest.raises(InvalidInputError) as info:
        match_meshes(vertices, faces, flat, [[0, 1, 2]], m=40)
    assert "\n" not in str(info.value)


def test_matching_is_deterministic(sphere):
    vertices, faces = sphere
    moved = vertices @ random_rotation(4).T * [1.1, 0.9, 1.0]
    first = match_meshes(vertices, faces, moved, faces, m=40).map
    np.testing.assert_array_equal(first, match_meshes(vertices, faces, moved, faces, m=40).map)
    e = mesh_embedding(vertices, faces, m=30)
    np.testing.assert_array_equal(match(e, e), np.arange(len(vertices)))


def _two_cores_and_one(vertices, faces):
    """(forks asked for, in order, the map on two cores, the map on one) of the sphere
    matched onto its mirror image (the reflection is asked for), two cores first."""
    mirrored = vertices * [-1.0, 1.0, 1.0]
    forks = []
    real = cores.Later.__init__

    def counting(self, function, fork):
        forks.append(fork)
        real(self, function, fork)

    cores.Later.__init__ = counting
    try:
        with threadpool_limits(limits=2, user_api="blas"):
            two = match_meshes(vertices, faces, mirrored, faces[:, ::-1], m=40)
        with threadpool_limits(limits=1, user_api="blas"):
            one = match_meshes(vertices, faces, mirrored, faces[:, ::-1], m=40)
    finally:
        cores.Later.__init__ = real
    return forks, two, one


def fork_record() -> str:
    """``_two_cores_and_one`` on the sphere, as JSON (for a fresh interpreter)."""
    import json

    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    forks, two, one = _two_cores_and_one(vertices * [1.3, 1.0, 0.8], faces)
    return json.dumps(
        {
            "fork_is_safe": cores._fork_is_safe(),
            "forks": forks,
            "same_map": bool(np.array_equal(two.map, one.map)),
            "second_route": "second route" in one.seconds,
            "trust": one.trust.score,
        }
    )


def test_two_cores_and_one_give_the_same_map(sphere):
    """The embeddings (with each shape's network descriptors), each shape's parts, the
    source's own reflection, half the orientation candidates and the descriptor map's final
    map run in forked processes when two cores are allowed (``cores``); the map, verdict and
    agreement are those of one core."""
    _, two, one = _two_cores_and_one(*sphere)
    np.testing.assert_array_equal(two.map, one.map)
    assert (two.orientation, two.agreement) == (one.orientation, one.agreement)


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
    reason="the matcher forks only on Linux with two cores allowed",
)
def test_the_matcher_forks_each_stage_it_shares_on_two_cores():
    """In a fresh interpreter, where no other thread makes a fork unsafe (in the whole suite
    other tests leave threads behind and everything runs in this process): embeddings, each
    shape's parts, the reflection, the candidates and the descriptor map's final map; the
    map of a mirror image has trust 0, so the second route runs the four after the
    embeddings again; then the same on one core, forking nothing."""
    import json
    import subprocess
    from pathlib import Path

    script = "from tests.matching.test_meshes import fork_record; print(fork_record())"
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=Path(__file__).resolve().parents[2],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    record = json.loads(done.stdout.strip().splitlines()[-1])
    assert record["fork_is_safe"]
    assert record["trust"] < 0.5 and record["second_route"]
    assert record["forks"] == [True] * 9 + [False] * 9
    assert record["same_map"]


def test_a_second_embedding_is_taken_on_the_matched_piece_in_the_units_given(sphere):
    """``second`` gets each matched piece (an extra piece dropped, the target 50 times larger)
    in the units given; its embedding, orthonormal in those units' areas, is rescaled to the
    unit-area piece (else the joint refinement refuses it) and the map stays exact."""
    vertices, faces = sphere
    rng = np.random.default_rng(2)
    perm = rng.permutation(len(vertices))
    moved = 50.0 * (vertices @ random_rotation(5).T)[perm]
    moved_faces = np.argsort(perm)[faces]
    extra = np.r_[moved, moved[:3] + 500.0]  # a second, small piece
    calls = []

    def second(piece_vertices, piece_faces):
        calls.append(len(piece_vertices))
        return mesh_embedding(piece_vertices, piece_faces, m=12)

    found = match_meshes(
        vertices, faces, extra, np.r_[moved_faces, [[642, 643, 644]]], m=40, second=second
    )
    assert calls == [len(vertices), len(vertices)]  # the largest pieces only
    assert "joint" in found.seconds
    assert (found.map[:642] == perm).mean() > 0.99
    plain = match_meshes(vertices, faces, extra, np.r_[moved_faces, [[642, 643, 644]]], m=40)
    assert (found.map == plain.map).mean() > 0.99


def test_a_second_embedding_of_the_wrong_size_is_one_clear_line(sphere):
    vertices, faces = sphere

    def finer(piece_vertices, piece_faces):  # an embedding of another mesh: more rows
        return mesh_embedding(*trimesh.remesh.subdivide(piece_vertices, piece_faces), m=5)

    with pytest.raises(InvalidInputError, match="second source embedding") as info:
        match_meshes(vertices, faces, vertices, faces, m=40, second=finer)
    assert "\n" not in str(info.value)


def test_a_map_of_low_trust_gets_a_second_route_from_the_signature(sphere, monkeypatch):
    """The network's route forced to a scrambled map: the pair is matched again with
    hypotheses from the wave kernel signature alone (the network's refinement kept), and
    that map, of higher trust, is the one returned, with a note saying so."""
    import shapemetric.matching.meshes as meshes

    vertices, faces = sphere
    fine, fine_faces = trimesh.remesh.subdivide(vertices, faces)
    real = meshes.match_details
    calls, maps = [], []

    def scrambled_first(*embeddings, **options):
        found = real(*embeddings, **options)
        calls.append(("source_descriptors" in options, "source_features" in options))
        if len(calls) == 1:  # the network's route: a scrambled map
            found = meshes.replace(found, map=np.random.default_rng(0).permutation(found.map))
        maps.append(found.map)
        return found

    monkeypatch.setattr(meshes, "match_details", scrambled_first)
    found = match_meshes(fine, fine_faces, vertices, faces, m=60)
    assert calls == [(True, True), (False, True)]  # hypotheses from the signature, refined
    assert np.array_equal(found.map, maps[1]) and not np.array_equal(found.map, maps[0])
    assert found.trust.score > 0.5 and "second route" in found.seconds
    assert (found.map == np.arange(len(vertices))).mean() > 0.7  # the subdivided copy
    assert any("signature's" in note and "was kept" in note for note in found.notes)


def test_a_map_of_good_trust_takes_one_route(sphere):
    vertices, faces = sphere
    fine, fine_faces = trimesh.remesh.subdivide(vertices, faces)
    found = match_meshes(fine, fine_faces, vertices, faces, m=60)
    assert found.trust.score >= 0.5 and "second route" not in found.seconds
