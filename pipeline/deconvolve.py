"""Overlapped exposures and temporal deconvolution (CVPR04 §6, figure 11).

With exposures longer than 1/h the staggered cameras' windows overlap: more light per frame, but each sample
is a box average over several high-speed frame times. The boxes are known (trigger, exposure), so the
high-speed frames follow from a linear system. After retiming, every pixel's k-th sample (in time order)
starts k/h after its first one, so in each pixel's own time base the system is the same for all pixels:

    y_k = (1/E) ∫_{k/h}^{k/h+E} x(t) dt  ≈  Σ_j A_kj x_j,   x_j = x on [j/h, (j+1)/h)

solved with Tikhonov regularisation of the temporal gradient, x = (AᵀA + λ DᵀD)⁻¹ Aᵀ y — one matrix for
all pixels and channels. The default λ = 0.1 was chosen by a sweep on the low-light fan (λ = 0.002, 0.05,
0.1, 0.2, 0.5: below 0.1 noise amplification costs more PSNR than the 4× light gains; above it the
result blurs); a noise-free signal wants far less (``tests/test_highspeed.py`` uses 0.002) (``shared/notes/libraries.md``: a single box has spectral zeros; staggered boxes
make the system well posed).
"""

from __future__ import annotations

import numpy as np

from pipeline.highspeed import AlignedVolume

__all__ = ["box_matrix", "deconvolve_volume"]


def box_matrix(n_samples: int, exposure_frames: float) -> np.ndarray:
    """A (K, J): overlap of sample k's window [k, k + e) with frame j's [j, j + 1), divided by e (frame units)."""
    n_frames = n_samples + int(np.ceil(exposure_frames))
    k = np.arange(n_samples)[:, None]
    j = np.arange(n_frames)[None, :]
    overlap = np.clip(np.minimum(k + exposure_frames, j + 1) - np.maximum(k, j), 0.0, 1.0)
    return overlap / exposure_frames


def deconvolve_volume(volume: AlignedVolume, high_speed_hz: float, exposure_s: float,
                      regularisation: float = 0.1) -> AlignedVolume:
    """High-speed frames from overlapped box exposures; the result is a volume of instantaneous samples
    (one per 1/h, at each pixel's own times) ready for :func:`pipeline.highspeed.slice_volume`."""
    order = np.argsort(volume.times_s, axis=0, kind="stable")
    t = np.take_along_axis(volume.times_s, order, axis=0)
    y = np.take_along_axis(volume.images, order[..., None], axis=0)
    k = len(t)
    e = exposure_s * high_speed_hz
    A = box_matrix(k, e)
    n = A.shape[1]
    D = np.diff(np.eye(n), axis=0)
    M = np.linalg.solve(A.T @ A + regularisation * D.T @ D, A.T)  # (J, K)
    filled = np.where(np.isnan(y), np.nanmean(y, axis=0, keepdims=True), y)
    x = np.tensordot(M, filled.reshape(k, -1), axes=1).reshape((n,) + y.shape[1:])
    # frame j covers [start + j/h, start + (j + 1)/h): its instant is the middle
    start = t[0] - exposure_s / 2  # t holds mid-exposure times
    times = start[None] + (np.arange(n)[:, None, None] + 0.5) / high_speed_hz
    valid = np.ones(times.shape, bool)
    return AlignedVolume(x.astype(np.float32), times, valid, np.arange(n), times[:, 0, 0])
