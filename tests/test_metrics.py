"""The metrics every ordering rests on, against values worked out by hand (issue 24: known-value tests)."""

import numpy as np
import pytest

from evaluation.metrics import fit_affine_colour, iou, psnr_db, ssim


def test_psnr_of_a_known_error():
    truth = np.zeros((4, 4, 3))
    # every pixel 5.1 DN off: MSE 26.01, PSNR = 10·log10(255² / 26.01) = 20·log10(50) = 33.979 dB
    assert psnr_db(truth + 5.1, truth) == pytest.approx(20 * np.log10(50), abs=1e-9)
    assert psnr_db(truth, truth) == float("inf")
    est = truth.copy()
    est[0, 0] = 255.0  # one pixel of 16 wrong by full scale in all channels: MSE 255²/16, PSNR 10·log10(16)
    assert psnr_db(est, truth) == pytest.approx(10 * np.log10(16), abs=1e-9)
    mask = np.zeros((4, 4), bool)
    mask[2:, 2:] = True  # that pixel outside the mask: no error inside it
    assert psnr_db(est, truth, mask) == float("inf")
    assert psnr_db(truth + 0.5, truth, data_range=1.0) == pytest.approx(10 * np.log10(4), abs=1e-9)


def test_ssim_of_identical_constant_and_contrast_changed_images():
    rng = np.random.default_rng(3)
    img = rng.uniform(0, 255, (40, 40, 3))
    box = (slice(0, 40), slice(0, 40))
    assert ssim(img, img, box) == pytest.approx(1.0, abs=1e-12)
    # two flat images: SSIM's luminance term alone, (2·μx·μy + c1) / (μx² + μy² + c1), c1 = (0.01·255)²
    a, b = np.full((40, 40, 3), 100.0), np.full((40, 40, 3), 50.0)
    c1 = (0.01 * 255) ** 2
    assert ssim(a, b, box) == pytest.approx((2 * 100 * 50 + c1) / (100**2 + 50**2 + c1), rel=1e-9)
    # negated contrast about the mean: the structure term turns negative
    assert ssim(255 - img, img, box) < 0
    # a mask selects pixels: identical inside it
    noisy = img.copy()
    noisy[:, :20] += rng.normal(0, 30, (40, 20, 3))
    mask = np.zeros((40, 40), bool)
    mask[:, 30:] = True  # well clear of the noisy half (the window's 3σ reach is 4.5 px)
    assert ssim(noisy, img, box, mask) == pytest.approx(1.0, abs=1e-6)
    assert ssim(noisy, img, box) < 0.99 * ssim(noisy, img, box, mask)  # the noisy half counts without the mask


def test_iou_of_known_masks():
    a = np.zeros((10, 10), bool)
    b = np.zeros((10, 10), bool)
    assert iou(a, b) == 1.0  # both empty
    a[:, :6] = True  # 60 pixels
    b[:, 4:] = True  # 60 pixels, 20 shared, 100 in the union
    assert iou(a, b) == pytest.approx(0.2)
    assert iou(a, a) == 1.0 and iou(a, ~a) == 0.0


def test_fit_affine_colour_recovers_a_known_colour_map():
    rng = np.random.default_rng(5)
    M = np.array([[1.8, 0.2, -0.1, 12.0], [0.1, 2.1, 0.05, 9.0], [-0.2, 0.3, 1.6, 15.0]])
    # smooth radiance (the fit smooths by 2 px first): a few patches with gradients, two frames
    yy, xx = np.mgrid[0:48, 0:64] / 64.0
    truth = np.stack([np.stack([40 + 60 * xx, 80 - 30 * yy, 50 + 20 * xx * yy], -1),
                      np.stack([90 - 40 * yy, 30 + 50 * xx, 70 + 10 * yy], -1)])
    dn = truth @ M[:, :3].T + M[:, 3]
    mask = np.ones(truth.shape[:3], bool)
    np.testing.assert_allclose(fit_affine_colour(truth, dn, mask), M, atol=1e-6)
    # zero-mean noise on the estimate does not bias it
    noisy = dn + rng.normal(0, 2.0, dn.shape)
    fit = fit_affine_colour(truth, noisy, mask)
    np.testing.assert_allclose(fit[:, :3], M[:, :3], atol=0.02)  # slopes to 1 % of the gain
    np.testing.assert_allclose(fit[:, 3], M[:, 3], atol=0.5)  # offsets to half a DN
