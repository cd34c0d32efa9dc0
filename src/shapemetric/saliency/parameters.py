"""The saliency methods by name and the chapter-3 method's settings: what a command line needs
to describe and check its options, without importing the methods themselves (numba, the
distance field, the descriptors)."""

from __future__ import annotations

from dataclasses import dataclass

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.scales import THESIS_SCALES

#: name -> what it is, with its reference
METHODS = {
    "ours": "sparse metric-based saliency (Hu 2020, ch. 3)",
    "mc": "Gaussian-smoothed mean curvature (Meyer et al. 2002)",
    "ms": "multi-scale centre-surround mesh saliency (Lee et al. 2005)",
    "si": "spectral irregularity (Song et al. 2014)",
    "learned": "learned unified metric (Hu 2020, ch. 4); the bundled model unless another is given",
}


#: distance-field voxels along the longest side of the box (thesis §3.2.3), the most a
#: mesh is given
GRID = 256
#: the most voxels a mesh's median edge spans in the field: a mesh fine enough keeps
#: ``GRID``; a coarser one gets a coarser grid, on which its median edge spans this many
#: (the 1,839-vertex bunny at 192 voxels agrees with the 38k-vertex bunny's map as well as
#: at 256, in 0.6 of the time; docs/decisions/field-grid.md)
EDGE_VOXELS = 6.0
#: the fewest voxels along the longest side the chosen grid may have
LEAST_GRID = 64

#: least geodesic spacing of feature points, normalised units
SEPARATION = 0.15

#: best views (``saliency.viewpoint``): least angle between two views (degrees), directions
#: scored on the sphere, and depth-buffer pixels a side
VIEW_SEPARATION = 45.0
VIEW_CANDIDATES = 256
VIEW_RESOLUTION = 256

#: simplification (``saliency.simplify``): Lee et al.'s lambda, the factor of saliency at or
#: above the ALPHA_PERCENTILE-th percentile, and the fewest faces a mesh may be asked for
AMPLIFICATION = 100.0
ALPHA_PERCENTILE = 30.0
MIN_FACES = 4


def check_method(name: str) -> str:
    """Return ``name`` if it is a known method, else raise InvalidInputError."""
    if name not in METHODS:
        raise InvalidInputError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return name


@dataclass(frozen=True)
class SaliencyParameters:
    """Settings of the method; the defaults are the thesis'.

    Attributes
    ----------
    n_samples : int
        N, area-weighted surface samples (thesis: 5000).
    seed : int
        Seed of the sampling; the same seed gives the same output.
    sparsity : float
        mu in (0, 1]: at most mu N samples are non-zero (thesis: 0.2).
    scales : tuple of float
        Region radii tau, normalised units (radius 1).
    shells, bands : int
        Concentric shells per region and SH bands per shell (thesis: 8 and 8).
    sigma : float
        Width of the Gaussian that carries sample saliency to vertices, normalised units.
    grid : int or None
        Distance-field voxels along the longest side. None (default) chooses it from the
        mesh (``field_grid``): the thesis' 256, or fewer on a coarse mesh, so that its median
        edge spans no more than ``EDGE_VOXELS`` voxels.
    sphere_density : float
        Sphere points per voxel^2 of shell area for the SH projections (see
        ``shell_descriptors``); 0 uses 86 points on every shell.
    continuation : float or None
        Shrink factor of the support size in the truncated power method (see
        ``truncated_power_method``); None (default) truncates at once, as the thesis
        does, which stays near the principal eigenvector and so near rarity: continuation
        reaches a higher objective but a less salient-like map
        (docs/decisions/truncated-power-method.md).
    """

    n_samples: int = 5000
    seed: int = 0
    sparsity: float = 0.2
    scales: tuple[float, ...] = THESIS_SCALES
    shells: int = 8
    bands: int = 8
    sigma: float = 0.02
    grid: int | None = None
    sphere_density: float = 0.25
    continuation: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "scales", tuple(float(s) for s in self.scales))
        checks = [
            (self.n_samples >= 4, f"n_samples should be >= 4, is {self.n_samples}"),
            (self.seed >= 0, f"seed should be >= 0, is {self.seed}"),
            (0.0 < self.sparsity <= 1.0, f"sparsity should be in (0, 1], is {self.sparsity}"),
            (len(self.scales) >= 1, "scales should hold at least one value"),
            (
                all(0.0 < s <= 1.0 for s in self.scales),
                f"scales should be in (0, 1], are {self.scales}",
            ),
            (self.shells >= 1, f"shells should be >= 1, is {self.shells}"),
            (1 <= self.bands <= 16, f"bands should be in [1, 16], is {self.bands}"),
            (
                0.0 < self.sigma < float("inf"),
                f"sigma should be finite and > 0, is {self.sigma}",
            ),
            (
                self.grid is None or 32 <= self.grid <= 1024,
                f"grid should be in [32, 1024], is {self.grid}",
            ),
            (
                0.0 <= self.sphere_density <= 16.0,
                f"sphere_density should be in [0, 16], is {self.sphere_density}",
            ),
            (
                self.continuation is None or 0.0 < self.continuation < 1.0,
                f"continuation should be in (0, 1) or None, is {self.continuation}",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise InvalidInputError(message)
