"""The float, confidence-weighted multi-band blender (pipeline.mosaic.blend; SIG05 §4.1, Brown & Lowe 2007 §6)."""

import numpy as np
import pytest

from pipeline.mosaic.blend import BANDS, MultiBandBlender, multiband_blend, reach_px

EXACT = 1e-4  #: log irradiance: a relative error of 1e-4 (float32 accumulation leaves ~1e-6)
MARGIN = 128  #: the crops reach this far past the mosaic's top and bottom (≥ every band's support, 94 px)


def _scene(rng, h, w, y0=0):
    """Log irradiance: smooth gradients plus pixel noise (texture at every scale), (h, w, 3) float32."""
    y, x = np.mgrid[y0:y0 + h, 0:w].astype(np.float32)
    base = np.stack([2 + np.sin(x / 40) + 0.5 * np.cos(y / 25) + 0.3 * c for c in range(3)], axis=-1)
    return (base + 0.2 * rng.standard_normal((h, w, 3))).astype(np.float32)


def _ones(a):
    return np.ones(a.shape[:2], bool)


def test_two_crops_of_one_scene_blend_back_to_it_exactly_and_nan_outside_their_union(rng):
    """Any positive weights: every band of the crops is the scene's band where its support is data, and those
    are the coefficients the blend uses (pipeline.mosaic.blend step 4), so the union is the scene; beyond it, NaN."""
    W, H = 640, 160
    scene = _scene(rng, H + 2 * MARGIN, 560, -MARGIN)
    a, b = scene[:, :400], scene[:, 176:]  # 224 px of overlap
    weights = [rng.uniform(0.1, 1.0, im.shape[:2]).astype(np.float32) for im in (a, b)]
    out = multiband_blend([a, b], weights, [_ones(a), _ones(b)], [(0, -MARGIN), (176, -MARGIN)], (W, H))
    assert out.shape == (H, W, 3) and out.dtype == np.float32
    np.testing.assert_allclose(out[:, :560], scene[MARGIN:MARGIN + H], rtol=0, atol=EXACT)
    assert np.isnan(out[:, 560:]).all()


def test_an_offset_crosses_the_seam_smoothly_while_a_two_pixel_checker_keeps_its_contrast(rng):
    """B = A + 0.3 (log) with complementary winner-take-all weights, the seam at x = 320: the offset lives in
    the lowpass alone and crosses over ~2^(BANDS+1) px (no step > 0.05 between neighbours), while a checker of
    2 px period (all in the finest band) keeps its amplitude away from the seam (and at it)."""
    W, H, seam, amplitude = 640, 96, 320, 0.25
    y, x = np.mgrid[-MARGIN:H + MARGIN, 0:W]
    checker = amplitude * np.where((x + y) % 2 == 0, 1.0, -1.0)[..., None]
    smooth = (1.5 + np.sin(x / 60) + 0.002 * y)[..., None] * np.ones(3)
    scene = (smooth + checker).astype(np.float32)
    a, b = scene[:, :448], scene[:, 192:] + np.float32(0.3)
    wa = np.broadcast_to(np.arange(448) < seam, a.shape[:2]).astype(np.float32)
    wb = np.broadcast_to(np.arange(192, W) >= seam, b.shape[:2]).astype(np.float32)
    out = multiband_blend([a, b], [wa, wb], [_ones(a), _ones(b)], [(0, -MARGIN), (192, -MARGIN)], (W, H))
    inner = (slice(MARGIN, MARGIN + H), slice(None))
    offset = (out - smooth[inner] - checker[inner]).mean(axis=(0, 2))  # the blended offset across the mosaic
    assert np.abs(np.diff(offset)).max() < 0.05
    assert abs(offset[: seam - reach_px()]).max() < EXACT and abs(offset[seam + reach_px():] - 0.3).max() < EXACT
    assert offset[seam - 8] > 0.05 and offset[seam + 8] < 0.25  # a transition, not a step at the seam
    sign = checker[inner][..., 0] / amplitude
    kept = (out - out.mean(axis=0)) * sign[..., None]
    for cols in (slice(0, seam - 64), slice(seam + 64, W), slice(seam - 4, seam + 4)):
        assert kept[:, cols].mean() == pytest.approx(amplitude, rel=0.1)


def test_an_image_with_zero_weight_leaves_the_blend_alone_beyond_the_reach(rng):
    """B (other content) covers x ≥ 100 but weighs 0 left of x = 300: left of 300 − reach_px the blend is A
    to float precision; near 300 B does show (the reach is not an empty promise)."""
    W, H = 640, 128
    a = _scene(rng, H + 2 * MARGIN, W, -MARGIN)
    b = a[:, 100:] + np.float32(1.0) + 0.3 * rng.standard_normal(a[:, 100:].shape).astype(np.float32)
    wb = np.broadcast_to(np.arange(100, W) >= 300, b.shape[:2]).astype(np.float32)
    out = multiband_blend([a, b], [np.ones(a.shape[:2], np.float32), wb], [_ones(a), _ones(b)],
                          [(0, -MARGIN), (100, -MARGIN)], (W, H))
    diff = np.abs(out - a[MARGIN:MARGIN + H]).max(axis=(0, 2))
    assert diff[: 300 - reach_px()].max() < EXACT
    assert diff[300 - reach_px() // 8: 300].max() > 1e-3 and diff[300:].min() > 0.1


def test_where_the_coverage_ends_inside_an_overlap_the_fill_shows_only_near_that_edge(rng):
    """The crops of the first test without their margins: the mosaic's top and bottom cut the overlap, where
    every coefficient within ~6·2^(BANDS−1) px is partly filled (pipeline.mosaic.blend step 4). The scene comes back
    exactly farther in, and the nearest-pixel fill keeps the edge's error small (a fill with 0: 0.5 at
    most, 1 % rms)."""
    W, H = 640, 400
    scene = _scene(rng, H, W)
    a, b = scene[:, :400], scene[:, 176:]
    weights = [rng.uniform(0.1, 1.0, im.shape[:2]).astype(np.float32) for im in (a, b)]
    out = multiband_blend([a, b], weights, [_ones(a), _ones(b)], [(0, 0), (176, 0)], (W, H))
    err = np.abs(out - scene).max(axis=2)
    edge = 6 * 2 ** (BANDS - 1)
    assert err[edge:H - edge].max() < EXACT
    assert err.max() < 0.25 and np.sqrt(np.mean(err**2)) < 0.005


@pytest.mark.parametrize("scale", [1.0, 1e-12])
def test_beyond_the_reach_of_any_positive_weight_the_blend_is_nan(rng, scale):
    """One image, its mask everywhere, its weight positive only left of x = 50 (at any scale: the weights are
    relative): the image there, values up to the lowpass's reach, NaN beyond reach_px."""
    a = _scene(rng, 100, 400)
    w = np.zeros((100, 400), np.float32)
    w[:, :50] = scale
    out = multiband_blend([a], [w], [_ones(a)], [(0, 0)], (400, 100))
    np.testing.assert_allclose(out[:, :50], a[:, :50], rtol=0, atol=EXACT)
    assert np.isfinite(out[:, : 50 + 2 ** (BANDS + 1) - 2]).all()
    assert np.isnan(out[:, 50 + reach_px():]).all()


def test_a_mosaic_of_odd_size_and_images_past_its_edges(rng):
    """W, H not multiples of 2^bands; one image past the top-left corner, one past the bottom-right edge,
    an irregular mask: each is reproduced up to the mosaic's edges, the rest is NaN."""
    W, H = 301, 157
    a = _scene(rng, 120, 200)
    b = _scene(rng, 150, 180)
    mask_b = np.add.outer(np.arange(150), np.arange(180)) > 60  # a diagonal edge
    out = multiband_blend([a, b], [np.ones(a.shape[:2], np.float32), np.ones(b.shape[:2], np.float32)],
                          [_ones(a), mask_b], [(-50, -30), (200, 90)], (W, H), bands=4)
    assert out.shape == (H, W, 3)
    np.testing.assert_allclose(out[:90, :150], a[30:, 50:], rtol=0, atol=EXACT)
    in_b = np.zeros((H, W), bool)
    in_b[90:, 200:] = mask_b[: H - 90, : W - 200]
    np.testing.assert_allclose(out[in_b], b[: H - 90, : W - 200][mask_b[: H - 90, : W - 200]], rtol=0,
                               atol=EXACT)
    covered = in_b.copy()
    covered[:90, :150] = True
    assert np.isnan(out[~covered]).all() and np.isfinite(out[covered]).all()


def test_nothing_fed_is_all_nan_and_bad_input_is_refused():
    blender = MultiBandBlender((70, 50))
    assert np.isnan(blender.result()).all() and blender.result().shape == (50, 70, 3)
    with pytest.raises(ValueError, match="must be"):
        blender.feed(np.zeros((10, 10, 3)), np.ones((10, 9)), np.ones((10, 10), bool), (0, 0))
    with pytest.raises(ValueError, match="≥ 0"):
        blender.feed(np.zeros((10, 10, 3)), -np.ones((10, 10)), np.ones((10, 10), bool), (0, 0))
    assert BANDS == 5 and reach_px() == 124
