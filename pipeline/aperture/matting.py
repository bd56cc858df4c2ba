"""Matted synthetic aperture photography (SIG05 §6.1): shape the aperture per pixel to the rays that reach
the hidden subject.

Over about a second of video the occluder (leaves) stands still while the subject behind it moves, so in
each camera a pixel that sees the subject varies in time and a pixel that sees a leaf varies only by the
sensor's noise. :func:`temporal_mattes` marks, per camera, the pixels whose temporal variance exceeds what
the noise alone gives at their brightness:

* the noise is measured from the frames themselves — per camera, a photon transfer line var = a + b·mean
  through a low percentile of the temporal variance in bins of brightness (:func:`noise_curve`: moving
  pixels only raise a bin's variance; no sensor truth is read);
* a pixel is **moving** where its variance is more than ``factor`` (default 6) times that expected noise
  variance: with N frames a noise-only variance has a relative spread of √(2/(N−1)) (0.26 at 30 frames), so
  6× lies about 19 spreads above it;
* the matte is opened by a 3×3 square: what moves is a surface, not a lone pixel or a one-pixel line; and its
  connected regions smaller than :data:`MIN_REGION_SHARE` of the frame are dropped: the specks a trembling
  leaf's edge or a mixed leaf–subject pixel leaves, which the matted aperture would otherwise spread as
  confetti over the picture (measured on the foliage through a 2×3 grid: 22 of the reference camera's 32
  regions, precision 0.643 → 0.669 against its true matte, recall 0.982 → 0.979);
* the variance is taken over every frame of the capture (``window=None``: the paper's "each second of input
  video", so a subject's matte covers its whole sweep over the second), or over ``2·window + 1`` frames
  centred on one frame (shifted inwards at the capture's ends), so that it follows the subject in time. A
  shorter window sweeps less but loses the subject wherever it pauses (a swaying figure at its turning
  points moves < 1 px over several frames): ``camarray sap`` measures both against the true matte.

:func:`matted_refocus` then combines, for one frame, Σ_k warp(m_k·I_k) / Σ_k warp(m_k): every camera
contributes only where its ray passed between the leaves (pixels no camera matted stay black, as in the
paper's fig. 11c).
"""

from __future__ import annotations

import numpy as np

from common.errors import SensorError
from pipeline.aperture.refocus import FocalPlane, refocus_homographies, warp_views
from pipeline.calibration.file import Calibration

__all__ = ["temporal_mattes", "matted_refocus", "MATTE_FACTOR", "noise_curve", "window_frames", "MIN_WINDOW_FRAMES",
           "MIN_REGION_SHARE"]

MATTE_FACTOR = 6.0  #: moving where the temporal variance exceeds this many times the noise's
BINS = 32  #: brightness bins of the measured noise curve
MIN_REGION_SHARE = 5e-4  #: a matte's regions below this share of the frame are dropped (40 px at 320×240; ours)
MIN_WINDOW_FRAMES = 5  #: fewer frames give a noise-only variance a relative spread over 0.7 (√(2/(N−1))): a 6× test
#: would no longer lie many spreads above the noise


def noise_curve(mean: np.ndarray, variance: np.ndarray, frames: int, bins: int = BINS) -> np.ndarray:
    """The noise variance expected at each pixel's mean brightness, var = a + b·mean (shot noise grows
    linearly with the signal, read noise is the floor): in equal-count brightness bins, the 20th percentile
    of the variance (robust to moving pixels, which only raise it), divided by where that percentile lies
    for pure noise (χ² with ``frames`` − 1 degrees of freedom), then a straight line through the bins, refitted
    without the bins more than twice above it (a bin that moving pixels dominate)."""
    from scipy.stats import chi2  # noqa: PLC0415

    m, v = mean.ravel(), variance.ravel()
    edges = np.quantile(m, np.linspace(0, 1, bins + 1))
    q = chi2.ppf(0.2, frames - 1) / (frames - 1)
    x, y = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (m >= lo) & (m <= hi)
        if inside.sum() >= 10:
            x.append(float(np.median(m[inside])))
            y.append(float(np.quantile(v[inside], 0.2)) / q)
    x, y = np.array(x), np.array(y)
    keep = np.ones(len(x), bool)
    for _ in range(3):
        b, a = np.polyfit(x[keep], y[keep], 1) if keep.sum() >= 2 else (0.0, float(np.median(y)))
        line = a + b * x
        keep = y <= 2 * np.maximum(line, 1e-12)
    return np.maximum(a + b * mean, float(np.min(y[keep])) if keep.any() else 1e-12)


def window_frames(frames: int, at: int | None, window: int | None) -> slice:
    """The frames a matte's variance is taken over: all ``frames`` (``window`` None), or the ``2·window + 1``
    centred on frame ``at``, shifted inwards where they would run past the capture's first or last frame."""
    if window is None:
        return slice(0, frames)
    n = 2 * window + 1
    if window < 0 or n < MIN_WINDOW_FRAMES or n > frames:
        raise SensorError(f"a matte window of ±{window} frames needs {MIN_WINDOW_FRAMES}..{frames} frames in all "
                          f"(the capture has {frames}); give --matte-window {(MIN_WINDOW_FRAMES - 1) // 2}.."
                          f"{(frames - 1) // 2}, or 0 for every frame")
    if at is None or not 0 <= at < frames:
        raise SensorError(f"a windowed matte needs the frame it is centred on (0..{frames - 1}), not {at}")
    start = min(max(at - window, 0), frames - n)
    return slice(start, start + n)


def temporal_mattes(frames: dict[int, np.ndarray], factor: float = MATTE_FACTOR, at: int | None = None,
                    window: int | None = None) -> dict[int, np.ndarray]:
    """Per camera, (H, W) float mattes (1 moving, 0 still) from its (T, H, W, 3) colour-corrected frames,
    over all of them or over ±``window`` frames around frame ``at`` (:func:`window_frames`); opened by a 3×3
    square, so that lone pixels and one-pixel lines (noise; the renderer's noise along the edges of still
    leaves) do not pass, and rid of regions under :data:`MIN_REGION_SHARE` of the frame (leaf specks)."""
    import cv2  # noqa: PLC0415

    out = {}
    for k, stack in frames.items():
        s = np.asarray(stack, np.float64).mean(-1)  # (T, H, W) brightness
        s = s[window_frames(len(s), at, window)]
        mean, var = s.mean(0), s.var(0, ddof=1)
        moving = (var > factor * noise_curve(mean, var, len(s))).astype(np.uint8)
        opened = cv2.morphologyEx(moving, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
        big = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= MIN_REGION_SHARE * opened.size)
        out[k] = np.isin(labels, big[big > 0]).astype(np.float32)  # (label 0: the still background)
    return out


def matted_refocus(images: dict[int, np.ndarray], mattes: dict[int, np.ndarray], cal: Calibration,
                   plane: FocalPlane) -> tuple[np.ndarray, np.ndarray]:
    """Σ warp(m·I) / Σ warp(m) on ``plane`` for one frame per camera, and the weight Σ warp(m) (NaN where it
    is 0: no camera's matted ray reaches the pixel)."""
    h, w = next(iter(images.values())).shape[:2]
    H = refocus_homographies(cal, plane, (w, h))
    keys = sorted(k for k in images if k in H and k in mattes)
    weighted = {k: np.concatenate([images[k] * mattes[k][..., None], mattes[k][..., None]], -1) for k in keys}
    views, valid = warp_views(weighted, H, (w, h))  # m·I and m warped together: (K, H, W, 4)
    summed = np.where(valid[..., None], views, 0).sum(0)
    num, den = summed[..., :3], summed[..., 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        image = np.where(den[..., None] > 1e-6, num / den[..., None], np.nan)
    return image.astype(np.float32), den.astype(np.float32)
