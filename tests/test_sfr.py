"""The slanted-edge SFR against the analytic answer: an ideal step, blurred by a Gaussian of known σ and
averaged over 1-px pixels, has the MTF |sinc f|·exp(-2π²σ²f²) across the edge.

The edge is rendered at 16× supersampling with the blur done analytically (the Gaussian-blurred step is
Φ(d/σ), d the signed distance from the edge line), then box-averaged to pixels: the same image as
``gaussian_filter`` on the supersampled step would give, without its boundary effects at the ROI's sides.
"""

from functools import cache

import numpy as np
import pytest
from scipy.special import ndtr

from pipeline.mosaic.sfr import edge_sfr, effective_pixels, gaussian_sigma_px, mtf_frequency

SUPERSAMPLE = 16  #: sub-samples per pixel side in the rendering
SIZE_PX = 64  #: the ROI's side
ANGLE_DEG = 5.0  #: the edge's slant from vertical (ISO 12233 suggests about 5°)
LO, HI = 0.2, 0.8  #: linear intensities either side of the edge
SFR_TOL = 0.03  #: |measured - analytic| SFR for f ≤ 0.5 cycle/px
SIGMA_TOL = 0.10  #: relative, σ of the fitted Gaussian against the optics' σ
SYSTEM_SIGMA_TOL = 0.05  #: relative, against the system's σ (optics ⊕ pixel box, √(σ² + 1/12))
NOISE_MTF50_TOL = 0.05  #: relative change of MTF50 under 1 % noise
PIXEL_BOX_SIGMA_PX = np.sqrt(1 / 12)  #: σ of a 1-px box


@cache
def slanted_edge(sigma_px: float, angle_deg: float = ANGLE_DEG, centre_px: float = SIZE_PX / 2) -> np.ndarray:
    """(SIZE_PX, SIZE_PX) pixels of a step through (``centre_px``, the middle row), dark left, bright
    right."""
    c = (np.arange(SIZE_PX * SUPERSAMPLE) + 0.5) / SUPERSAMPLE
    x, y = np.meshgrid(c, c)
    t = np.radians(angle_deg)
    d = (x - centre_px) * np.cos(t) - (y - SIZE_PX / 2) * np.sin(t)
    e = (d > 0).astype(float) if sigma_px == 0 else ndtr(d / sigma_px)
    img = LO + (HI - LO) * e
    img = img.reshape(SIZE_PX, SUPERSAMPLE, SIZE_PX, SUPERSAMPLE).mean(axis=(1, 3))
    img.setflags(write=False)
    return img


def analytic_mtf(f: np.ndarray, sigma_px: float) -> np.ndarray:
    return np.abs(np.sinc(f)) * np.exp(-2 * np.pi**2 * sigma_px**2 * f**2)


@pytest.mark.parametrize("sigma_px", [0.0, 1.0, 1.5])
def test_sfr_matches_pixel_box_times_gaussian(sigma_px):
    f, s = edge_sfr(slanted_edge(sigma_px))
    assert f[0] == 0 and s[0] == pytest.approx(1.0)
    assert f[-1] <= 1.0 and f[-1] > 0.95  # past Nyquist, thanks to the 4× ESF
    m = f <= 0.5
    assert np.max(np.abs(s[m] - analytic_mtf(f[m], sigma_px))) < SFR_TOL


@pytest.mark.parametrize("angle_deg", [-15.0, 12.0])
def test_other_slants_and_directions(angle_deg):
    f, s = edge_sfr(slanted_edge(1.0, angle_deg))
    m = f <= 0.5
    assert np.max(np.abs(s[m] - analytic_mtf(f[m], 1.0))) < SFR_TOL


@pytest.mark.parametrize("sigma_px", [1.0, 1.5])
def test_gaussian_sigma_recovered(sigma_px):
    fitted = gaussian_sigma_px(*edge_sfr(slanted_edge(sigma_px)))
    assert fitted == pytest.approx(sigma_px, rel=SIGMA_TOL)
    assert fitted == pytest.approx(np.hypot(sigma_px, PIXEL_BOX_SIGMA_PX), rel=SYSTEM_SIGMA_TOL)


def test_sharper_edge_has_higher_mtf50_and_more_effective_pixels():
    sharp, blurry = edge_sfr(slanted_edge(0.5)), edge_sfr(slanted_edge(1.1))
    assert mtf_frequency(*sharp, 0.5) > mtf_frequency(*blurry, 0.5) + 0.05
    # MTF50 of a Gaussian ⊗ box: about 0.165 cycle/px at σ = 1.1
    assert mtf_frequency(*blurry, 0.5) == pytest.approx(0.165, abs=0.01)
    n_blurry, n_sharp = effective_pixels(*blurry, 640), effective_pixels(*sharp, 640)
    assert 330 < n_blurry < 450  # SIG05 §4.1's "about 400 pixels horizontally, not 640"
    assert n_blurry < n_sharp <= 640


def test_polarity_and_mirror_give_the_same_sfr():
    f, s = edge_sfr(slanted_edge(1.0))
    for roi in (LO + HI - slanted_edge(1.0), slanted_edge(1.0)[:, ::-1]):
        f2, s2 = edge_sfr(roi)
        np.testing.assert_allclose(f2, f, atol=1e-12)
        np.testing.assert_allclose(s2, s, atol=1e-6)


def test_one_percent_noise_moves_mtf50_little():
    clean = mtf_frequency(*edge_sfr(slanted_edge(1.0)), 0.5)
    rng = np.random.default_rng(2024)
    for _ in range(3):
        noisy = slanted_edge(1.0) + rng.normal(0.0, 0.01 * (HI - LO), (SIZE_PX, SIZE_PX))
        assert mtf_frequency(*edge_sfr(noisy), 0.5) == pytest.approx(clean, rel=NOISE_MTF50_TOL)


def test_mtf_frequency_interpolates_and_saturates():
    f = np.linspace(0, 1, 11)
    s = 1 - f  # falls to 0.5 at f = 0.5, to 0.25 at 0.75
    assert mtf_frequency(f, s, 0.5) == pytest.approx(0.5)
    assert mtf_frequency(f, s, 0.25) == pytest.approx(0.75)
    assert mtf_frequency(f, np.ones_like(f), 0.1) == 1.0


def test_gaussian_sigma_exact_on_a_gaussian_mtf():
    f = np.linspace(0, 1, 65)
    assert gaussian_sigma_px(f, np.exp(-2 * np.pi**2 * 0.8**2 * f**2)) == pytest.approx(0.8, rel=1e-9)


@pytest.mark.parametrize("roi", [
    np.full((SIZE_PX, SIZE_PX), 0.5),  # flat
    0.5 + np.random.default_rng(0).normal(0, 0.01, (SIZE_PX, SIZE_PX)),  # flat, noisy
    np.full((SIZE_PX, SIZE_PX), 0.5) + 0.001 * (np.arange(SIZE_PX) > SIZE_PX / 2),  # 0.1 % step
    slanted_edge(1.0)[:6],  # too few rows
    slanted_edge(1.0).T,  # a near-horizontal edge
])
def test_no_usable_edge_raises(roi):
    with pytest.raises(ValueError, match="no usable edge"):
        edge_sfr(roi)


def test_edge_leaving_the_roi_raises():
    roi = slanted_edge(1.0, 20.0, centre_px=10.0)  # runs from x ≈ -1.6 to 21.6 px
    with pytest.raises(ValueError, match="outside the ROI"):
        edge_sfr(roi)
    edge_sfr(slanted_edge(1.0, 20.0, centre_px=16.0))  # from x ≈ 4.4 to 27.6: fine
