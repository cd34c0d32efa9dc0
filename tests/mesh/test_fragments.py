"""Messy scans: a stray far triangle, outlier points, several parts, duplicated vertices,
non-manifold edges, huge, tiny and offset coordinates. The map on the real shape holds."""

from __future__ import annotations

import numpy as np
import pytest

from shapemetric.data import BUNNY
from shapemetric.measures.maps import lcc
from shapemetric.mesh import load_shape, validate_shape
from shapemetric.mesh.fragments import main_surface
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.saliency.methods import saliency_map
from shapemetric.saliency.sparse_metric import SaliencyParameters

FAST = SaliencyParameters(n_samples=800, grid=64)


@pytest.fixture(scope="module")
def bunny():
    return load_shape(BUNNY)


@pytest.fixture(scope="module")
def clean(bunny):
    return saliency_map(bunny, "ours", FAST)


def _with_stray(shape, where=(1e6, 0.0, 0.0), size=0.01):
    n = len(shape.vertices)
    corner = np.asarray(where)
    triangle = corner + np.array([[0, 0, 0], [size, 0, 0], [0, size, 0]])
    faces = np.vstack([shape.faces, [[n, n + 1, n + 2]]])
    return validate_shape(np.vstack([shape.vertices, triangle]), faces)


def test_a_clean_shape_has_no_stray_part_and_keeps_its_frame(bunny):
    main = main_surface(bunny)
    assert main.clean and main.shape is bunny and main.warnings() == []


def test_a_stray_far_triangle_does_not_change_the_map(bunny, clean):
    messy = _with_stray(bunny)
    result = saliency_map(messy, "ours", FAST)
    n = len(bunny.vertices)
    assert lcc(clean.values, result.values[:n]) >= 0.9
    assert result.values.shape == (n + 3,)
    assert result.details["stray_fragments"] == 1
    assert 0 < result.details["stray_area_share"] < 1e-3
    assert any("stray fragment" in w for w in result.details["warnings"])
    frame, messy_frame = normalising_frame(bunny), normalising_frame(messy)
    assert messy_frame.scale == pytest.approx(frame.scale)


def test_a_stray_triangle_leaves_a_baseline_unchanged_too(bunny):
    messy = _with_stray(bunny, where=(0.0, -5e5, 0.0))
    n = len(bunny.vertices)
    assert lcc(saliency_map(bunny, "mc").values, saliency_map(messy, "mc").values[:n]) >= 0.9


def test_near_parts_are_kept_and_named(bunny):
    shift = np.array([0.3, 0.0, 0.0])  # a second bunny beside the first: no stray part
    n = len(bunny.vertices)
    two = validate_shape(
        np.vstack([bunny.vertices, bunny.vertices + shift]),
        np.vstack([bunny.faces, bunny.faces + n]),
    )
    main = main_surface(two)
    assert main.clean and main.parts >= 2
    result = saliency_map(two, "ours", FAST)
    assert any("disconnected parts kept" in w for w in result.details["warnings"])
    assert np.all(np.isfinite(result.values)) and result.values.max() == pytest.approx(1.0)


def test_outlier_points_of_a_cloud_are_left_out(bunny):
    points = bunny.vertices[~bunny.unreferenced]
    cloud = validate_shape(points)
    messy = validate_shape(np.vstack([points, [[3e5, 0, 0], [0, 4e5, 0]]]))
    base = saliency_map(cloud, "ours", FAST)
    result = saliency_map(messy, "ours", FAST)
    assert result.details["stray_fragments"] == 2
    assert lcc(base.values, result.values[: len(points)]) >= 0.9


def test_duplicated_vertices_and_a_non_manifold_fin_keep_the_map(bunny, clean):
    v, f = bunny.vertices, bunny.faces
    soup = validate_shape(v[f.ravel()], np.arange(3 * len(f)).reshape(-1, 3))  # every face alone
    values = saliency_map(soup, "ours", FAST).values
    on_vertices = np.zeros(len(v))
    on_vertices[f.ravel()] = values  # each copy of a vertex gets one value
    used = ~bunny.unreferenced
    assert lcc(clean.values[used], on_vertices[used]) >= 0.9
    a, b = f[0, 0], f[0, 1]  # a third face on an edge: a non-manifold fin
    tip = len(v)
    fin = validate_shape(np.vstack([v, v[[a, b]].mean(axis=0) + [0, 0, 0.01]]),
                         np.vstack([f, [[a, b, tip]]]))  # fmt: skip
    assert lcc(clean.values, saliency_map(fin, "ours", FAST).values[:tip]) >= 0.9


@pytest.mark.parametrize("scale, offset", [(1e6, 0.0), (1e-6, 0.0), (1.0, 1e7)])
def test_huge_tiny_and_offset_coordinates_give_the_same_map(bunny, clean, scale, offset):
    moved = validate_shape(bunny.vertices * scale + offset, bunny.faces)
    assert lcc(clean.values, saliency_map(moved, "ours", FAST).values) >= 0.99


def test_a_flat_map_is_a_warning_and_an_empty_one_an_error(bunny):
    from shapemetric.errors import InvalidInputError
    from shapemetric.saliency.methods import map_warnings

    flat = np.full(len(bunny.vertices), 0.02)
    assert any("near-constant" in w for w in map_warnings(bunny, flat))
    with pytest.raises(InvalidInputError, match="zero everywhere"):
        map_warnings(bunny, np.zeros(len(bunny.vertices)))
