"""Depth scored as the HCI 4D light-field benchmark scores it (Honauer et al., ACCV 2016; its toolkit's
``general_metrics``): on disparity, in pixels per camera step,

    d = b · f / Z − b · f / Z0

(b the array's camera step — the median distance between neighbouring cameras — f the reference camera's
focal length in pixels, Z0 the object plane's distance: zero disparity on the object plane; for a grid rig the
benchmark's own definition). Per region:

* **BadPix(t)** — the share of pixels, %, whose disparity is off by more than t (0.01, 0.03, 0.07 px);
* **MSE×100** — 100 × the mean squared disparity error.

Regions: ``all`` (every pixel with a true depth), ``discontinuities`` (within :data:`EDGE_RADIUS_PX` of a true
disparity jump larger than :data:`JUMP_PX`), ``smooth`` (the rest of the surfaces) and ``textured`` (smooth
pixels whose reference image varies: local standard deviation above :data:`TEXTURE_DN`). A pixel a method
leaves unknown (NaN) counts as bad, with its error left out of MSE, and the share it leaves is reported.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BADPIX_PX", "disparity_px", "regions", "score_depth"]

BADPIX_PX = (0.01, 0.03, 0.07)  #: the benchmark's BadPix thresholds, px per camera step (Honauer et al. 2016)
JUMP_PX = 0.25  #: a true disparity step this large between neighbouring pixels is a discontinuity, px
EDGE_RADIUS_PX = 2  #: pixels this close to a discontinuity are in its region
TEXTURE_DN = 4.0  #: local (7×7) standard deviation of the reference image's luminance above which it is textured


def disparity_px(depth_m: np.ndarray, baseline_m: float, focal_px: float, z0_m: float) -> np.ndarray:
    """Disparity of z-depth ``depth_m`` (NaN where it is not a positive finite depth), px per camera step."""
    z = np.asarray(depth_m, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = baseline_m * focal_px / z - baseline_m * focal_px / z0_m
    return np.where(np.isfinite(z) & (z > 0), d, np.nan)


def regions(true_disparity: np.ndarray, reference_luma: np.ndarray) -> dict[str, np.ndarray]:
    """The scoring regions (boolean (H, W) masks) of a true disparity map and the reference image."""
    import cv2  # noqa: PLC0415

    known = np.isfinite(true_disparity)
    d = np.where(known, true_disparity, 0.0)
    jump = np.zeros_like(known)
    for axis in (0, 1):
        step = np.abs(np.diff(d, axis=axis)) > JUMP_PX
        both = np.diff(known.astype(np.int8), axis=axis) == 0
        pad = [(0, 0), (0, 0)]
        pad[axis] = (0, 1)
        jump |= np.pad(step & both, pad) | np.pad(step & both, [(p[1], p[0]) for p in pad])
    size = 2 * EDGE_RADIUS_PX + 1
    near_edge = cv2.dilate(jump.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)
    luma = np.asarray(reference_luma, np.float32)
    mean = cv2.blur(luma, (7, 7))
    std = np.sqrt(np.maximum(cv2.blur(luma * luma, (7, 7)) - mean * mean, 0))
    smooth = known & ~near_edge
    return {"all": known, "discontinuities": known & near_edge, "smooth": smooth,
            "textured": smooth & (std > TEXTURE_DN)}


def score_depth(estimate_disparity: np.ndarray, true_disparity: np.ndarray, masks: dict[str, np.ndarray]) -> dict:
    """Per region: its pixels, BadPix at each threshold (%), MSE×100 and the share left unknown (%)."""
    err = np.abs(np.asarray(estimate_disparity, np.float64) - true_disparity)
    out = {}
    for name, mask in masks.items():
        n = int(mask.sum())
        e = err[mask]
        known = np.isfinite(e)
        out[name] = {"pixels": n,
                     **{f"badpix_{t:g}": float(100 * np.mean(~known | (e > t))) if n else float("nan")
                        for t in BADPIX_PX},
                     "mse_x100": float(100 * np.mean(e[known] ** 2)) if known.any() else float("nan"),
                     "unknown_percent": float(100 * np.mean(~known)) if n else float("nan")}
    return out
