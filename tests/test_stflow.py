"""The multibaseline spatiotemporal flow of a virtual view's four sources (SIG05 §5.2), on analytic scenes.

A scene is two textured layers in the virtual view's coordinates: a background plane and a foreground disc
in front of it, each with its own parallax d (px per camera spacing) and motion (u, v) (px per time step).
Every view is rendered exactly: source k's pixel q shows the front-most layer whose point p satisfies
q = p + d·o_k + (u, v)·τ_k(p), with τ_k(p) = τ_k + ρ_k·row(p) for rolling shutters.
"""

import numpy as np
import pytest

from pipeline.viewinterp.stflow import (
    Flow,
    FlowParams,
    displacement,
    interpolate_view,
    spatiotemporal_flow,
    warp,
)

H, W = 96, 128
CENTRE, RADIUS = (72.0, 46.0), 26.0
#: the sources' (x, y, t) relative to the virtual view: a tetrahedron enclosing it, spanning 3-D
SOURCES = np.array([(0.5, 0.4, -0.6), (-0.5, 0.4, 0.5), (0.4, -0.6, 0.3), (-0.5, -0.5, -0.4)])
OFFSETS, TAUS = SOURCES[:, :2], SOURCES[:, 2]
STATIC = ((-1.0, 0.0, 0.0), (3.0, 0.0, 0.0))  # (d, u, v) of the background and of the disc
MOVING = ((-0.5, 0.0, 0.0), (3.0, 2.0, -1.0))


def _texture(rng, n=12):
    """A smooth random colour texture f(x, y) → (..., 3), about 0..1: sums of sinusoids, 8–40 px waves."""
    angle, wave, phase = rng.uniform(0, np.pi, (3, n)), rng.uniform(8, 40, (3, n)), rng.uniform(0, 2 * np.pi, (3, n))
    kx, ky = 2 * np.pi * np.cos(angle) / wave, 2 * np.pi * np.sin(angle) / wave

    def f(x, y):
        s = np.sin(x[..., None, None] * kx + y[..., None, None] * ky + phase).sum(-1)
        return 0.5 + 0.2 * s / np.sqrt(n / 2)

    return f


def _render(textures, layers, offset, tau, rho=0.0):
    """The view at ``offset`` (camera spacings) and ``tau`` (time steps, + ρ per row) from the virtual view."""
    qy, qx = np.mgrid[0:H, 0:W].astype(float)
    points = []
    for d, u, v in layers:  # p solving q = p + d·o + (u, v)·(τ + ρ·p_y)
        py = (qy - d * offset[1] - v * tau) / (1 + v * rho)
        points.append((qx - d * offset[0] - u * (tau + rho * py), py))
    (bx, by), (fx, fy) = points
    disc = np.hypot(fx - CENTRE[0], fy - CENTRE[1]) <= RADIUS
    return np.where(disc[..., None], textures[1](fx, fy), textures[0](bx, by)).astype(np.float32)


def _scene(layers, rho=0.0, seed=1, noise=0.005):
    """Sources (with noise), their taus, the virtual view and the true (d, u, v) maps; ``rho``: the sources'
    rolling-shutter time steps per row, one for all or one each."""
    rng = np.random.default_rng(seed)
    textures = (_texture(rng), _texture(rng))
    rhos = np.broadcast_to(rho, len(TAUS))
    images = [_render(textures, layers, o, t, r) + np.float32(noise) * rng.standard_normal((H, W, 3), np.float32)
              for o, t, r in zip(OFFSETS, TAUS, rhos, strict=True)]
    rows = np.arange(H, dtype=np.float32)[:, None] * np.ones((1, W), np.float32)
    taus = [t + r * rows for t, r in zip(TAUS, rhos, strict=True)] if np.any(rhos) else list(TAUS)
    virtual = _render(textures, layers, (0.0, 0.0), 0.0)
    yy, xx = np.mgrid[0:H, 0:W]
    disc = np.hypot(xx - CENTRE[0], yy - CENTRE[1]) <= RADIUS
    truth = [np.where(disc, fg, bg) for bg, fg in zip(*layers, strict=True)]
    return images, taus, virtual, truth


def _regions(margin=6):
    """Inside the disc, and the background, both ≥ ``margin`` px from the disc's edge and 8 from the border."""
    yy, xx = np.mgrid[0:H, 0:W]
    r = np.hypot(xx - CENTRE[0], yy - CENTRE[1])
    inner = (xx >= 8) & (xx < W - 8) & (yy >= 8) & (yy < H - 8)
    return r < RADIUS - margin, inner & (r > RADIUS + margin)


def _weights():
    """The virtual view's barycentric weights in the sources' tetrahedron."""
    w = np.linalg.solve(np.vstack([SOURCES.T, np.ones(4)]), [0.0, 0.0, 0.0, 1.0])
    assert (w > 0).all()
    return w


def _rms(a, b, mask):
    return float(np.sqrt(np.mean((a - b)[mask] ** 2)))


def test_displacement_and_warp_are_exact_for_an_integer_shift_of_a_ramp():
    flow = Flow(*(np.full((6, 8), value, np.float32) for value in (2.0, 1.0, 0.0)))
    disp = displacement(flow, np.array([1.0, -0.5]), 2.0)  # δ = 2·(1, −0.5) + (1, 0)·2 = (4, −1)
    assert disp.shape == (6, 8, 2) and disp.dtype == np.float32 and np.all(disp == [4.0, -1.0])
    assert np.array_equal(displacement(flow, np.array([1.0, -0.5]), np.full((6, 8), 2.0)), disp)
    yy, xx = np.mgrid[0:6, 0:8].astype(np.float32)
    ramp = 3 * xx + 5 * yy
    warped, valid = warp(ramp, disp)
    assert warped.shape == (6, 8) and valid.shape == (6, 8)
    assert np.array_equal(valid, (xx < 4) & (yy >= 1))  # sampled at x + 4 ≤ 7, y − 1 ≥ 0
    assert np.allclose(warped[valid], (ramp + 12 - 5)[valid], atol=1e-5)
    colour, _ = warp(np.stack([ramp, -ramp], axis=-1), disp)
    assert colour.shape == (6, 8, 2) and np.allclose(colour[valid, 1], -(ramp + 7)[valid], atol=1e-5)
    _, half = warp(ramp, np.full((6, 8, 2), 0.5, np.float32))  # half a pixel past the last centre is inside
    assert half.all()


# with one readout speed for all, the rows' times cancel in every pair: only the warp to the view sees them
@pytest.mark.parametrize(("layers", "rho"), [(STATIC, 0.0), (MOVING, 0.0), (MOVING, (0.012, 0.004, -0.006, 0.01))],
                         ids=["parallax", "parallax+motion", "rolling-shutters"])
def test_the_flow_recovers_depth_and_motion_of_both_layers(layers, rho):
    images, taus, _, truth = _scene(layers, rho)
    flow = spatiotemporal_flow(images, OFFSETS, taus)
    assert all(a.shape == (H, W) and a.dtype == np.float32 for a in (flow.d, flow.u, flow.v))
    for region in _regions():
        for estimate, true in zip((flow.d, flow.u, flow.v), truth, strict=True):
            error = np.abs(estimate - true)[region]
            assert np.median(error) < 0.05 and np.percentile(error, 90) < 0.15, (np.median(error), error.max())


@pytest.mark.parametrize("rho", [0.0, 0.012], ids=["global-shutter", "rolling-shutter"])
def test_the_interpolated_view_matches_the_rendered_one_where_nothing_is_occluded(rho):
    images, taus, virtual, truth = _scene(MOVING, rho)
    flow = spatiotemporal_flow(images, OFFSETS, taus)
    weights = _weights()
    flowed, wsum = interpolate_view(images, OFFSETS, taus, weights, flow)
    plain, _ = interpolate_view(images, OFFSETS, taus, weights, None)
    ideal, _ = interpolate_view(images, OFFSETS, taus, weights, Flow(*(t.astype(np.float32) for t in truth)))
    assert flowed.shape == (H, W, 3) and flowed.dtype == np.float32 and wsum.shape == (H, W)
    inner, outer = _regions()
    unoccluded = inner | outer
    assert _rms(flowed, virtual, unoccluded) < 0.01
    assert _rms(flowed, virtual, unoccluded) < _rms(plain, virtual, unoccluded) / 3
    # near the disc's edge the sources see different layers; blending without occlusion reasoning ghosts
    # there even with the true flow (SIG05: "we currently do not reason about occlusions")
    body = np.zeros((H, W), bool)
    body[6:-6, 6:-6] = True
    assert _rms(flowed, virtual, body) < 1.2 * _rms(ideal, virtual, body)
    assert _rms(flowed, virtual, body) < 0.6 * _rms(plain, virtual, body)
    assert np.allclose(wsum[body], 1.0, atol=1e-6)


def test_masked_out_source_data_is_ignored():
    images, taus, _, truth = _scene(MOVING, seed=2)
    rng = np.random.default_rng(3)
    masks = [np.ones((H, W), bool) for _ in images]
    masks[1][30:60, 60:90] = False  # overlapping holes in sources 1 and 2 (inside the disc), full of garbage:
    masks[2][34:64, 56:86] = False  # unmasked, the robust data term alone would not cope (0.45 px error)
    for k in (1, 2):
        images[k][~masks[k]] = rng.uniform(0, 1, (int((~masks[k]).sum()), 3))
    images[3][10:30, 10:40] = np.nan  # and a hole in source 3 (background), unmasked: not finite is no data
    flow = spatiotemporal_flow(images, OFFSETS, taus, valid=masks)
    both, nan = (slice(40, 54), slice(66, 80)), (slice(16, 24), slice(16, 34))  # as the virtual view sees them
    inner, outer = _regions()
    assert inner[both].all() and outer[nan].all()
    for estimate, true in zip((flow.d, flow.u, flow.v), truth, strict=True):
        assert np.all(np.isfinite(estimate))
        assert np.median(np.abs(estimate - true)[both]) < 0.05 and np.median(np.abs(estimate - true)[nan]) < 0.05
    weights = _weights()
    image, wsum = interpolate_view(images, OFFSETS, taus, weights, flow, valid=masks)
    assert np.isfinite(image).all()
    assert np.allclose(wsum[both], weights[0] + weights[3], atol=1e-6)
    assert np.allclose(wsum[nan], 1 - weights[3], atol=1e-6)


def test_samples_outside_a_source_do_not_count_in_the_view():
    rng = np.random.default_rng(6)
    images = [rng.uniform(0, 1, (10, 12, 2)).astype(np.float32) for _ in range(3)]
    offsets = np.array([(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0)])
    flow = Flow(*(np.full((10, 12), value, np.float32) for value in (2.0, 0.0, 0.0)))  # δ = 2·o_k
    image, wsum = interpolate_view(images, offsets, [0.0] * 3, np.array([0.5, 0.3, 0.2]), flow)
    expected = np.zeros((10, 12))
    expected[:, :-2] += 0.5  # source 0 is sampled 2 px to the right, source 1 2 px to the left, source 2 below
    expected[:, 2:] += 0.3
    expected[:-2] += 0.2
    assert np.allclose(wsum, expected, atol=1e-6)
    i0, i1, i2 = images
    assert np.allclose(image[:8, 2:10], 0.5 * i0[:8, 4:] + 0.3 * i1[:8, :8] + 0.2 * i2[2:, 2:10], atol=1e-5)
    assert np.allclose(image[8:, 2:10], (0.5 * i0[8:, 4:] + 0.3 * i1[8:, :8]) / 0.8, atol=1e-5)


def test_the_flow_does_not_depend_on_the_images_scale():
    images, taus, _, _ = _scene(MOVING, seed=4)
    params = FlowParams(levels=2, warps=2)
    unit = spatiotemporal_flow([im[::2, ::2] for im in images], OFFSETS, taus, params)
    dn = spatiotemporal_flow([4000 * im[::2, ::2] + 60 for im in images], OFFSETS, taus, params)
    for a, b in zip((unit.d, unit.u, unit.v), (dn.d, dn.u, dn.v), strict=True):
        assert np.abs(a - b).max() < 0.02


def test_without_flow_the_view_is_the_renormalised_barycentric_blend():
    rng = np.random.default_rng(5)
    images = [rng.uniform(0, 1, (10, 12)).astype(np.float32) for _ in range(3)]
    masks = [np.ones((10, 12), bool) for _ in range(3)]
    masks[0][:5] = False
    masks[1][:, :6] = masks[2][:, :6] = False
    weights = np.array([0.5, 0.3, 0.2])
    image, wsum = interpolate_view(images, OFFSETS[:3], TAUS[:3], weights, None, valid=masks)
    assert image.shape == (10, 12)
    assert np.allclose(image[5:, 6:], (0.5 * images[0] + 0.3 * images[1] + 0.2 * images[2])[5:, 6:], atol=1e-6)
    assert np.allclose(image[:5, 6:], ((0.3 * images[1] + 0.2 * images[2]) / 0.5)[:5, 6:], atol=1e-6)
    assert np.allclose(image[5:, :6], images[0][5:, :6]) and np.all(image[:5, :6] == 0)
    assert np.allclose(wsum[:5, :6], 0) and np.allclose(wsum[5:, :6], 0.5) and np.allclose(wsum[5:, 6:], 1)


def test_bad_input_is_refused_in_one_line():
    images = [np.zeros((8, 10, 3), np.float32)] * 4
    with pytest.raises(ValueError, match="at least two source images.*not 1"):
        spatiotemporal_flow(images[:1], OFFSETS[:1], TAUS[:1])
    with pytest.raises(ValueError, match="share one"):
        spatiotemporal_flow([*images[:3], np.zeros((8, 11, 3))], OFFSETS, TAUS)
    with pytest.raises(ValueError, match="offsets must be"):
        spatiotemporal_flow(images, OFFSETS[:3], TAUS)
    with pytest.raises(ValueError, match="taus must be"):
        spatiotemporal_flow(images, OFFSETS, [*TAUS[:3], np.zeros((8, 9))])
    with pytest.raises(ValueError, match="taus must be"):
        spatiotemporal_flow(images, OFFSETS, TAUS[:3])
    with pytest.raises(ValueError, match="valid must be"):
        spatiotemporal_flow(images, OFFSETS, TAUS, valid=[np.ones((8, 9), bool)] * 4)
    with pytest.raises(ValueError, match="weights must be"):
        interpolate_view(images, OFFSETS, TAUS, np.ones(3) / 3, None)
    with pytest.raises(ValueError, match="warps must be"):
        FlowParams(warps=0)
    with pytest.raises(ValueError, match="share"):
        warp(np.zeros((8, 10)), np.zeros((8, 9, 2), np.float32))
