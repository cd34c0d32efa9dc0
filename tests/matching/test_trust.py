"""A map's trust, from the map and the shapes alone: a shape against itself is trusted, a
scrambled or collapsed map is not, and the measures behave as their definitions say."""

from __future__ import annotations

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.matching.embedding import mesh_embedding
from shapemetric.matching.meshes import match_meshes
from shapemetric.matching.orientation import orientation_agreement, surface
from shapemetric.matching.trust import WARN_BELOW, map_trust
from tests.shapes import make_bumpy_sphere, random_rotation


@pytest.fixture(scope="module")
def shape():
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    vertices = vertices * [1.3, 1.0, 0.8]
    area = (
        0.5
        * np.linalg.norm(
            np.cross(
                vertices[faces[:, 1]] - vertices[faces[:, 0]],
                vertices[faces[:, 2]] - vertices[faces[:, 0]],
            ),
            axis=1,
        ).sum()
    )
    vertices = vertices / np.sqrt(area)  # unit area, as match_meshes embeds its pieces
    return vertices, faces, mesh_embedding(vertices, faces, m=30)


def test_the_identity_map_keeps_area_and_orthogonality_exactly(shape):
    vertices, faces, embedding = shape
    identity = np.arange(len(vertices))
    trust = map_trust(embedding, embedding, identity, agreement=1.0)
    assert trust.area == pytest.approx(0.0, abs=1e-9)
    assert trust.orthogonality == pytest.approx(0.0, abs=1e-9)
    assert trust.score == pytest.approx(1.0)


def test_a_scrambled_map_gets_low_trust(shape):
    vertices, faces, embedding = shape
    scrambled = np.random.default_rng(0).permutation(len(vertices))
    oriented = surface(vertices, faces)
    agreement = orientation_agreement(scrambled, oriented, oriented)
    trust = map_trust(embedding, embedding, scrambled, agreement)
    assert trust.score < 0.1 and trust.orthogonality > 0.5


def test_a_collapsed_map_loses_the_area_factor(shape):
    vertices, faces, embedding = shape
    half = np.flatnonzero(vertices[:, 0] > 0)
    collapsed = half[
        np.argmin(np.linalg.norm(vertices[:, None] - vertices[half][None], axis=2), axis=1)
    ]
    trust = map_trust(embedding, embedding, collapsed)
    assert trust.area > 0.5 and trust.score < WARN_BELOW


def test_a_mirror_image_is_distrusted_by_its_orientation_alone(shape):
    vertices, faces, embedding = shape
    identity = np.arange(len(vertices))
    assert map_trust(embedding, embedding, identity, agreement=-1.0).score == 0.0


def test_trust_does_not_depend_on_the_shapes_sizes(shape):
    vertices, faces, embedding = shape
    bigger = mesh_embedding(vertices * 7.0, faces, m=30)
    identity = np.arange(len(vertices))
    a = map_trust(embedding, embedding, identity[::-1].copy())
    b = map_trust(bigger, embedding, identity[::-1].copy())
    assert a.score == pytest.approx(b.score, rel=1e-6)


def test_match_meshes_trusts_a_rotated_copy_and_reports_it(shape):
    vertices, faces, _ = shape
    moved = vertices @ random_rotation(3).T * 4.0
    found = match_meshes(vertices, faces, moved, faces, m=40)
    assert (found.map == np.arange(len(vertices))).mean() > 0.95
    assert found.trust.score > 0.8


def test_a_map_naming_missing_vertices_is_refused(shape):
    _, _, embedding = shape
    with pytest.raises(InvalidInputError, match="outside the source"):
        map_trust(embedding, embedding, np.full(embedding.n, embedding.n))


def test_the_trust_of_a_map_found_elsewhere_agrees_with_the_matchers_own(shape):
    from shapemetric.matching import mesh_map_trust

    vertices, faces, _ = shape
    moved = vertices @ random_rotation(5).T * 3.0
    found = match_meshes(vertices, faces, moved, faces, m=40)
    again = mesh_map_trust(vertices, faces, moved, faces, found.map)
    assert again.score == pytest.approx(found.trust.score, abs=0.05)
    scrambled = np.random.default_rng(1).permutation(len(vertices))
    assert mesh_map_trust(vertices, faces, moved, faces, scrambled).score < 0.1
