"""Per-vertex colours from a scalar map through a perceptual colour map."""

from __future__ import annotations

import numpy as np

#: perceptually uniform, readable in grey and by most colour-blind viewers; its low end is
#: blue rather than black, so shading stays visible on non-salient regions
DEFAULT_COLORMAP = "plasma"
#: how values become positions on the colour map: ``robust`` (the default) stretches the
#: ``ROBUST_PERCENTILES`` range to the full map and clips beyond it, so that a few peaks do
#: not leave the rest of a map dark; ``linear`` stretches [min, max]; ``rank`` places each
#: value at its rank (equal values share a colour)
COLOUR_SCALES = ("robust", "linear", "rank")
DEFAULT_SCALE = COLOUR_SCALES[0]
#: the percentiles the robust scale spans
ROBUST_PERCENTILES = (2.0, 98.0)


def scale_range(values: np.ndarray, scale: str = DEFAULT_SCALE) -> tuple[float, float]:
    """The values at the two ends of the colour map under ``scale`` (for a colour bar); for
    ``rank``, the lowest and highest value."""
    v = np.asarray(values, dtype=np.float64)
    if not v.size:
        return 0.0, 0.0
    if scale == "robust":
        low, high = np.percentile(v, ROBUST_PERCENTILES)
        if high > low:
            return float(low), float(high)
    return float(v.min()), float(v.max())


def colour_positions(values: np.ndarray, scale: str = DEFAULT_SCALE) -> np.ndarray:
    """(V,) values -> (V,) float64 in [0, 1], by ``scale`` (one of ``COLOUR_SCALES``)."""
    if scale not in COLOUR_SCALES:
        raise ValueError(f"colour scale {scale!r}: choose from {', '.join(COLOUR_SCALES)}")
    v = np.asarray(values, dtype=np.float64)
    if scale == "rank":
        from scipy.stats import rankdata  # about 0.4 s to import: only for this scale

        v = rankdata(v) if v.size else v  # ties take their mean rank
    low, high = (
        scale_range(v, scale)
        if scale == "robust"
        else ((v.min(), v.max()) if v.size else (0.0, 0.0))
    )
    span = high - low
    return np.clip((v - low) / span, 0.0, 1.0) if span > 0 else np.zeros_like(v)


def saliency_colors(
    values: np.ndarray, colormap: str = DEFAULT_COLORMAP, scale: str = DEFAULT_SCALE
) -> np.ndarray:
    """(V,) values -> (V, 4) uint8 RGBA, placed on the colour map by ``colour_positions``."""
    from matplotlib import colormaps

    return np.round(colormaps[colormap](colour_positions(values, scale)) * 255).astype(np.uint8)
