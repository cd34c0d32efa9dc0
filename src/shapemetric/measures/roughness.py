"""How rough a map is on a surface: its Dirichlet energy over its variance.

For a map f on a surface, ``int |grad f|^2 / int (f - mean f)^2``: the squared spatial
frequency of the map's variation, in 1 / length^2, whatever the map's own scale. On the unit
sphere a spherical harmonic of degree l reads l (l + 1); a map that varies only at the scale
of a region reads little, salt-and-pepper noise between neighbouring points a lot. It is
computed with the Laplacian and the masses of ``robust_laplacian`` (Sharp and Crane 2020),
of the mesh when faces are given, else of the points as a cloud.
"""

from __future__ import annotations

import numpy as np


def map_roughness(points, values, faces=None) -> float:
    """``f' L f / f' M f`` for ``f`` = the map less its area-weighted mean.

    Parameters
    ----------
    points : (n, 3) array_like of float
        The surface's vertices or points; the result is in the inverse square of their units
        (give normalised units, radius 1, to compare shapes).
    values : (n,) array_like of float
        The map, one value per point.
    faces : (F, 3) array_like of int, optional
        Triangles; without them the points are taken as a cloud.

    Returns
    -------
    float >= 0; 0 for a map constant to within 1e-9 of its largest value.
    """
    import robust_laplacian

    points = np.asarray(points, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (len(points),):
        raise ValueError(f"values should be ({len(points)},), are {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError("values should be finite")
    if faces is None:
        stiffness, mass = robust_laplacian.point_cloud_laplacian(points)
    else:
        stiffness, mass = robust_laplacian.mesh_laplacian(points, np.asarray(faces))
    areas = mass.diagonal()
    centred = values - (areas @ values) / areas.sum()
    variance = float(centred @ (areas * centred))
    scale = float(np.abs(values).max()) if values.size else 0.0
    if variance <= (1e-9 * scale) ** 2 * areas.sum():  # constant to rounding
        return 0.0
    return float(centred @ (stiffness @ centred)) / variance
