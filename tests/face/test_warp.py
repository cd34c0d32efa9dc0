"""Moving Least Squares warp (thesis §5.2.5; Schaefer et al. 2006)."""

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.face.warp import (
    _axis_nodes,
    _ring_anchors,
    dense_map,
    mls_map,
    mls_warp,
    remap,
)
from tests.face.obvious import apply_map_obvious

cv2 = pytest.importorskip("cv2")


def _texture(h=120, w=160, seed=0):
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (h // 8, w // 8, 3), dtype=np.uint8)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


def _ring(cx, cy, r, n=12):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])


def _centroid(image, channel=0):
    ys, xs = np.nonzero(image[..., channel] > 128)
    return np.array([xs.mean(), ys.mean()])


def test_identity_when_targets_equal_sources():
    image = _texture()
    points = _ring(80, 60, 30)
    for kind in ("similarity", "rigid"):
        out = mls_warp(image, points, points, kind=kind)
        assert out.shape == image.shape and out.dtype == np.uint8
        assert np.array_equal(out, image)  # an identity edit leaves every pixel alone
    assert image.flags.writeable  # input untouched and still ours


def _detail(image) -> float:
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return float(cv2.Laplacian(grey, cv2.CV_64F).var())


def test_a_sub_pixel_warp_keeps_fine_detail_and_leaves_unmoved_pixels_exact():
    """A smooth half-pixel move inside the face's support: the resampling must not blur
    (bilinear keeps about 0.7 of this texture's detail) and the pixels outside the support
    are bit-exact copies."""
    rng = np.random.default_rng(3)
    fine = cv2.GaussianBlur(rng.normal(128, 40, (240, 240, 3)), (0, 0), 0.8)
    image = np.clip(fine, 0, 255).astype(np.uint8)
    points = _ring(120, 120, 50)
    box = np.array([[40.0, 40.0, 200.0, 200.0]])
    out = mls_warp(image, points, points + [0.5, 0.5], grid=8, support=box)
    inner = (slice(90, 150), slice(90, 150))
    assert _detail(out[inner]) / _detail(image[inner]) > 0.9
    mx, my = np.meshgrid(np.arange(60, dtype=np.float32) + 0.5, np.arange(60, dtype=np.float32))
    blurred = cv2.remap(image[90:150, 90:150], mx, my, cv2.INTER_LINEAR)
    assert _detail(out[inner]) > _detail(blurred[5:-5, 5:-5]) * 1.1  # sharper than bilinear
    outside = np.ones(image.shape[:2], bool)
    outside[40:200, 40:200] = False
    assert np.array_equal(out[outside], image[outside])


def test_translation_moves_content_and_pins_border():
    image = np.zeros((300, 360, 3), np.uint8)
    cv2.circle(image, (180, 150), 6, (255, 255, 255), -1)
    image[0, :] = image[-1, :] = image[:, 0] = image[:, -1] = (0, 90, 200)
    points = _ring(180, 150, 25)
    shift = np.array([7.0, -5.0])
    out = mls_warp(image, points, points + shift, grid=8)
    assert np.allclose(_centroid(out), _centroid(image) + shift, atol=0.5)
    border = np.zeros(image.shape[:2], bool)
    border[:3, :] = border[-3:, :] = border[:, :3] = border[:, -3:] = True
    assert np.array_equal(out[border], image[border])


def test_rigid_keeps_a_square_square():
    # Points on a circle rotated by 20 degrees about its centre: locally a rotation.
    image = np.zeros((360, 360, 3), np.uint8)
    cv2.rectangle(image, (165, 165), (195, 195), (255, 255, 255), -1)
    c = np.array([180.0, 180.0])
    src = _ring(*c, 50, n=16)
    a = np.deg2rad(20)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    dst = (src - c) @ rot.T + c
    out = mls_warp(image, src, dst, kind="rigid", grid=8)
    contours, _ = cv2.findContours(
        (out[..., 0] > 128).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    (cx, cy), (w, h), angle = cv2.minAreaRect(max(contours, key=cv2.contourArea))
    assert abs(w - h) <= 2 and abs(w - 31) <= 2.5
    assert min(abs(angle % 90 - 20), abs(angle % 90 - 70)) < 2  # rotated by 20 degrees
    assert np.hypot(cx - 180, cy - 180) < 1


def test_mls_map_reproduces_similarity_exactly():
    # A global similarity of the control points is reproduced everywhere (both variants
    # for a rotation, the similarity variant for scale too).
    src = _ring(50, 40, 20, n=7) + np.random.default_rng(1).normal(0, 3, (7, 2))
    where = np.random.default_rng(2).uniform(0, 100, (50, 2))
    z = 1.2 * np.exp(0.3j)
    as_c = src[:, 0] + 1j * src[:, 1]
    dst_c = z * as_c + (4 - 2j)
    dst = np.column_stack([dst_c.real, dst_c.imag])
    got = mls_map(where, src, dst, "similarity")
    want = z * (where[:, 0] + 1j * where[:, 1]) + (4 - 2j)
    assert np.allclose(got, np.column_stack([want.real, want.imag]))
    rotated = np.exp(0.3j) * as_c
    got = mls_map(where, src, np.column_stack([rotated.real, rotated.imag]), "rigid")
    want = np.exp(0.3j) * (where[:, 0] + 1j * where[:, 1])
    assert np.allclose(got, np.column_stack([want.real, want.imag]))


def _direct_mls(point, p, q, kind):
    """Schaefer et al.'s matrix formulas (their eqs. 5-8), one point, written out plainly."""
    w = 1.0 / np.maximum(np.sum((p - point) ** 2, axis=1), 1e-10)
    p_star, q_star = w @ p / w.sum(), w @ q / w.sum()
    ph, qh = p - p_star, q - q_star
    perp = lambda a: np.array([-a[1], a[0]])  # noqa: E731
    d = point - p_star
    total = np.zeros(2)
    mu = 0.0
    for i in range(len(p)):
        a_i = w[i] * np.array([ph[i], -perp(ph[i])]) @ np.array([d, -perp(d)]).T
        total += qh[i] @ a_i
        mu += w[i] * ph[i] @ ph[i]
    if kind == "rigid":
        return np.linalg.norm(d) * total / np.linalg.norm(total) + q_star
    return total / mu + q_star


@pytest.mark.parametrize("kind", ["similarity", "rigid"])
def test_grid_warp_matches_per_pixel_mls(kind):
    image = _texture(64, 80, seed=3)
    rng = np.random.default_rng(4)
    src = _ring(40, 32, 14, n=8)
    dst = src + rng.normal(0, 2.5, src.shape)
    fast = mls_warp(image, src, dst, kind=kind, grid=4)
    # Per-pixel reference with the same fixed border points as the grid path adds; the ring
    # of border nodes is then zeroed by the grid path only, so compare away from the border.
    h, w = image.shape[:2]
    anchors = _ring_anchors(_axis_nodes(w, 4), _axis_nodes(h, 4))
    p, q = np.vstack([dst, anchors]), np.vstack([src, anchors])
    map_xy = np.empty((h, w, 2))
    for y in range(h):
        for x in range(w):
            map_xy[y, x] = _direct_mls(np.array([x, y], float), p, q, kind)
    fast_x, fast_y = dense_map((h, w), src, dst, kind, grid=4)
    inner = (slice(6, h - 6), slice(6, w - 6))  # the grid path zeroes the border ring
    error = np.hypot(fast_x - map_xy[..., 0], fast_y - map_xy[..., 1])[inner]
    assert error.max() < 2.0 and error.mean() < 0.1  # largest right at control points
    slow = remap(image, map_xy[..., 0], map_xy[..., 1])
    assert np.mean(np.abs(fast[inner].astype(int) - slow[inner])) < 3


def test_support_confines_the_warp():
    image = _texture(160, 200)
    src = _ring(60, 80, 20)
    out = mls_warp(image, src, src * 1.05, support=[[30, 50, 90, 110]])
    changed = np.any(out != image, axis=2)
    ys, xs = np.nonzero(changed)
    assert changed.any() and xs.min() >= 30 and xs.max() <= 90 and ys.max() <= 110


def test_warp_rejects_bad_arguments():
    image = _texture()
    p = _ring(80, 60, 20)
    with pytest.raises(InvalidInputError, match="shape"):
        mls_warp(image, p, p[:-1])
    with pytest.raises(InvalidInputError, match="kind"):
        mls_warp(image, p, p, kind="affine")
    with pytest.raises(InvalidInputError, match="grid"):
        mls_warp(image, p, p, grid=0)
    with pytest.raises(InvalidInputError, match="NaN"):
        mls_warp(image, p, p * np.nan)
    with pytest.raises(InvalidInputError, match=r"\(H, W, 3\)"):
        mls_warp(image[..., 0], p, p)


def _mls_obvious(v, p, q, kind):
    """The paper's similarity / rigid MLS at one point, term by term (no expansion)."""
    w = 1.0 / np.maximum(np.sum((p - v) ** 2, axis=1), 1e-10)
    p_star, q_star = w @ p / w.sum(), w @ q / w.sum()
    ph, qh = p - p_star, q - q_star
    pc, qc = ph[:, 0] + 1j * ph[:, 1], qh[:, 0] + 1j * qh[:, 1]
    a = np.sum(w * np.conj(pc) * qc)
    a = a / abs(a) if kind == "rigid" else a / np.sum(w * np.abs(pc) ** 2)
    f = a * complex(*(v - p_star)) + complex(*q_star)
    return np.array([f.real, f.imag])


@pytest.mark.parametrize("kind", ["similarity", "rigid"])
def test_mls_map_equals_the_term_by_term_formula(kind):
    rng = np.random.default_rng(5)
    p = rng.uniform(500, 1500, (40, 2))  # far from the origin, as in a large photo
    q = p + rng.normal(0, 15, p.shape)
    v = np.vstack([rng.uniform(400, 1600, (200, 2)), p[:3] + 1e-7])
    fast = mls_map(v, p, q, kind)
    slow = np.array([_mls_obvious(x, p, q, kind) for x in v])
    assert np.allclose(fast, slow, atol=1e-6)


def test_the_quick_resampling_is_opencvs_cubic_and_keeps_unmoved_pixels():
    """Previews resample cubically: inside the window the moved pixels are OpenCV's cubic
    remap, the unmoved ones bit-exact; an unknown resampling is refused in one line."""
    from shapemetric.face.warp import apply_map, remap, warp_map

    rng = np.random.default_rng(4)
    image = rng.integers(0, 256, (120, 120, 3), dtype=np.uint8)
    points = _ring(60, 60, 25)
    warp = warp_map(image.shape[:2], points, points + [0.5, 0.25], "rigid", 8, None)
    quick = apply_map(image, warp, "cubic")
    rows, columns = warp.window
    moved = (warp.map_x != np.arange(columns.start, columns.stop)[None, :]) | (
        warp.map_y != np.arange(rows.start, rows.stop)[:, None]
    )
    cubic = cv2.remap(image, warp.map_x, warp.map_y, cv2.INTER_CUBIC, None, cv2.BORDER_REPLICATE)
    assert moved.any() and np.array_equal(quick[warp.window][moved], cubic[moved])
    assert np.array_equal(quick[warp.window][~moved], image[warp.window][~moved])
    assert not np.array_equal(quick, apply_map(image, warp))  # not the sharp kernel
    with pytest.raises(InvalidInputError, match="resampling should be one of lanczos, cubic"):
        remap(image, warp.map_x, warp.map_y, "nearest")


# -- the sharp resampling: the input enlarged twice, then Lanczos ---------------------------


def _band_limited(n=160, fmax=0.42, seed=0):
    """Colour noise with every frequency up to ``fmax`` cycles a pixel (along x and y) and
    none above: fine detail right up to near the pixel grid's limit (0.5)."""
    rng = np.random.default_rng(seed)
    spectrum = np.fft.fft2(rng.normal(size=(n, n, 3)), axes=(0, 1))
    fy, fx = np.fft.fftfreq(n)[:, None], np.fft.fftfreq(n)[None]
    spectrum[(np.abs(fx) > fmax) | (np.abs(fy) > fmax)] = 0
    t = np.real(np.fft.ifft2(spectrum, axes=(0, 1)))
    return np.clip(128 + 40 * t / t.std(), 0, 255).astype(np.uint8)


def _grid(h, w):
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    return xs, ys


def _inner_detail(image, margin=20) -> float:
    return _detail(np.ascontiguousarray(image[margin:-margin, margin:-margin]))


@pytest.mark.parametrize("shift", [(0, 0), (3, -2), (-40, 17)])
def test_a_whole_pixel_map_copies_pixels_exactly_with_the_border_replicated(shift):
    from shapemetric.face.warp import remap

    image = np.random.default_rng(1).integers(0, 256, (90, 700, 3), dtype=np.uint8)
    xs, ys = _grid(*image.shape[:2])
    out = remap(image, xs + shift[0], ys + shift[1])
    rows = np.clip(ys + shift[1], 0, image.shape[0] - 1).astype(int)
    columns = np.clip(xs + shift[0], 0, image.shape[1] - 1).astype(int)
    assert np.array_equal(out, image[rows, columns])


@pytest.mark.parametrize("shift", [0.25, 0.5])
def test_a_sub_pixel_shift_keeps_detail_up_to_near_the_pixel_limit(shift):
    """A quarter- and a half-pixel shift of a texture with every frequency up to 0.42 cycles
    a pixel keeps 95 % of its Laplacian variance; OpenCV's Lanczos alone keeps 0.91 and 0.82."""
    from shapemetric.face.warp import remap

    image = _band_limited()
    xs, ys = _grid(*image.shape[:2])
    sharp = remap(image, xs + shift, ys + shift)
    lanczos = cv2.remap(image, xs + shift, ys + shift, cv2.INTER_LANCZOS4, None, 1)
    kept = _inner_detail(sharp) / _inner_detail(image)
    assert 0.95 <= kept <= 1.05  # kept, not sharpened
    assert kept > _inner_detail(lanczos) / _inner_detail(image) + 0.05


@pytest.mark.parametrize("frequency", [0.3, 0.4, 0.45])
@pytest.mark.parametrize("shift", [0.25, 0.5])
def test_a_fine_cosine_keeps_its_amplitude_at_every_shift(frequency, shift):
    """The documented response: within 3 % up to 0.45 cycles a pixel (OpenCV's Lanczos
    passes 0.45 of a cosine at 0.45 cycles shifted by half a pixel)."""
    from shapemetric.face.warp import remap

    x = np.arange(200, dtype=np.float32)
    row = np.rint(128 + 100 * np.cos(2 * np.pi * frequency * x)).astype(np.uint8)
    image = np.repeat(np.repeat(row[None, :, None], 8, axis=0), 3, axis=2)
    xs, ys = _grid(8, 200)
    out = remap(image, xs + shift, ys)[4, 30:-30, 0].astype(np.float64) - 128
    want = np.cos(2 * np.pi * frequency * (x[30:-30] + shift))
    amplitude = float(out @ want / (want @ want))  # least squares: the cosine's own phase
    assert abs(amplitude / 100 - 1) < 0.03
    assert np.abs(out - 100 * want).max() < 4  # levels (of 100), rounding included


def test_upsample2_keeps_every_pixel_and_ends_on_the_last():
    from shapemetric.face.warp import upsample2

    image = np.random.default_rng(2).integers(0, 256, (13, 21, 3), dtype=np.uint8)
    big = upsample2(image)
    assert big.shape == (25, 41, 3) and big.dtype == np.float32
    assert np.array_equal(big[0::2, 0::2], image.astype(np.float32))
    grey = upsample2(image[..., 0])
    assert grey.shape == (25, 41) and np.allclose(grey, big[..., 0], atol=1e-3)
    flat = upsample2(np.full((6, 7, 1), 77, np.uint8))
    assert flat.shape == (11, 13, 1) and np.allclose(flat, 77, atol=1e-3)  # weights sum to 1


def test_tiles_join_without_seams(monkeypatch):
    import shapemetric.face.warp as warp

    image = _band_limited(150)
    xs, ys = _grid(150, 150)
    mx = xs + 1.5 * np.sin(ys / 17) + 0.3
    my = ys + 1.2 * np.cos(xs / 23) - 0.4
    whole = warp.remap(image, mx, my)
    monkeypatch.setattr(warp, "_TILE", 37)
    tiled = warp.remap(image, mx, my)
    assert np.abs(tiled.astype(int) - whole).max() <= 1
    assert (tiled != whole).mean() < 1e-3


def test_a_tile_reaching_too_far_is_resampled_by_opencvs_lanczos(monkeypatch):
    import shapemetric.face.warp as warp

    image = _band_limited(60)
    xs, ys = _grid(60, 60)
    monkeypatch.setattr(warp, "_MAX_TILE_SOURCE", 8)
    out = warp.remap(image, xs + 0.5, ys)
    assert np.array_equal(out, cv2.remap(image, xs + 0.5, ys, cv2.INTER_LANCZOS4, None, 1))


def test_a_smooth_warp_keeps_the_detail_of_a_fine_texture():
    """A smooth MLS move of up to a few pixels inside a face's support keeps 95 % of the
    Laplacian variance where the warp barely changes areas (so none is lost to a stretch)."""
    from shapemetric.face.warp import warp_map

    image = _band_limited(240)
    points = _ring(120, 120, 50)
    box = np.array([[20.0, 20.0, 220.0, 220.0]])
    warp = warp_map(image.shape[:2], points, points + [0.4, 0.7], "rigid", 8, box)
    out = mls_warp(image, points, points + [0.4, 0.7], grid=8, support=box)
    inner = (slice(90, 150), slice(90, 150))
    area = 1.0 / warp.jacobian_determinant()[70:130, 70:130]  # window starts at 20
    assert np.abs(area - 1).max() < 0.02
    kept = _detail(np.ascontiguousarray(out[inner])) / _detail(np.ascontiguousarray(image[inner]))
    assert kept > 0.95


# -- detail kept: the same content before and after ------------------------------------------


def _shifted(dx, window):
    """A whole-pixel move of ``window`` (x0, y0, x1, y1) by ``dx`` columns, as a WarpMap."""
    from shapemetric.face.warp import WarpMap

    x0, y0, x1, y1 = window
    xs, ys = _grid(y1 - y0, x1 - x0)
    return WarpMap(x0, y0, xs + np.float32(x0 - dx), ys + np.float32(y0))


def test_detail_kept_follows_an_edge_the_warp_moves_out_of_the_box():
    """The failure case of a fixed box: a face's strong edge (skin against a bright sky) just
    inside the box, pushed out of it by a bit-exact whole-pixel move. The fixed box reads a
    loss of detail; the content, followed, keeps all of it."""
    from shapemetric.face.warp import apply_map, detail_kept

    rng = np.random.default_rng(4)
    image = np.clip(cv2.GaussianBlur(rng.normal(120, 12, (200, 260, 3)), (0, 0), 0.7), 0, 255)
    image[:, 190:] = 250  # the sky, beyond the face's edge at x = 190
    image = image.astype(np.uint8)
    box = np.array([40.0, 40.0, 200.0, 160.0])  # the edge 10 px inside its right side
    warp = _shifted(12, (20, 20, 240, 180))
    after = apply_map(image, warp)
    assert np.array_equal(after[40:160, 52:212], image[40:160, 40:200])  # a bit-exact copy
    fixed = _detail(np.ascontiguousarray(after[40:160, 40:200])) / _detail(
        np.ascontiguousarray(image[40:160, 40:200])
    )
    assert fixed < 0.8  # the fixed box: the edge left it
    assert detail_kept(image, after, warp, box) == pytest.approx(1.0, abs=1e-12)


def test_detail_kept_is_one_for_an_identity_warp_and_for_a_smooth_sub_pixel_move():
    from shapemetric.face.warp import apply_map, detail_kept, warp_map

    image = _band_limited(240)
    box = np.array([60.0, 60.0, 180.0, 180.0])
    still = _shifted(0, (20, 20, 220, 220))
    assert detail_kept(image, apply_map(image, still), still, box) == 1.0
    points = _ring(120, 120, 50)
    support = np.array([[10.0, 10.0, 230.0, 230.0]])
    warp = warp_map(image.shape[:2], points, points + [0.4, 0.7], "rigid", 8, support)
    kept = detail_kept(image, apply_map(image, warp), warp, box)
    assert 0.95 <= kept <= 1.05  # sub-pixel resampling keeps the detail, and adds none


def test_detail_kept_counts_an_enlarged_region_as_softer():
    """Enlarging a texture by s spreads its detail: the Laplacian's variance falls by about
    s^4 (0.41 for s = 1.25); following the content must not hide that."""
    from shapemetric.face.warp import WarpMap, apply_map, detail_kept

    image = _band_limited(240, fmax=0.2)
    xs, ys = _grid(240, 240)
    s = np.float32(1.25)
    warp = WarpMap(0, 0, 120 + (xs - 120) / s, 120 + (ys - 120) / s)
    box = np.array([90.0, 90.0, 150.0, 150.0])
    kept = detail_kept(image, apply_map(image, warp), warp, box)
    assert kept == pytest.approx(1.25**-4, rel=0.2)


def test_detail_kept_rejects_bad_input():
    from shapemetric.face.warp import detail_kept

    image = _band_limited(40)
    warp = _shifted(0, (0, 0, 40, 40))
    with pytest.raises(InvalidInputError, match="differ in shape"):
        detail_kept(image, image[:30], warp, np.array([0.0, 0.0, 20.0, 20.0]))
    with pytest.raises(InvalidInputError, match="4 finite numbers"):
        detail_kept(image, image, warp, np.array([0.0, np.nan, 20.0, 20.0]))
    with pytest.raises(InvalidInputError, match="holds no pixel"):
        detail_kept(image, image, warp, np.array([50.0, 0.0, 60.0, 20.0]))
    flat = np.full((40, 40, 3), 90, np.uint8)
    with pytest.raises(InvalidInputError, match="no detail"):
        detail_kept(flat, flat, warp, np.array([0.0, 0.0, 20.0, 20.0]))


# -- the quick paths equal the obvious ones -------------------------------------------------


@pytest.mark.parametrize("resampling", ["cubic", "lanczos"])
def test_apply_map_in_bands_equals_resampling_the_whole_window(resampling):
    """`apply_map` resamples each band of rows only between its first and last moving pixel;
    the result is bit for bit that of resampling the whole window and restoring the still
    pixels: one face, two faces side by side (a band with a still gap), a window at the edge,
    a map that moves nothing."""
    from shapemetric.face.warp import apply_map, warp_map

    image = _band_limited(n=300, seed=2)[:, :290]
    one = _ring(150, 140, 40, n=16)
    two = np.vstack([_ring(80, 90, 25), _ring(215, 100, 25)])
    cases = [
        (one, one * 1.04 - 6, [[70, 60, 230, 230]]),
        (two, two + [0.6, -0.4], [[30, 40, 130, 140], [165, 50, 265, 150]]),
        (one, one + [1.5, 0.3], [[-20, 10, 289, 299.5]]),
        (one, one, [[70, 60, 230, 230]]),
    ]
    for src, dst, support in cases:
        warp = warp_map(image.shape[:2], src, dst, "rigid", 8, np.array(support, float))
        fast = apply_map(image, warp, resampling)
        assert np.array_equal(fast, apply_map_obvious(image, warp, resampling))
    assert np.array_equal(fast, image)  # the last map moves nothing: the input's pixels
    with pytest.raises(InvalidInputError, match="resampling should be one of"):
        apply_map(image, warp, "nearest")


def test_mls_map_in_small_chunks_equals_one_chunk(monkeypatch):
    """The grid is evaluated a few hundred nodes at a time (`_CHUNK`, so that the temporaries
    stay in cache); in one chunk the map is the same to 1e-9 pixels (only BLAS's summation
    order differs)."""
    from shapemetric.face import warp

    rng = np.random.default_rng(8)
    p = rng.uniform(0, 600, (210, 2))
    q = p + rng.normal(0, 4, p.shape)
    nodes = np.stack(np.meshgrid(_axis_nodes(600, 16), _axis_nodes(560, 16)), -1).reshape(-1, 2)
    assert nodes.size * len(p) > 4 * warp._CHUNK  # several chunks
    for kind in ("similarity", "rigid"):
        chunked = mls_map(nodes, p, q, kind)
        monkeypatch.setattr(warp, "_CHUNK", 1 << 30)
        whole = mls_map(nodes, p, q, kind)
        monkeypatch.undo()
        assert np.allclose(chunked, whole, rtol=0, atol=1e-9)
