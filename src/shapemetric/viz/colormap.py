"""Per-vertex colours from a scalar map through a perceptual colour map."""

from __future__ import annotations

import numpy as np

#: perceptually uniform, readable in grey and by most colour-blind viewers; its low end is
#: blue rather than black, so shading stays visible on non-salient regions
DEFAULT_COLORMAP = "plasma"
#: how values become positions on the colour map: ``linear`` stretches [min, max] to the
#: full map; ``rank`` places each value at its rank, so a heavy-tailed map whose few peaks
#: would leave the rest one colour shows its whole order (equal values share a colour)
COLOUR_SCALES = ("linear", "rank")


def colour_positions(values: np.ndarray, scale: str = "linear") -> np.ndarray:
    """(V,) values -> (V,) float64 in [0, 1], by ``scale`` (one of ``COLOUR_SCALES``)."""
    from scipy.stats import rankdata

    if scale not in COLOUR_SCALES:
        raise ValueError(f"colour scale {scale!r}: choose from {', '.join(COLOUR_SCALES)}")
    v = np.asarray(values, dtype=np.float64)
    if scale == "rank":
        v = rankdata(v) if v.size else v  # ties take their mean rank
    span = v.max() - v.min() if v.size else 0.0
    return (v - v.min()) / span if span > 0 else np.zeros_like(v)


def saliency_colors(
    values: np.ndarray, colormap: str = DEFAULT_COLORMAP, scale: str = "linear"
) -> np.ndarray:
    """(V,) values -> (V, 4) uint8 RGBA, placed on the colour map by ``colour_positions``."""
    from matplotlib import colormaps

    return np.round(colormaps[colormap](colour_positions(values, scale)) * 255).astype(np.uint8)
