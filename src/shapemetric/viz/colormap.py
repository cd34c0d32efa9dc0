"""Per-vertex colours from a scalar map through a perceptual colour map.

The colour maps are matplotlib's. Importing matplotlib costs about 0.3 s, most of a small
mesh's whole command, so each map's 256 colours are kept in the user's cache folder
(``$XDG_CACHE_HOME/shapemetric``, else ``~/.cache/shapemetric``) the first time they are
used, under matplotlib's version, and read from there later: the colours are the same.
"""

from __future__ import annotations

import os
from pathlib import Path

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
    return np.round(colours_at(colour_positions(values, scale), colormap) * 255).astype(np.uint8)


#: colours a colour map is sampled at (matplotlib's own table size)
TABLE_SIZE = 256


def colours_at(positions: np.ndarray, colormap: str = DEFAULT_COLORMAP) -> np.ndarray:
    """(...,) positions in [0, 1] -> (..., 4) float RGBA, exactly as matplotlib's colour map
    looks them up (the table entry at ``floor(position * 256)``, ends clipped; NaN is
    transparent black)."""
    table = colour_table(colormap)
    x = np.asarray(positions, dtype=np.float64) * TABLE_SIZE
    bad = np.isnan(x)
    index = np.clip(np.where(bad, 0, x), 0, TABLE_SIZE - 1).astype(np.int64)
    out = table[index]
    out[bad] = 0.0
    return out


_TABLES: dict[str, np.ndarray] = {}


def colour_table(colormap: str = DEFAULT_COLORMAP) -> np.ndarray:
    """(256, 4) float RGBA: matplotlib's table of ``colormap``, from the cache folder when it
    is there (module notes). An unknown name raises ValueError."""
    if colormap in _TABLES:
        return _TABLES[colormap]
    from importlib.metadata import version

    path = _cache_folder() / f"{colormap}-{version('matplotlib')}.npy"
    table = None
    try:
        table = np.load(path, allow_pickle=False)
        if table.shape != (TABLE_SIZE, 4) or table.dtype != np.float64:
            table = None
    except (OSError, ValueError, EOFError):  # missing, unreadable or cut short
        table = None
    if table is None:
        from matplotlib import colormaps

        if colormap not in colormaps:
            raise ValueError(f"unknown colour map {colormap!r}")
        table = colormaps[colormap].resampled(TABLE_SIZE)(np.arange(TABLE_SIZE))
        table = np.asarray(table, dtype=np.float64)
        _store(path, table)
    _TABLES[colormap] = table
    return table


def _cache_folder() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "shapemetric" / "colormaps"


def _store(path: Path, table: np.ndarray) -> None:
    """Keep ``table`` at ``path`` if the cache folder can be written; otherwise nothing."""
    from shapemetric.files import atomic_path

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as temporary:
            with open(temporary, "wb") as f:
                np.save(f, table)
    except OSError:
        pass  # a read-only home: the colours are computed again next time
