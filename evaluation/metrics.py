"""Metrics: how far an estimate is from the truth (pure functions; the truth is an explicit argument).

PSNR, SSIM (Wang et al. 2004), IoU of masks, homography error over a set of points, and the ideal calibrated
camera's affine colour map. The pipeline never imports this module.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometric import apply_homography

__all__ = ["homography_error_px", "psnr_db", "ssim", "iou", "fit_affine_colour",
           "apply_affine_colour", "ideal_camera_dn", "FULL_SCALE_DN"]


def homography_error_px(H_est: np.ndarray, H_true: np.ndarray, points: np.ndarray) -> dict:
    """RMS and max distance (reference pixels) between the estimated and true mappings of ``points``."""
    d = np.linalg.norm(apply_homography(H_est, points) - apply_homography(H_true, points), axis=1)
    return {"rms_px": float(np.sqrt(np.mean(d**2))), "max_px": float(d.max())}


def psnr_db(estimate: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None,
            data_range: float = 255.0) -> float:
    """PSNR of ``estimate`` against ``truth`` over the pixels in ``mask`` (H, W; default all), dB."""
    d = np.asarray(estimate, float) - np.asarray(truth, float)
    if mask is not None:
        d = d[mask]
    mse = float(np.mean(d**2))
    return float("inf") if mse == 0 else float(10 * np.log10(data_range**2 / mse))


def ssim(estimate: np.ndarray, truth: np.ndarray, box: tuple[slice, slice], mask: np.ndarray | None = None,
         data_range: float = 255.0) -> float:
    """Mean SSIM (Wang et al. 2004: Gaussian window σ = 1.5, K1 = 0.01, K2 = 0.03) over the channels, inside
    the rectangle ``box`` (4 px in from its border), or over the pixels of ``mask`` (the box's shape) there."""
    from scipy.ndimage import gaussian_filter  # noqa: PLC0415

    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    values = []
    for c in range(estimate.shape[-1]):
        x, y = np.asarray(estimate[box + (c,)], float), np.asarray(truth[box + (c,)], float)
        mx, my = gaussian_filter(x, 1.5), gaussian_filter(y, 1.5)
        sxx = gaussian_filter(x * x, 1.5) - mx * mx
        syy = gaussian_filter(y * y, 1.5) - my * my
        sxy = gaussian_filter(x * y, 1.5) - mx * my
        s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
        inner = s[4:-4, 4:-4]
        values.append(float(inner.mean() if mask is None else inner[mask[4:-4, 4:-4]].mean()))
    return float(np.mean(values))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    union = np.logical_or(a, b).sum()
    return 1.0 if union == 0 else float(np.logical_and(a, b).sum() / union)


def fit_affine_colour(truth: np.ndarray, estimate: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The ideal calibrated camera: a 3×4 affine map (colour matrix + offset) from ground-truth radiance to
    camera DN, least squares over ``mask`` — linear in radiance, no noise, no mosaic, no vignetting.

    ``truth``/``estimate`` are (N, H, W, 3) stacks; both are smoothed (Gaussian σ = 2 px) before the fit, so
    that Monte Carlo and sensor noise in the regressor do not bias the slope (regression dilution)."""
    from scipy.ndimage import gaussian_filter  # noqa: PLC0415

    x = np.stack([gaussian_filter(np.asarray(truth[..., c], float), (0, 2, 2))[mask] for c in range(3)], 1)
    y = np.stack([gaussian_filter(np.nan_to_num(np.asarray(estimate[..., c], float)), (0, 2, 2))[mask]
                  for c in range(3)], 1)
    A = np.c_[x, np.ones(len(x))]
    return np.linalg.lstsq(A, y, rcond=None)[0].T  # (3, 4): DN = M[:, :3] @ rgb + M[:, 3]


def apply_affine_colour(M: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    return rgb @ M[:, :3].T + M[:, 3]


FULL_SCALE_DN = 255.0  #: the array's 8-bit frames: no camera delivers more, an ideal one included


def ideal_camera_dn(M: np.ndarray, rgb: np.ndarray, exposure_ratio: float = 1.0) -> np.ndarray:
    """What the ideal calibrated camera (:func:`fit_affine_colour`'s ``M``) delivers of radiance ``rgb``: the
    affine map, saturating at 0 and :data:`FULL_SCALE_DN` as every camera does. Unclipped, a highlight
    above full scale (the balloon's speculars, ≈ 18 subject pixels per frame) scores as an error no camera
    can avoid, of a size set by the truth's own render noise there. ``exposure_ratio``: exposed that many
    times longer than ``M`` was fitted at (the signal scales, the offset ``M[:, 3]`` stays)."""
    return np.clip(apply_affine_colour(M * [[exposure_ratio] * 3 + [1.0]], rgb), 0.0, FULL_SCALE_DN)
