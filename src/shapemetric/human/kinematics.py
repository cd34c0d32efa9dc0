"""Forward kinematics of a joint tree: local joint rotations to global joint positions.

Column-vector convention, as in BVH: a point ``p`` given in joint ``j``'s frame is at
``G_j @ p + t_j`` in the world, where ``G_j = G_parent @ R_j`` (``R_j`` the local rotation)
and ``t_j = t_parent + G_parent @ offset_j``. The root: ``G_0 = R_0`` and
``t_0 = offset_0 + root_translation``.
Lengths are in the offsets' unit. Pure numpy, vectorised over any leading (frame) axes.
"""

from __future__ import annotations

import numpy as np

from shapemetric.errors import InvalidInputError


def check_parents(parents) -> np.ndarray:
    """Validate a parent array (J,): joint 0 is the one root (-1), every other parent precedes it.

    Returns the parents as an int array.
    """
    parents = np.asarray(parents)
    if parents.ndim != 1 or len(parents) == 0:
        raise InvalidInputError(
            f"parents should be a non-empty 1-D array, has shape {parents.shape}"
        )
    if not np.issubdtype(parents.dtype, np.integer):
        raise InvalidInputError(f"parents should be integers, are {parents.dtype}")
    if parents[0] != -1:
        raise InvalidInputError(f"joint 0 should be the root (parent -1), has parent {parents[0]}")
    index = np.arange(len(parents))
    bad = np.flatnonzero((parents[1:] < 0) | (parents[1:] >= index[1:])) + 1
    if len(bad):
        j = int(bad[0])
        raise InvalidInputError(
            f"joint {j} has parent {int(parents[j])}: parents must precede their children "
            "and only joint 0 may be a root"
        )
    return parents.astype(np.int64)


def global_transforms(offsets, parents, rotations, root_translation=None):
    """Global joint rotations and positions.

    offsets (J,3) or (...,J,3) joint positions in the parent's frame (the root's: in the world);
    parents (J,); rotations (...,J,3,3) local rotations; root_translation (...,3) or None.
    Returns ``(G, t)``: global rotations (...,J,3,3) and positions (...,J,3), float64.
    """
    parents = check_parents(parents)
    rotations = np.asarray(rotations, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    n_joints = len(parents)
    if rotations.shape[-3:] != (n_joints, 3, 3):
        raise InvalidInputError(
            f"rotations should have shape (..., {n_joints}, 3, 3), have {rotations.shape}"
        )
    if offsets.shape[-2:] != (n_joints, 3):
        raise InvalidInputError(
            f"offsets should have shape (..., {n_joints}, 3), have {offsets.shape}"
        )
    lead = np.broadcast_shapes(rotations.shape[:-3], offsets.shape[:-2])
    if root_translation is not None:
        root_translation = np.asarray(root_translation, dtype=np.float64)
        if root_translation.shape[-1:] != (3,):
            raise InvalidInputError(
                f"root_translation should have shape (..., 3), has {root_translation.shape}"
            )
        lead = np.broadcast_shapes(lead, root_translation.shape[:-1])
    rotations = np.broadcast_to(rotations, lead + (n_joints, 3, 3))
    offsets = np.broadcast_to(offsets, lead + (n_joints, 3))
    g = np.empty(lead + (n_joints, 3, 3))
    t = np.empty(lead + (n_joints, 3))
    g[..., 0, :, :] = rotations[..., 0, :, :]
    t[..., 0, :] = offsets[..., 0, :]
    if root_translation is not None:
        t[..., 0, :] += root_translation
    for j in range(1, n_joints):
        p = parents[j]
        g[..., j, :, :] = g[..., p, :, :] @ rotations[..., j, :, :]
        t[..., j, :] = t[..., p, :] + np.einsum(
            "...ik,...k->...i", g[..., p, :, :], offsets[..., j, :]
        )
    return g, t


def forward_kinematics(offsets, parents, rotations, root_translation=None) -> np.ndarray:
    """Global joint positions (...,J,3) from offsets (J,3), parents (J,), rotations (...,J,3,3).

    ``root_translation`` (...,3) is added to the root's offset; None means zero.
    """
    return global_transforms(offsets, parents, rotations, root_translation)[1]


def end_site_positions(global_rotations, positions, end_sites) -> np.ndarray:
    """Positions (...,E,3) of end sites: ``end_sites`` is a length-J list of (3,) offsets or None.

    ``global_rotations`` (...,J,3,3) and ``positions`` (...,J,3) come from `global_transforms`;
    the E end sites are in joint order (the joints whose entry is not None).
    """
    joints = [j for j, site in enumerate(end_sites) if site is not None]
    if not joints:
        return np.zeros(positions.shape[:-2] + (0, 3))
    sites = np.array([end_sites[j] for j in joints], dtype=np.float64)
    g = global_rotations[..., joints, :, :]
    return positions[..., joints, :] + np.einsum("...eik,ek->...ei", g, sites)
