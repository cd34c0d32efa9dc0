"""The views that show the most saliency: known answers, a slow obvious reference, distinct
views, determinism and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shapemetric.errors import InvalidInputError
from shapemetric.saliency import best_views
from shapemetric.saliency.viewpoint import camera_up, view_scores, visible_vertices


def _cube(subdivisions: int = 3):
    """A welded cube [-1, 1]^3, each side cut into 2^subdivisions squares a side."""
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    for _ in range(subdivisions):
        box = box.subdivide()
    box.merge_vertices()
    return np.asarray(box.vertices), np.asarray(box.faces)


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def test_a_cube_salient_on_its_plus_x_side_is_seen_from_plus_x():
    # each triangle with its own corners, so that the map is 1 on the +x side only (a welded
    # cube would share the side's edge values with its neighbours, and the best view would
    # lean a few degrees toward them)
    box = trimesh.Trimesh(*_cube(), process=False)
    box.unmerge_vertices()
    vertices, faces = np.asarray(box.vertices), np.asarray(box.faces)
    on_side = np.asarray(box.face_normals)[:, 0] > 0.99
    values = np.zeros(len(vertices))
    values[faces[on_side].ravel()] = 1.0
    best = best_views(vertices, faces, values)
    (view,) = best.views
    assert _angle(view.direction, [1.0, 0.0, 0.0]) < 2.0
    assert abs(view.up @ [0.0, 1.0, 0.0]) > 0.99  # upright
    # the side projects to its whole area (4 in the cube's units, radius sqrt 3 -> 4 / 3)
    assert view.score == pytest.approx(4.0 / 3.0, rel=0.03)


def test_the_most_visible_area_of_a_box_is_seen_along_its_sides_areas():
    # a box's projected area is |d| . (its sides' areas): largest along (2 x 0.5, 4 x 0.5, 4 x 2)
    box = trimesh.creation.box(extents=(4.0, 2.0, 0.5)).subdivide().subdivide()
    best = best_views(np.asarray(box.vertices), np.asarray(box.faces), np.ones(len(box.vertices)))
    expected = np.array([1.0, 2.0, 8.0]) / np.sqrt(69.0)
    assert _angle(np.abs(best.views[0].direction), expected) < 2.0
    radius = np.linalg.norm([2.0, 1.0, 0.25])
    assert best.views[0].visible_area == pytest.approx(np.sqrt(69.0) / radius**2, rel=0.01)


# ------------------------------------------------------------------ the slow reference


def _ray_hits(origins, direction, triangles, eps=1e-9):
    """(n,) bool: whether the ray origin + t direction, t > eps, meets any triangle
    (Moller-Trumbore against every triangle)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = e1 @ p if e1.ndim == 1 else np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    hits = np.zeros(len(origins), dtype=bool)
    for k, origin in enumerate(origins):
        s = origin - a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = (q @ direction) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hits[k] = np.any(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > eps))
    return hits


def _slow_score(vertices, faces, values, direction, samples=6):
    """Sum over faces of (mean corner value) x area x |cos| x the share of the face's sample
    points from which a ray toward the camera leaves the shape; in the units of the module
    (the bounding ball about the box centre scaled to radius 1)."""
    centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    radius = np.linalg.norm(vertices - centre, axis=1).max()
    v = (vertices - centre) / radius
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    triangles = v[faces]
    # barycentric centres of the samples^2 small triangles of a regular split
    weights = []
    for i in range(samples):
        for j in range(samples - i):
            weights.append(((i + 1 / 3) / samples, (j + 1 / 3) / samples))
            if i + j < samples - 1:
                weights.append(((i + 2 / 3) / samples, (j + 2 / 3) / samples))
    weights = np.array(weights)
    total = 0.0
    for f, (a, b, c) in enumerate(triangles):
        normal = np.cross(b - a, c - a)
        projected = 0.5 * abs(normal @ d)
        if projected == 0:
            continue
        points = a + weights[:, :1] * (b - a) + weights[:, 1:] * (c - a)
        others = np.delete(triangles, f, axis=0)
        seen = 1.0 - _ray_hits(points, d, others).mean()
        total += values[faces[f]].mean() * projected * seen
    return total


def _scene():
    """An icosphere with a slab in front of it (+z): a hidden part, a shadowing box."""
    sphere = trimesh.creation.icosphere(subdivisions=2)
    slab = trimesh.creation.box(extents=(0.9, 0.7, 0.2))
    slab.apply_translation((0.35, 0.2, 1.5))
    mesh = trimesh.util.concatenate([sphere, slab])
    values = np.random.default_rng(3).uniform(0.0, 1.0, len(mesh.vertices))
    return np.asarray(mesh.vertices), np.asarray(mesh.faces), values


@pytest.mark.parametrize(
    "direction", [(0.0, 0.0, 1.0), (0.3, 0.5, 0.8), (-0.7, 0.1, 0.2), (0.2, -0.4, -0.9)]
)
def test_a_views_score_is_the_slow_obvious_sum_over_its_visible_faces(direction):
    vertices, faces, values = _scene()
    fast, _ = view_scores(vertices, faces, values, [direction], resolution=1024)
    slow = _slow_score(vertices, faces, values, direction)
    assert fast[0] == pytest.approx(slow, rel=0.01)


def test_the_visible_area_of_a_sphere_is_a_disc():
    sphere = trimesh.creation.icosphere(subdivisions=4)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    scores, areas = view_scores(v, f, np.ones(len(v)), np.eye(3), resolution=512)
    radius = np.linalg.norm(v - 0.5 * (v.min(0) + v.max(0)), axis=1).max()
    # the polyhedron's silhouette is a little inside the unit disc
    assert np.allclose(areas, np.pi / radius**2, rtol=0.01)
    assert np.allclose(scores, areas)


# ------------------------------------------------------------------ distinct views


def test_n_views_are_distinct_best_first_and_separated():
    vertices, faces, values = _scene()
    best = best_views(vertices, faces, values, n=4, separation=60.0)
    assert len(best.views) == 4 and best.warnings == []
    scores = [v.score for v in best.views]
    directions = np.array([v.direction for v in best.views])
    assert np.allclose(np.linalg.norm(directions, axis=1), 1.0)
    for i in range(4):
        for j in range(i):
            assert _angle(directions[i], directions[j]) >= 60.0 - 1e-6
    # the first is the best; the others need not be ordered after refinement, but none
    # beats the first
    assert scores[0] == max(scores)


def test_the_same_input_gives_the_same_views():
    vertices, faces, values = _scene()
    first = best_views(vertices, faces, values, n=3)
    second = best_views(vertices.copy(), faces.copy(), values.copy(), n=3)
    assert first.to_json() == second.to_json()


def test_cameras_look_at_the_centre_from_outside_the_shape():
    vertices, faces, values = _scene()
    (view,) = best_views(vertices, faces, values).views
    assert np.allclose(view.focal_point, 0.5 * (vertices.min(0) + vertices.max(0)))
    offset = view.position - view.focal_point
    assert np.allclose(offset / np.linalg.norm(offset), view.direction)
    assert np.linalg.norm(offset) > view.radius
    assert abs(view.up @ view.direction) < 1e-9
    record = best_views(vertices, faces, values).to_json()["views"][0]
    assert set(record) >= {"rank", "direction", "up", "position", "score"}


def test_too_many_views_for_the_separation_are_refused_or_reported():
    vertices, faces, values = _scene()
    with pytest.raises(InvalidInputError, match="n should be at most 6 for views 90 degrees apart"):
        best_views(vertices, faces, values, n=7, separation=90.0)
    # 4 directions 120 degrees apart do not exist (the tetrahedron's are 109.5)
    found = best_views(vertices, faces, values, n=4, separation=120.0, candidates=64)
    assert len(found.views) < 4 and "only" in found.warnings[0]


# ------------------------------------------------------------------ cameras, visibility


def test_the_picture_is_upright_and_a_top_view_has_the_front_at_the_bottom():
    for d in ([1.0, 0.0, 0.0], [0.3, 0.4, -0.8], [0.0, -0.6, 0.8]):
        up = camera_up(d)
        assert up @ [0.0, 1.0, 0.0] > 0 and abs(up @ d) < 1e-9
    assert np.allclose(camera_up([0.0, 1.0, 0.0]), [0.0, 0.0, -1.0])
    assert np.allclose(camera_up([0.0, 0.0, 1.0], up=[0.0, 0.0, 1.0]), [0.0, 1.0, 0.0])


def test_visible_vertices_of_a_cube_from_plus_x():
    vertices, faces = _cube(2)
    seen = visible_vertices(vertices, faces, [1.0, 0.0, 0.0])
    assert seen[vertices[:, 0] > 1 - 1e-9].all()
    assert not seen[vertices[:, 0] < 1 - 1e-9].any()  # the rest is behind or edge-on ...
    seen = visible_vertices(vertices, faces, [1.0, 1.0, 0.0])
    x, y = vertices[:, 0], vertices[:, 1]
    assert seen[(x > 1 - 1e-9) | (y > 1 - 1e-9)].all()
    assert not seen[((x < -1 + 1e-9) & (y < 1 - 1e-9)) | ((y < -1 + 1e-9) & (x < 1 - 1e-9))].any()


# ------------------------------------------------------------------ bad input


def test_bad_input_is_refused_with_a_message_naming_it():
    vertices, faces, values = _scene()
    with pytest.raises(InvalidInputError, match="the map has 10 values but the mesh has"):
        best_views(vertices, faces, values[:10])
    with pytest.raises(InvalidInputError, match="point cloud"):
        best_views(vertices, None, values)
    with pytest.raises(InvalidInputError, match="n should be a whole number >= 1"):
        best_views(vertices, faces, values, n=0)
    with pytest.raises(InvalidInputError, match="NaN"):
        best_views(vertices, faces, np.full(len(vertices), np.nan))
    with pytest.raises(InvalidInputError, match="zero on every face"):
        best_views(vertices, faces, np.zeros(len(vertices)))
    with pytest.raises(InvalidInputError, match="separation"):
        best_views(vertices, faces, values, separation=180.0)
    with pytest.raises(InvalidInputError, match="resolution"):
        best_views(vertices, faces, values, resolution=8)
