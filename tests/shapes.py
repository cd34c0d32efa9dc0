"""Test shapes built in code, so the tests need no data files."""

from __future__ import annotations

import numpy as np
import trimesh

#: directions of the bumps of ``bumpy_sphere``
BUMP_DIRECTIONS = np.array(
    [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [-0.6, 0.8, 0.0], [0.0, -0.7, -0.7]]
) / np.array([[1.0], [1.0], [1.0], [np.sqrt(0.98)]])


def make_bumpy_sphere(subdivisions: int = 4):
    """Unit icosphere with four smooth protrusions.

    Returns vertices (V, 3), faces (F, 3) and the bump height (V,) of each vertex.
    """
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    v = np.asarray(sphere.vertices)
    height = np.zeros(len(v))
    for d in BUMP_DIRECTIONS:
        angle = np.arccos(np.clip(v @ d, -1.0, 1.0))
        height += 0.35 * np.exp(-(angle**2) / (2 * 0.12**2))
    return v * (1.0 + height)[:, None], np.asarray(sphere.faces), height


def random_rotation(seed: int) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=seed).as_matrix()


#: bump directions of ``make_mirror_symmetric_sphere``: closed under x -> -x
MIRROR_BUMP_DIRECTIONS = np.array(
    [[0.0, 0.0, 1.0], [0.6, -0.8, 0.0], [-0.6, -0.8, 0.0], [0.0, 0.6, -0.8]]
)


def make_mirror_symmetric_sphere(subdivisions: int = 3):
    """Icosphere with bumps placed symmetrically about the plane x = 0, and no other symmetry.

    Returns vertices (V, 3), faces (F, 3) and ``mirror`` (V,): vertex ``mirror[i]`` is the
    reflection of vertex i through x = 0 (the icosphere's vertex set is closed under it).
    """
    from scipy.spatial import cKDTree

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    v = np.asarray(sphere.vertices)
    height = np.zeros(len(v))
    for d, size in zip(MIRROR_BUMP_DIRECTIONS, (0.35, 0.3, 0.3, 0.2), strict=True):
        angle = np.arccos(np.clip(v @ d, -1.0, 1.0))
        height += size * np.exp(-(angle**2) / (2 * 0.2**2))
    vertices = v * (1.0 + height)[:, None]
    gap, mirror = cKDTree(vertices).query(vertices * [-1.0, 1.0, 1.0])
    assert gap.max() < 1e-9
    return vertices, np.asarray(sphere.faces), mirror.astype(np.int64)
