"""How sharp a camera is: the slanted-edge spatial frequency response (ISO 12233 e-SFR; Burns' ``sfrmat``).

SIG05 §4.1 judges the array's cameras by what they resolve, not by their pixel count ("their effective
resolution is about 400 pixels horizontally, not 640"). This module measures that from a picture of one
straight, slightly slanted edge, the method of ISO 12233 (2000 §6, 2017 Annex D) as Burns implements it
(Burns 2000; ``sfrmat3``):

1. **Edge location per row.** Each row's derivative ([-0.5, 0, 0.5] along x), weighted by a Hamming window
   along the row, has a centroid: the edge's x in that row. A least-squares line ``x = a + b·y`` through the
   centroids is the edge; the window is recentred on the line and the centroids refitted
   (:data:`CENTROID_PASSES` times). Only the rows spanning a whole number of pixel phases are kept.
2. **Super-resolved edge spread function (ESF).** Every pixel's distance along x from the line,
   ``u = x - (a + b·y)``, falls into a bin of 1/``oversample`` px; the bins' means are the ESF (empty bins
   interpolated). The slant spreads the rows' pixel phases, so the ESF is sampled ``oversample`` × finer
   than the pixels — which is why the SFR can be read past the Nyquist frequency (0.5 cycle/px).
3. **SFR.** The ESF's derivative (the line spread function, LSF), windowed by a Hamming window centred on the
   LSF's centroid, Fourier transformed; ``|FFT|`` normalised to 1 at DC, divided by the derivative filter's own
   response (``sinc(2f/oversample)``, at most :data:`DERIVATIVE_CORRECTION_MAX` ×). Frequencies are scaled by
   ``cos θ`` (θ the edge's slant) so that they are across the edge, as ``sfrmat3`` does.

Conventions: pixel (0, 0) covers [0, 1)×[0, 1), its centre is (0.5, 0.5); x is the column, y the row.
The result is the *system* SFR at the pixels: optics × pixel aperture (a 1-px box: ``|sinc f|``) × whatever
else blurred the picture. The ESF binning itself is a box of 1/``oversample`` px that is not corrected for
(neither does ``sfrmat``): ``sinc(f/4)``, 2.5 % low at Nyquist.

References: ISO 12233:2017, *Photography — Electronic still picture imaging — Resolution and spatial
frequency responses*, Annex D; P. D. Burns, "Slanted-edge MTF for digital camera and scanner analysis",
Proc. IS&T PICS 2000, 135–138; Burns, ``sfrmat3`` (2009); Wilburn et al., SIGGRAPH 2005 (SIG05) §4.1.
"""

from __future__ import annotations

import numpy as np

__all__ = ["edge_sfr", "mtf_frequency", "gaussian_sigma_px", "effective_pixels", "mean_sfr", "square_sfr",
           "SFR_FREQUENCIES", "OVERSAMPLE",
           "HAMMING_A0", "DERIVATIVE_CORRECTION_MAX", "MAX_FREQUENCY_CY_PER_PX", "MIN_ROWS",
           "MIN_MODULATION", "MIN_STEP_SNR", "EDGE_MARGIN_PX", "CENTROID_PASSES", "FIT_FLOOR"]

OVERSAMPLE = 4  #: ESF bins per pixel: ISO 12233's and ``sfrmat``'s 4× ("quarter-pixel") binning
HAMMING_A0 = 0.54  #: Hamming window w = a0 + (1 - a0)·cos(π·d/half): ISO 12233 / ``sfrmat``'s LSF window
DERIVATIVE_CORRECTION_MAX = 10.0  #: the derivative's 1/sinc correction is clipped here (``sfrmat``'s limit)
MAX_FREQUENCY_CY_PER_PX = 1.0  #: the SFR is returned up to here (twice Nyquist; the 4× ESF reaches 2)
MIN_ROWS = 8  #: fewer rows (after the whole-phase trim) give too few centroids for a trustworthy line fit
MIN_MODULATION = 0.05  #: least |hi - lo| / (|hi| + |lo|) of the two sides: below, no edge (ours)
MIN_STEP_SNR = 10.0  #: least step |hi - lo| over the pixel noise σ: below, no edge (ours)
EDGE_MARGIN_PX = 2.0  #: the fitted edge must stay this far inside the ROI's left and right sides
CENTROID_PASSES = 3  #: centroid → line fit → recentre the row window; ``sfrmat3`` does 2, a 3rd costs nothing
FIT_FLOOR = 0.05  #: :func:`gaussian_sigma_px` fits log SFR only where SFR exceeds this (noise floor)


def _hamming(n: int, centre: float) -> np.ndarray:
    """(n,) Hamming window centred on ``centre`` (sample units), reaching the far end of the array
    (``sfrmat``'s ``ahamming``)."""
    k = np.arange(n, dtype=float)
    half = max(centre, n - 1 - centre, 1.0)
    return HAMMING_A0 + (1.0 - HAMMING_A0) * np.cos(np.pi * np.clip((k - centre) / half, -1.0, 1.0))


def _fit_edge(roi: np.ndarray) -> tuple[float, float]:
    """(a, b) of the edge line x = a + b·y (pixel-centre coordinates) from the rows' derivative centroids;
    ``roi`` already has its bright side on the right."""
    rows, cols = roi.shape
    d = np.zeros_like(roi)
    d[:, 1:-1] = 0.5 * (roi[:, 2:] - roi[:, :-2])  # [-0.5, 0, 0.5] along x
    x = np.arange(cols) + 0.5
    y = np.arange(rows) + 0.5
    centres = np.full(rows, cols / 2.0)  # first pass: the ROI's middle (sfrmat3)
    a, b = cols / 2.0, 0.0
    for _ in range(CENTROID_PASSES):
        w = np.stack([_hamming(cols, c - 0.5) for c in centres])
        dw = d * w
        mass = dw.sum(axis=1)
        if np.any(mass <= 0):
            raise ValueError("no usable edge: a row's derivative has no positive mass (is the edge in every "
                             "row, crossing the ROI top to bottom?)")
        b, a = np.polyfit(y, (dw * x).sum(axis=1) / mass, 1)
        centres = a + b * y
    return float(a), float(b)


def edge_sfr(roi: np.ndarray, oversample: int = OVERSAMPLE) -> tuple[np.ndarray, np.ndarray]:
    """The slanted-edge SFR of one near-vertical edge (ISO 12233 e-SFR; method in the module docstring).

    Parameters
    ----------
    roi : (rows, cols) float array
        Linear intensity (not gamma-encoded) containing one straight edge crossing it top to bottom, within
        about ±20° of vertical (a few degrees is best; exactly vertical gives no oversampling), either
        polarity. At least :data:`MIN_ROWS` rows.
    oversample : int
        ESF bins per pixel (:data:`OVERSAMPLE`).

    Returns
    -------
    freqs : (n,) float array
        Cycles per pixel across the edge, 0 … :data:`MAX_FREQUENCY_CY_PER_PX`.
    sfr : (n,) float array
        The SFR, 1 at DC.

    Raises
    ------
    ValueError
        Too few rows, too little contrast (or too much noise), or the fitted edge leaves the ROI.
    """
    roi = _rising_edge(np.asarray(roi, dtype=float), oversample)
    rows, cols = roi.shape
    a, b = _fit_edge(roi)
    x_top, x_bottom = a, a + b * rows
    if min(x_top, x_bottom) < EDGE_MARGIN_PX or max(x_top, x_bottom) > cols - EDGE_MARGIN_PX:
        raise ValueError(f"no usable edge: the fitted edge runs from x = {x_top:.1f} to {x_bottom:.1f} px, "
                         f"outside the ROI's {cols} columns (less {EDGE_MARGIN_PX} px margins)")
    return _sfr(_super_resolved_esf(roi, a, b, oversample), b, oversample)


def _rising_edge(roi: np.ndarray, oversample: int) -> np.ndarray:
    """``roi`` checked (2-D, big enough, an edge with contrast above the noise) and flipped if need be so that
    its step rises left to right."""
    if roi.ndim != 2:
        raise ValueError(f"roi must be 2-D, got shape {roi.shape}")
    if oversample < 1:
        raise ValueError(f"oversample must be a positive integer, got {oversample}")
    rows, cols = roi.shape
    if rows < MIN_ROWS or cols < MIN_ROWS:
        raise ValueError(f"no usable edge: the ROI is {rows}×{cols} px; it needs at least {MIN_ROWS} rows "
                         f"and columns")
    side = max(2, cols // 4)
    lo, hi = roi[:, :side], roi[:, -side:]
    step = hi.mean() - lo.mean()
    # Pixel noise σ from the row-to-row differences (robust: MAD), which the near-vertical edge barely touches.
    dy = np.diff(roi, axis=0)
    noise = 1.4826 * np.median(np.abs(dy - np.median(dy))) / np.sqrt(2.0)
    scale = abs(hi.mean()) + abs(lo.mean())
    if abs(step) <= MIN_MODULATION * scale or abs(step) <= MIN_STEP_SNR * noise:
        raise ValueError(f"no usable edge: the sides differ by {abs(step):.3g} (mean levels "
                         f"{lo.mean():.3g}, {hi.mean():.3g}; noise σ {noise:.3g}): contrast too low")
    return -roi if step < 0 else roi  # bright on the left: flipped, so every step below rises left to right


def _super_resolved_esf(roi: np.ndarray, a: float, b: float, oversample: int) -> np.ndarray:
    """The edge spread function in bins of 1/``oversample`` px across the edge x = a + b·y (the edge in the
    middle), from the rows spanning a whole number of pixel phases."""
    rows, cols = roi.shape
    # Keep the rows spanning a whole number of pixel phases (sfrmat3), so every phase is sampled equally.
    phases = int(np.floor(rows * abs(b)))
    used = int(round(phases / abs(b))) if phases >= 1 else rows
    used = min(max(used, MIN_ROWS), rows)
    r0 = (rows - used) // 2
    part = roi[r0:r0 + used]
    y = np.arange(r0, r0 + used)[:, None] + 0.5
    x = np.arange(cols)[None, :] + 0.5

    # Super-resolved ESF: bins of 1/oversample px in u, the edge in the middle.
    n = cols * oversample
    u = (x - (a + b * y)).ravel()
    k = np.floor(u * oversample).astype(int) + n // 2
    ok = (k >= 0) & (k < n)
    counts = np.bincount(k[ok], minlength=n)
    sums = np.bincount(k[ok], weights=part.ravel()[ok], minlength=n)
    filled = counts > 0
    bins = np.arange(n)
    return np.interp(bins, bins[filled], sums[filled] / counts[filled])


def _sfr(esf: np.ndarray, b: float, oversample: int) -> tuple[np.ndarray, np.ndarray]:
    """(cycles/px across the edge, SFR) of a super-resolved ESF: the windowed derivative's spectrum, corrected
    for the finite-difference derivative, up to :data:`MAX_FREQUENCY_CY_PER_PX`."""
    n = esf.size
    bins = np.arange(n)
    lsf = np.zeros(n)
    lsf[1:-1] = 0.5 * (esf[2:] - esf[:-2])
    lsf[0], lsf[-1] = lsf[1], lsf[-2]
    mass = lsf.sum()
    centre = float((lsf * bins).sum() / mass) if mass > 0 else float(np.argmax(lsf))
    lsf = lsf * _hamming(n, float(np.clip(centre, 0, n - 1)))

    spectrum = np.abs(np.fft.rfft(lsf))
    sfr = spectrum / spectrum[0]
    m = np.arange(sfr.size)
    correction = 1.0 / np.maximum(np.sinc(2.0 * m / n), 1.0 / DERIVATIVE_CORRECTION_MAX)
    sfr = sfr * correction
    freqs = m * oversample / n * np.sqrt(1.0 + b * b)  # 1/(n·Δ·cos θ): cycles/px across the edge
    keep = freqs <= MAX_FREQUENCY_CY_PER_PX + 1e-12
    return freqs[keep], sfr[keep]


def mtf_frequency(freqs: np.ndarray, sfr: np.ndarray, level: float) -> float:
    """The lowest frequency (cycles/px) where ``sfr`` first falls to ``level`` (0.5: MTF50; 0.1: MTF10),
    linearly interpolated between samples; ``freqs[-1]`` if it never falls that far."""
    f = np.asarray(freqs, float)
    s = np.asarray(sfr, float)
    below = np.flatnonzero(s <= level)
    if below.size == 0:
        return float(f[-1])
    i = int(below[0])
    if i == 0:
        return float(f[0])
    t = (s[i - 1] - level) / (s[i - 1] - s[i])
    return float(f[i - 1] + t * (f[i] - f[i - 1]))


def gaussian_sigma_px(freqs: np.ndarray, sfr: np.ndarray, up_to: float = 0.5) -> float:
    """σ (px) of the Gaussian blur whose MTF ``exp(-2π²σ²f²)`` best fits ``sfr`` for ``0 < f ≤ up_to``
    (least squares on log SFR where SFR > :data:`FIT_FLOOR`; closed form σ² = -Σ f² log s / (2π² Σ f⁴)).

    The SFR is the whole system's, so the σ includes the pixel aperture: a 1-px box adds about
    ``1/12`` px² to σ² (σ ≈ √(σ_optics² + 1/12)). Raises ``ValueError`` if no frequency qualifies."""
    f = np.asarray(freqs, float)
    s = np.asarray(sfr, float)
    use = (f > 0) & (f <= up_to) & (s > FIT_FLOOR)
    if not np.any(use):
        raise ValueError(f"no SFR samples above {FIT_FLOOR} in 0 < f ≤ {up_to} cycles/px to fit")
    f2 = f[use] ** 2
    sigma2 = -np.sum(f2 * np.log(s[use])) / (2.0 * np.pi**2 * np.sum(f2 * f2))
    return float(np.sqrt(max(sigma2, 0.0)))


def effective_pixels(freqs: np.ndarray, sfr: np.ndarray, width_px: int) -> float:
    """The effective resolution across ``width_px`` pixels in the sense of SIG05 §4.1 ("their effective
    resolution is about 400 pixels horizontally, not 640"): ``width_px × min(2·f10, 1)``.

    ``f10`` = :func:`mtf_frequency` at 0.1 (MTF10, the *limiting resolution*: the finest detail still
    rendered at 10 % contrast), in cycles/px; a camera whose MTF10 reaches Nyquist (0.5) resolves all its
    pixels. The definition is ours: SIG05 gives the figure, not how it was measured."""
    f10 = mtf_frequency(freqs, sfr, 0.1)
    return float(width_px * min(2.0 * f10, 1.0))


SFR_FREQUENCIES = np.linspace(0.0, 1.0, 101)  #: the common grid several edges' SFRs are averaged on, cycles/px
SIDE_MARGIN_PX = 16  #: a side's ROI reaches this far either side of it, px


def mean_sfr(curves: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Several edges' SFRs, each (freqs, sfr), averaged on :data:`SFR_FREQUENCIES`."""
    return np.mean([np.interp(SFR_FREQUENCIES, f, v) for f, v in curves], 0)


def square_sfr(image: np.ndarray, corners_px: np.ndarray) -> np.ndarray:
    """The horizontal SFR (on :data:`SFR_FREQUENCIES`) of a slightly tilted square seen in ``image`` (H, W),
    its four corners (4, 2) in pixels (x, y; any order round it): the mean over its two near-vertical sides,
    each read over the middle half of its length. Raises ValueError when neither side gives an edge."""
    c = np.asarray(corners_px, float)
    c = c[np.argsort(np.arctan2(c[:, 1] - c[:, 1].mean(), c[:, 0] - c[:, 0].mean()))]  # round the square
    h, w = image.shape[:2]
    curves = []
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        if abs(b[0] - a[0]) > abs(b[1] - a[1]):
            continue  # a near-horizontal side
        top, bottom = sorted((a, b), key=lambda p: p[1])
        y0, y1 = (int(round(top[1] + f * (bottom[1] - top[1]))) for f in (0.25, 0.75))
        xs = [top[0] + (bottom[0] - top[0]) * (y - top[1]) / (bottom[1] - top[1]) for y in (y0, y1)]
        x0, x1 = int(np.floor(min(xs))) - SIDE_MARGIN_PX, int(np.ceil(max(xs))) + SIDE_MARGIN_PX + 1
        if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
            continue
        roi = np.asarray(image[y0:y1, x0:x1], float)
        if not np.isfinite(roi).all():
            continue
        try:
            curves.append(edge_sfr(roi))
        except ValueError:
            continue
    if not curves:
        raise ValueError("no side of the square gives a usable edge")
    return mean_sfr(curves)
