"""Moving Least Squares image deformation (Schaefer, McPhail and Warren 2006), thesis §5.2.5.

Deformation. For a point v, MLS fits the similarity (or rigid) map that best carries control
points p_i to q_i with weights ``w_i = 1 / |p_i - v|^(2 alpha)``. Writing points as complex
numbers, the weighted centroids ``p*``, ``q*`` and ``p^_i = p_i - p*``, ``q^_i = q_i - q*``,

    a(v) = sum_i w_i conj(p^_i) q^_i / sum_i w_i |p^_i|^2,     f(v) = a (v - p*) + q*,

which is the paper's similarity deformation (eq. 7 there); the rigid one (their eq. 8) is the
same with ``a / |a|``, a pure rotation.

Backward mapping. An output pixel v must be filled from the input at f(v) with f the MLS map
carrying the *target* points onto the *source* points (the roles swapped), so the output has
no holes. f is evaluated on a coarse grid (one node every ``grid`` pixels or a little less);
its displacement ``f(v) - v`` is upsampled to every pixel with `cv2.resize` (bilinear) and the
image is resampled (`remap`, border replicated) and every pixel the map does not move is
copied from the input unchanged, bit for bit. The thesis fits a
perspective map per grid quad instead; bilinear upsampling is within about a pixel of the
per-pixel MLS (tested on a 4 px grid; the error grows with the grid spacing).

Grid nodes sit where `cv2.resize` puts its source samples (half-pixel convention):
node j along a side of L pixels with n nodes is at ``x_j = (j + 0.5) L / n - 0.5``, so the
upsampling interpolates exactly between nodes and replicates the outermost nodes to the edge.

Border pinning. The image border is held in place in two ways: (1) fixed control points
(source = target) on the outermost ring of grid nodes, `MAX_ANCHORS_PER_SIDE` per side (the
corners and midpoints), so that the deformation fades out towards the border; (2) the
displacement of every node of that ring is then set to exactly zero. As the upsampling
replicates the outermost nodes' displacement, every pixel between the ring and the image edge
(a strip about ``grid / 2`` pixels wide) stays exactly where it is.

Support. MLS weights fall off only as ``1 / d^2``, so a face's deformation reaches far into the
background (a slight scale change of the face moves pixels hundreds of pixels away). Given
support boxes, the upsampled per-pixel displacement is multiplied by `support_falloff`, 1 well
inside the ellipse inscribed in a box and exactly 0 outside all of them; only the boxes'
window is resampled. `shapemetric.face.render` passes each face's extent enlarged 1.5 times
and also puts fixed control points on that enlarged box, so that the fade has little left to
cancel.

Resampling. A sub-pixel shift by an interpolating kernel is a low-pass filter, strongest at
half a pixel: bilinear halves a face's fine detail, and OpenCV's Lanczos (8 x 8 taps) still
passes only 0.79 of a cosine at 0.4 cycles a pixel and 0.45 at 0.45 (a half-pixel shift kept
0.72-0.79 of the Laplacian variance of Helen face crops, where an ideal shift keeps 1.0).
Results are therefore resampled in two stages: the input is first enlarged twice exactly
(`upsample2`: every pixel kept, the half-pixel samples between them from a Lanczos-windowed
sinc of `HALF_PIXEL_LOBES` lobes a side, separable), and OpenCV's Lanczos then interpolates
the enlarged image, whose content now fills only the lower half of its band, where Lanczos
is flat. Over 0.45 cycles a pixel and every sub-pixel phase the two stages pass within 3 %
of 1 (see docs/decisions/face-resampling.md). Previews keep OpenCV's cubic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import PIP_LINE, validate_pixels

KINDS = ("similarity", "rigid")
"""MLS variants: similarity (rotation and uniform scale) or rigid (rotation only)."""

MAX_ANCHORS_PER_SIDE = 3
"""Fixed control points along each side of the image border (corners and midpoints): few, so
that they barely pull on a deformation far from the border (MLS weights fall as 1 / d^2)."""

FALLOFF = 0.2
"""Outer fraction of a support box over which the displacement fades to zero."""

_MAX_REMAP_SIDE = 32767
"""`cv2.remap` needs both image sides below this (pixels)."""

_CHUNK = 1 << 16
"""Grid nodes x control points evaluated at once: each temporary is then 512 KiB, which stays
in cache; at 2^20 (8 MiB temporaries) a preview's grid (about 1200 nodes x 210 points) took
4-8 times as long on a busy 2-core machine (about 12 ms against 1.5 ms)."""

_EPS = 1e-10
"""Floor of squared distances (pixels^2): a node on a control point maps onto its partner."""


def _cv2():
    try:
        import cv2
    except ImportError:
        raise ImportError(f"image warping needs OpenCV: {PIP_LINE}") from None
    return cv2


def _validate_points(name: str, points: object) -> np.ndarray:
    p = np.array(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InvalidInputError(f"{name} should have shape (n, 2), shape is {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InvalidInputError(f"{name} contains NaN or inf")
    return p


def mls_map(
    points: np.ndarray,
    from_points: np.ndarray,
    to_points: np.ndarray,
    kind: str = "rigid",
    alpha: float = 1.0,
) -> np.ndarray:
    """Evaluate the MLS deformation carrying ``from_points`` onto ``to_points`` at points.

    Vectorised over ``points`` (no Python loop over them).

    Parameters
    ----------
    points : (k, 2) float
        Where to evaluate, (x, y) pixels.
    from_points, to_points : (n, 2) float
        Control points p_i and where they go, q_i (pixels); n >= 2, not all p_i equal.
    kind : {"similarity", "rigid"}
    alpha : float
        Weight exponent, ``w_i = |p_i - v|^(-2 alpha)`` (1 in the paper).

    Returns
    -------
    (k, 2) float64, f(points) in pixels.
    """
    # Sums over control points expand into weighted means, one matrix product per chunk:
    # with normalised weights, sum w conj(p^) q^ = <conj(p) q> - conj(p*) q* and
    # sum w |p^|^2 = <|p|^2> - |p*|^2 (<.>: the weighted mean). Coordinates are taken about
    # the control points' centroid to keep the differences well conditioned.
    origin = from_points.mean(axis=0)
    p = (from_points[:, 0] - origin[0]) + 1j * (from_points[:, 1] - origin[1])
    q = (to_points[:, 0] - origin[0]) + 1j * (to_points[:, 1] - origin[1])
    px, py = p.real, p.imag
    pq = np.conj(p) * q
    # real columns, so that the product is one real BLAS call
    columns = np.column_stack([px, py, q.real, q.imag, pq.real, pq.imag, px * px + py * py])
    vx_all = points[:, 0] - origin[0]
    vy_all = points[:, 1] - origin[1]
    out = np.empty(vx_all.shape, dtype=np.complex128)
    step = max(1, _CHUNK // max(p.size, 1))
    for start in range(0, vx_all.size, step):
        vx = vx_all[start : start + step, None]
        vy = vy_all[start : start + step, None]
        d2 = (px - vx) ** 2
        d2 += (py - vy) ** 2
        np.maximum(d2, _EPS, out=d2)
        w = np.reciprocal(d2, out=d2) if alpha == 1.0 else d2 ** (-alpha)
        w /= w.sum(axis=1, keepdims=True)  # normalised: avoids overflow near control points
        m = w @ columns
        p_star = m[:, 0] + 1j * m[:, 1]
        q_star = m[:, 2] + 1j * m[:, 3]
        num = (m[:, 4] + 1j * m[:, 5]) - np.conj(p_star) * q_star
        if kind == "rigid":
            a = num / np.maximum(np.abs(num), 1e-300)
        else:
            den = m[:, 6] - (p_star * np.conj(p_star)).real
            a = num / np.maximum(den, 1e-300)
        v = vx[:, 0] + 1j * vy[:, 0]
        out[start : start + step] = a * (v - p_star) + q_star
    out += origin[0] + 1j * origin[1]
    return np.column_stack([out.real, out.imag])


def _axis_nodes(length: int, grid: int) -> np.ndarray:
    n = max(2, -(-length // grid))
    return (np.arange(n) + 0.5) * (length / n) - 0.5


def _ring_anchors(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    def pick(a: np.ndarray) -> np.ndarray:
        if a.size <= MAX_ANCHORS_PER_SIDE:
            return a
        return a[np.unique(np.linspace(0, a.size - 1, MAX_ANCHORS_PER_SIDE).round().astype(int))]

    sx, sy = pick(xs), pick(ys)
    top = np.column_stack([sx, np.full(sx.size, ys[0])])
    bottom = np.column_stack([sx, np.full(sx.size, ys[-1])])
    left = np.column_stack([np.full(sy.size, xs[0]), sy])
    right = np.column_stack([np.full(sy.size, xs[-1]), sy])
    return np.unique(np.vstack([top, bottom, left, right]), axis=0)


def _validate(pixels, source_points, target_points, kind, grid):
    image = validate_pixels(pixels)
    if max(image.shape[:2]) >= _MAX_REMAP_SIDE:
        raise InvalidInputError(
            f"image sides must be below {_MAX_REMAP_SIDE} pixels to warp, got "
            f"{image.shape[1]} x {image.shape[0]}"
        )
    src = _validate_points("source_points", source_points)
    dst = _validate_points("target_points", target_points)
    if src.shape != dst.shape:
        raise InvalidInputError(
            f"source_points and target_points differ in shape: {src.shape} and {dst.shape}"
        )
    if kind not in KINDS:
        raise InvalidInputError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or grid < 1:
        raise InvalidInputError(f"grid must be a positive integer (pixels), got {grid!r}")
    return image, src, dst


def backward_map(
    shape: tuple[int, int],
    source_points: np.ndarray,
    target_points: np.ndarray,
    kind: str = "rigid",
    grid: int = 16,
) -> np.ndarray:
    """Where each output pixel samples the input, on the coarse grid, border ring pinned.

    Parameters
    ----------
    shape : (H, W)
        Image size in pixels.
    source_points, target_points : (n, 2) float
        Control points in the input and where they should be in the output (pixels).
    kind : {"similarity", "rigid"}
    grid : int
        Largest node spacing, pixels.

    Returns
    -------
    (Gy, Gx, 2) float64
        Input (x, y) pixels to sample for the output's grid node (j, i), node positions as
        in the module docstring.
    """
    h, w = int(shape[0]), int(shape[1])
    xs, ys = _axis_nodes(w, grid), _axis_nodes(h, grid)
    gx, gy = np.meshgrid(xs, ys)
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    anchors = _ring_anchors(xs, ys)
    target = np.vstack([np.asarray(target_points, dtype=np.float64), anchors])
    source = np.vstack([np.asarray(source_points, dtype=np.float64), anchors])
    mapped = mls_map(nodes, target, source, kind).reshape(ys.size, xs.size, 2)
    ring = np.zeros((ys.size, xs.size), dtype=bool)
    ring[[0, -1], :] = True
    ring[:, [0, -1]] = True
    mapped[ring] = np.stack([gx, gy], axis=-1)[ring]
    return mapped


HALF_PIXEL_LOBES = 12
"""Lobes a side of the Lanczos-windowed sinc that computes the half-pixel samples of
`upsample2` (24 taps): the fewest for which the two stages of the sharp resampling pass every
frequency up to 0.45 cycles a pixel within 3 % at every sub-pixel phase (8 lobes: 21 %, 10:
10 %, 12: 2.8 %; more lobes leave the 2 % of the second stage's Lanczos)."""

_TILE = 512
"""Output pixels a side of the tiles the sharp resampling works in (bounds its memory: each
tile's source region is enlarged twice in float32)."""

_MAX_TILE_SOURCE = 4096
"""Largest side (input pixels) of a tile's source region that is enlarged; a tile whose map
reaches further (a very strong squeeze) is resampled by OpenCV's Lanczos alone."""


def _half_pixel_kernel(lobes: int = HALF_PIXEL_LOBES) -> np.ndarray:
    """Weights of ``x[i - lobes + 1] .. x[i + lobes]`` for the sample at ``i + 0.5``
    (Lanczos-windowed sinc, summing to 1), (2 lobes,) float32."""
    t = np.arange(-lobes + 1, lobes + 1) - 0.5
    w = np.sinc(t) * np.sinc(t / lobes)
    return (w / w.sum()).astype(np.float32)


def upsample2(pixels: np.ndarray, lobes: int = HALF_PIXEL_LOBES) -> np.ndarray:
    """The image enlarged twice exactly: sample (2i, 2j) is pixel (i, j) unchanged, the others
    lie half a pixel between them (a windowed sinc, border replicated, separable).

    Parameters
    ----------
    pixels : (H, W) or (H, W, C) array
    lobes : int
        Of the half-pixel kernel (`HALF_PIXEL_LOBES`).

    Returns
    -------
    (2H - 1, 2W - 1) or (2H - 1, 2W - 1, C) float32; sample (u, v) is at input pixel
    (u / 2, v / 2). It ends on the image's last row and column, so that a border replicated
    beyond it is the image's own (as `cv2.remap` replicates it).
    """
    cv2 = _cv2()
    kernel = _half_pixel_kernel(lobes)
    out = np.ascontiguousarray(pixels, dtype=np.float32)
    for axis in (1, 0):  # columns, then rows
        k, anchor = (kernel[None, :], (lobes - 1, 0)) if axis else (kernel[:, None], (0, lobes - 1))
        half = cv2.filter2D(out, -1, k, anchor=anchor, borderType=cv2.BORDER_REPLICATE)
        half = half.reshape(out.shape)  # OpenCV drops a channel axis of 1
        shape = list(out.shape)
        shape[axis] = 2 * shape[axis] - 1
        both = np.empty(shape, dtype=np.float32)
        if axis:
            both[:, 0::2], both[:, 1::2] = out, half[:, :-1]
        else:
            both[0::2], both[1::2] = out, half[:-1]
        out = both
    return out


def _sharp_remap(cv2, pixels: np.ndarray, map_x: np.ndarray, map_y: np.ndarray) -> np.ndarray:
    """`remap`'s sharp resampling, tile by tile: each tile's source region (its map's extent
    and the kernels' reach, clipped to the image) enlarged by `upsample2`, then OpenCV's
    Lanczos at twice the coordinates."""
    h, w = map_x.shape
    height, width = pixels.shape[:2]
    out = np.empty((h, w, *pixels.shape[2:]), dtype=np.uint8)
    reach = HALF_PIXEL_LOBES + 3  # the half-pixel kernel's, and Lanczos' 2 input pixels
    lanczos, border = cv2.INTER_LANCZOS4, cv2.BORDER_REPLICATE
    for r in range(0, h, _TILE):
        for c in range(0, w, _TILE):
            part = (slice(r, r + _TILE), slice(c, c + _TILE))
            tx, ty = map_x[part], map_y[part]
            x0 = int(np.clip(np.floor(tx.min()) - reach, 0, width - 1))
            x1 = int(np.clip(np.ceil(tx.max()) + reach + 1, x0 + 1, width))
            y0 = int(np.clip(np.floor(ty.min()) - reach, 0, height - 1))
            y1 = int(np.clip(np.ceil(ty.max()) + reach + 1, y0 + 1, height))
            if max(x1 - x0, y1 - y0) > _MAX_TILE_SOURCE:
                tile = cv2.remap(pixels, tx, ty, interpolation=lanczos, borderMode=border)
            else:
                big = upsample2(pixels[y0:y1, x0:x1])
                u, v = 2 * (tx - np.float32(x0)), 2 * (ty - np.float32(y0))
                tile = cv2.remap(big, u, v, interpolation=lanczos, borderMode=border)
                tile = np.clip(np.rint(tile), 0, 255).astype(np.uint8)
            out[part] = tile.reshape(out[part].shape)  # OpenCV drops a channel axis of 1
    return out


def remap(
    pixels: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, resampling: str = "lanczos"
) -> np.ndarray:
    """Fill an output image from the input at (map_x, map_y) (border replicated; `apply_map`
    then restores the pixels the map does not move).

    Parameters
    ----------
    pixels : (H, W, 3) uint8
    map_x, map_y : (H', W') float
        Input pixel coordinates for each output pixel.
    resampling : {"lanczos", "cubic"}
        "lanczos" keeps fine detail at 1:1: the input enlarged twice by `upsample2`, then
        OpenCV's Lanczos (see the module docstring; about three times OpenCV's Lanczos alone).
        "cubic" is OpenCV's cubic over 4 x 4 pixels, a fifth of OpenCV's Lanczos, for
        previews that are looked at while a slider moves.

    Returns
    -------
    (H', W', 3) uint8; a pixel whose map is a whole input pixel is that pixel exactly.
    """
    cv2 = _cv2()
    interpolation, border = _interpolation(cv2, resampling), cv2.BORDER_REPLICATE
    image = np.ascontiguousarray(pixels)
    map_x = np.asarray(map_x, dtype=np.float32)
    map_y = np.asarray(map_y, dtype=np.float32)
    if resampling == "lanczos":
        return _sharp_remap(cv2, image, map_x, map_y)
    return cv2.remap(image, map_x, map_y, interpolation=interpolation, borderMode=border)


#: resampling of a warp: the sharp one for results, the quick one for previews
RESAMPLING = ("lanczos", "cubic")


def _interpolation(cv2, resampling: str) -> int:
    if resampling not in RESAMPLING:
        raise InvalidInputError(
            f"resampling should be one of {', '.join(RESAMPLING)}, got {resampling!r}"
        )
    return cv2.INTER_LANCZOS4 if resampling == "lanczos" else cv2.INTER_CUBIC


def _fade(t: np.ndarray) -> np.ndarray:
    """1 for t <= 1 - FALLOFF, a half cosine down to 0 at t = 1, 0 beyond; float32."""
    u = (np.asarray(t, dtype=np.float32) - np.float32(1.0 - FALLOFF)) / np.float32(FALLOFF)
    out = (u <= 0).astype(np.float32)
    ramp = (u > 0) & (u < 1)
    out[ramp] = 0.5 + 0.5 * np.cos(np.pi * u[ramp])
    return out


_FALLOFF_CACHE: dict[tuple, np.ndarray] = {}
"""The last few `support_falloff` results: a slider's renders reuse the same boxes."""

_FALLOFF_CACHE_SIZE = 8


def support_falloff(shape: tuple[int, int], boxes: np.ndarray) -> np.ndarray:
    """Per-pixel weight in [0, 1] that confines a deformation to the ellipses in boxes.

    For a box with centre c and half-sizes (hx, hy),
    ``t = sqrt(((x - cx) / hx)^2 + ((y - cy) / hy)^2)`` (1 on the ellipse inscribed in the
    box); the weight is 1 for ``t <= 1 - FALLOFF``, falls as a half cosine to 0 at ``t = 1``
    and is 0 outside. With several boxes, the largest weight. An ellipse, not the box itself:
    the weight is then smooth everywhere inside (a box's weight would crease along its
    diagonals, and so would the contours the warp moves across them).

    Parameters
    ----------
    shape : (H, W)
        Image size, pixels.
    boxes : (b, 4) float
        (x0, y0, x1, y1), pixels, x1 > x0, y1 > y0.

    Returns
    -------
    (H, W) float32 in [0, 1], read-only (the last few results are kept and shared).
    """
    h, w = int(shape[0]), int(shape[1])
    boxes = np.asarray(boxes, dtype=np.float64)
    key = (h, w, boxes.tobytes())
    cached = _FALLOFF_CACHE.get(key)
    if cached is not None:
        return cached
    xs, ys = np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)
    weight = np.zeros((h, w), dtype=np.float32)
    for x0, y0, x1, y1 in boxes:
        u = ((xs - np.float32((x0 + x1) / 2)) / np.float32((x1 - x0) / 2)) ** 2
        v = ((ys - np.float32((y0 + y1) / 2)) / np.float32((y1 - y0) / 2)) ** 2
        t = np.sqrt(v[:, None] + u[None, :])
        np.maximum(weight, _fade(t), out=weight)
    weight.setflags(write=False)
    if len(_FALLOFF_CACHE) >= _FALLOFF_CACHE_SIZE:
        _FALLOFF_CACHE.pop(next(iter(_FALLOFF_CACHE)))
    _FALLOFF_CACHE[key] = weight
    return weight


def _validate_boxes(boxes: object) -> np.ndarray:
    b = np.array(boxes, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 4:
        raise InvalidInputError(f"support should have shape (b, 4), shape is {b.shape}")
    if not np.all(np.isfinite(b)):
        raise InvalidInputError("support boxes contain NaN or inf")
    if np.any(b[:, 2] <= b[:, 0]) or np.any(b[:, 3] <= b[:, 1]):
        raise InvalidInputError("support boxes need x1 > x0 and y1 > y0")
    return b


@dataclass(frozen=True, eq=False)
class WarpMap:
    """A backward map over a window of an image; every pixel outside the window stays put.

    Attributes
    ----------
    x0, y0 : int
        The window's top-left pixel in the image.
    map_x, map_y : (h, w) float32
        Input pixel (x, y), in the image's pixels, that each output pixel of the window samples.
    """

    x0: int
    y0: int
    map_x: np.ndarray
    map_y: np.ndarray

    @property
    def window(self) -> tuple[slice, slice]:
        """Row and column slices of the window in the image."""
        h, w = self.map_x.shape
        return slice(self.y0, self.y0 + h), slice(self.x0, self.x0 + w)

    def full(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """The map over a whole (H, W) image: the window's, and the identity outside it;
        (H, W) float32 each."""
        h, w = int(shape[0]), int(shape[1])
        map_x = np.broadcast_to(np.arange(w, dtype=np.float32)[None, :], (h, w)).copy()
        map_y = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w)).copy()
        map_x[self.window] = self.map_x
        map_y[self.window] = self.map_y
        return map_x, map_y

    def jacobian_determinant(self, step: int = 1) -> np.ndarray:
        """det of the backward map's Jacobian by central differences, every ``step`` pixels.

        The forward map (input to output) has the reciprocal determinant: a value above 2
        means the output squeezes the input to less than half its area there, and a value at
        or below 0 means it folds.

        Returns
        -------
        (ceil(h / step), ceil(w / step)) float32, dimensionless (1 for no change of area).
        """
        mx = self.map_x[::step, ::step]
        my = self.map_y[::step, ::step]
        if min(mx.shape) < 2:
            return np.ones(mx.shape, dtype=np.float32)
        xx, xy = np.gradient(mx, step)[::-1]  # d/dx (columns), d/dy (rows)
        yx, yy = np.gradient(my, step)[::-1]
        return (xx * yy - xy * yx).astype(np.float32)

    def sources_inside(self, shape: tuple[int, int], box: np.ndarray) -> np.ndarray:
        """Which output pixels of an (H, W) image show input content from inside ``box``.

        A pixel does when its source, rounded to the nearest input pixel, lies in the box's
        pixels (``box`` (x0, y0, x1, y1) rounded, clipped to the image; x1, y1 exclusive).
        Outside the window every pixel is its own source.

        Returns
        -------
        (H, W) bool: the box as the warp moved it.
        """
        h, w = int(shape[0]), int(shape[1])
        x0, y0, x1, y1 = _box_pixels(box, (h, w))
        out = np.zeros((h, w), dtype=bool)
        out[y0:y1, x0:x1] = True
        sx, sy = np.rint(self.map_x), np.rint(self.map_y)
        out[self.window] = (sx >= x0) & (sx < x1) & (sy >= y0) & (sy < y1)
        return out


def _box_pixels(box: np.ndarray, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """A box's pixels (x0, y0, x1, y1), rounded and clipped to an (H, W) image."""
    h, w = int(shape[0]), int(shape[1])
    x0, y0, x1, y1 = (int(round(float(v))) for v in np.asarray(box, dtype=np.float64))
    return max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)


def _laplacian(cv2, pixels: np.ndarray) -> np.ndarray:
    grey = cv2.cvtColor(np.ascontiguousarray(pixels), cv2.COLOR_RGB2GRAY)
    return cv2.Laplacian(grey, cv2.CV_64F)


def detail_kept(before: np.ndarray, after: np.ndarray, warp: WarpMap, box: np.ndarray) -> float:
    """Fine detail of a box's content kept by a warp: the variance of the Laplacian of the grey
    image over the box in ``before``, and over the same content in ``after``.

    The content is followed (`WarpMap.sources_inside`): an edge or a patch of texture the
    warp moves across the box's edge is neither lost nor gained, and a copy moved by whole
    pixels keeps 1 exactly. A region the warp enlarges spreads its detail over more pixels
    and counts as softer (a linear stretch by s divides the Laplacian's variance by about
    s^4), as it looks at 1:1. The Laplacian is OpenCV's 3 x 3 over the whole image.

    Parameters
    ----------
    before, after : (H, W, 3) uint8
        The image and the image warped by ``warp``.
    warp : WarpMap
    box : (4,) float
        (x0, y0, x1, y1) in pixels of ``before``, e.g. a face's detection box.

    Returns
    -------
    float, dimensionless: 1 for all kept, below 1 for softer.

    Raises
    ------
    InvalidInputError
        Images of different shapes, or a box that holds no pixel of the image or no detail
        (a flat region: nothing to keep).
    """
    cv2 = _cv2()
    first, second = validate_pixels(before), validate_pixels(after)
    if first.shape != second.shape:
        raise InvalidInputError(
            f"before and after differ in shape: {first.shape} and {second.shape}"
        )
    b = np.asarray(box, dtype=np.float64)
    if b.shape != (4,) or not np.all(np.isfinite(b)):
        raise InvalidInputError(f"box should be 4 finite numbers (x0, y0, x1, y1), got {b!r}")
    x0, y0, x1, y1 = _box_pixels(b, first.shape[:2])
    if x1 <= x0 or y1 <= y0:
        raise InvalidInputError(f"box ({x0}, {y0}, {x1}, {y1}) holds no pixel of the image")
    source = float(_laplacian(cv2, first)[y0:y1, x0:x1].var())
    if source == 0.0:
        raise InvalidInputError(f"box ({x0}, {y0}, {x1}, {y1}) holds no detail (a flat region)")
    moved = _laplacian(cv2, second)[warp.sources_inside(first.shape[:2], box)]
    return float(moved.var()) / source if moved.size else 0.0


def _window(shape: tuple[int, int], boxes: np.ndarray | None) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): the image, or the pixels the support boxes cover, clipped to it."""
    h, w = int(shape[0]), int(shape[1])
    if boxes is None:
        return 0, 0, w, h
    x0 = int(np.clip(np.floor(boxes[:, 0].min()), 0, w))
    y0 = int(np.clip(np.floor(boxes[:, 1].min()), 0, h))
    x1 = int(np.clip(np.ceil(boxes[:, 2].max()) + 1, 0, w))
    y1 = int(np.clip(np.ceil(boxes[:, 3].max()) + 1, 0, h))
    return x0, y0, max(x1, x0 + 1), max(y1, y0 + 1)


def warp_map(
    shape: tuple[int, int],
    source_points: np.ndarray,
    target_points: np.ndarray,
    kind: str = "rigid",
    grid: int = 16,
    support: np.ndarray | None = None,
    window: np.ndarray | None = None,
) -> WarpMap:
    """The per-pixel backward map of `mls_warp`, over the window the support boxes cover.

    Without support the window is the whole image. With it, the window is the support boxes'
    bounding box (clipped to the image): outside the boxes the displacement is exactly 0, so
    nothing outside the window moves. The grid, its pinned ring and its border anchors are
    those of the window (see the module docstring), and the displacement is upsampled from
    the grid (bilinear) and multiplied by `support_falloff`.

    Parameters
    ----------
    shape : (H, W)
        Image size, pixels.
    source_points, target_points, kind, grid, support
        As `mls_warp` (validated there), in pixels of the image.
    window : (b, 4) float, optional
        Boxes whose bounding box is the window instead of the support's (they should hold
        the support). `shapemetric.face.render` gives every face's box here and only the
        moving faces' as support, so that the grid, and with it a face's result, does not
        change when another face stops moving.

    Returns
    -------
    WarpMap
    """
    cv2 = _cv2()
    boxes = None if support is None else _validate_boxes(support)
    x0, y0, x1, y1 = _window(shape, boxes if window is None else _validate_boxes(window))
    h, w = y1 - y0, x1 - x0
    offset = np.array([x0, y0], dtype=np.float64)
    src = np.asarray(source_points, dtype=np.float64) - offset
    dst = np.asarray(target_points, dtype=np.float64) - offset
    coarse = backward_map((h, w), src, dst, kind, grid)
    gx, gy = np.meshgrid(_axis_nodes(w, grid), _axis_nodes(h, grid))
    # Upsample the displacement, not the position: replication past the outermost nodes then
    # keeps the border strip's displacement at exactly zero.
    dx = cv2.resize(
        (coarse[..., 0] - gx).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR
    )
    dy = cv2.resize(
        (coarse[..., 1] - gy).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR
    )
    if boxes is not None:
        fade = support_falloff((h, w), boxes - np.tile(offset, 2))
        dx *= fade
        dy *= fade
    map_x = dx + np.arange(x0, x1, dtype=np.float32)[None, :]
    map_y = dy + np.arange(y0, y1, dtype=np.float32)[:, None]
    return WarpMap(x0, y0, map_x, map_y)


_BAND = 32
"""Rows of the window `apply_map` resamples at a time, each band only between its first and
last moving pixel (an ellipse's support leaves the window's corners still)."""


def still_pixels(warp: WarpMap) -> np.ndarray:
    """Which pixels of the window a `WarpMap` leaves where they are (its map is the pixel's own
    position exactly), (h, w) bool."""
    rows, columns = warp.window
    return (warp.map_x == np.arange(columns.start, columns.stop, dtype=np.float32)[None, :]) & (
        warp.map_y == np.arange(rows.start, rows.stop, dtype=np.float32)[:, None]
    )


def apply_map(pixels: np.ndarray, warp: WarpMap, resampling: str = "lanczos") -> np.ndarray:
    """The image warped by a `WarpMap`: a copy, resampled inside the window only.

    The window is resampled in bands of `_BAND` rows, each between its first and last moving
    pixel, and every pixel the map does not move is copied from the input (bit-exact). Each
    output pixel of `remap` depends only on its own map entry and the input, so this gives the
    pixels of resampling the whole window and then restoring the still ones.

    Parameters
    ----------
    pixels : (H, W, 3) uint8
        Not modified.
    warp : WarpMap
    resampling : {"lanczos", "cubic"}
        As `remap`.

    Returns
    -------
    (H, W, 3) uint8.
    """
    cv2 = _cv2()
    _interpolation(cv2, resampling)  # a bad name is refused even when nothing moves
    image = np.ascontiguousarray(pixels)
    out = np.array(image, copy=True)
    still = still_pixels(warp)
    moving = ~still
    source, target = image[warp.window], out[warp.window]
    mask = still.view(np.uint8)
    for r in range(0, still.shape[0], _BAND):
        columns = np.flatnonzero(moving[r : r + _BAND].any(axis=0))
        if columns.size == 0:
            continue
        part = (slice(r, r + _BAND), slice(int(columns[0]), int(columns[-1]) + 1))
        region = remap(image, warp.map_x[part], warp.map_y[part], resampling)
        region = region.reshape(target[part].shape)
        # untouched pixels stay bit-exact (cv2.copyTo: a fraction of a boolean index's cost)
        cv2.copyTo(np.ascontiguousarray(source[part]), np.ascontiguousarray(mask[part]), region)
        target[part] = region
    return out


def dense_map(
    shape: tuple[int, int],
    source_points: np.ndarray,
    target_points: np.ndarray,
    kind: str = "rigid",
    grid: int = 16,
    support: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The per-pixel backward map of `mls_warp` over the whole image.

    Parameters
    ----------
    shape : (H, W)
        Image size, pixels.
    source_points, target_points, kind, grid, support
        As `mls_warp`.

    Returns
    -------
    map_x, map_y : (H, W) float32
        Input pixel (x, y) that each output pixel samples.
    """
    return warp_map(shape, source_points, target_points, kind, grid, support).full(shape)


def mls_warp(
    pixels: np.ndarray,
    source_points: np.ndarray,
    target_points: np.ndarray,
    kind: str = "rigid",
    grid: int = 16,
    support: np.ndarray | None = None,
) -> np.ndarray:
    """Deform an image so that ``source_points`` move to ``target_points`` (MLS, backward).

    Parameters
    ----------
    pixels : (H, W, 3) uint8
        The input image; not modified.
    source_points : (n, 2) float
        Control points (x, y) in the input, pixels, 0-based.
    target_points : (n, 2) float
        Where they should be in the output, pixels.
    kind : {"similarity", "rigid"}
        MLS variant (see the module docstring).
    grid : int
        Largest spacing of the grid the deformation is evaluated on, pixels (16).
    support : (b, 4) float, optional
        Boxes (x0, y0, x1, y1), pixels: when given, the displacement is multiplied by
        `support_falloff`, so that nothing outside the boxes moves, and only the boxes'
        window is resampled.

    Returns
    -------
    (H, W, 3) uint8, the deformed image; the border of the warped window (about
    ``grid / 2`` pixels) unchanged.

    Raises
    ------
    InvalidInputError
        Bad pixels or points, points of different shapes, unknown kind, bad grid, or an image
        side of 32767 pixels or more (`cv2.remap`'s limit).
    """
    image, src, dst = _validate(pixels, source_points, target_points, kind, grid)
    return apply_map(image, warp_map(image.shape[:2], src, dst, kind, grid, support))
