"""Each camera's lens, measured on a chart: its sharpness and its veiling glare (SIG05 §4.1: the cameras
resolve "about 400 pixels horizontally, not 640", and lose contrast to "light leakage and aberrations").

The chart (scene ``lens-chart``) is the light box behind a grid of opaque black squares tilted a few degrees,
close enough to fill every view. Through the host, per camera, in relative irradiance (the inverted response,
the flat field divided out):

* **Sharpness**: the ISO 12233 slanted-edge SFR (:mod:`pipeline.sfr`) of every whole square's left and right
  edges in a mid-range exposure — the horizontal resolution of the whole chain (lens, pixel, demosaic) —
  averaged; its MTF50, its effective pixels (MTF10) and the Gaussian σ that fits it.
* **Veiling glare**: a square sends no light, so what a camera reads inside one is glare. In a long exposure
  that lifts it well above the noise, the insides are fitted by E = g·L·(B ⊛ G_s): B the chart's bright
  pattern (1 off the squares), L its level, G_s the veil model — the long-tailed kernel (1 + (r/s)²)^(−3/2)
  of lens flare's veil (Talvala et al. 2007, "Veiling glare in high dynamic range imaging") — over the
  frame only (light from outside the view is not modelled). g comes by least squares for each core radius s
  of :data:`GLARE_SCALES_PX`; the best fit is kept.

:func:`remove_glare` undoes the veil of a frame given an estimate of the light that made it (for a mosaic:
the scene as the other cameras saw it, clipped parts included): (E − g·(Ê ⊛ G_s)) / (1 − g).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pipeline.sfr import (
    SFR_FREQUENCIES,
    edge_sfr,
    effective_pixels,
    gaussian_sigma_px,
    mean_sfr,
    mtf_frequency,
)

__all__ = ["LensMeasurement", "measure_lens", "measure_lenses", "remove_glare", "veil", "CHART_SHORT_STEPS",
           "CHART_LONG_STEPS"]

CHART_SHORT_STEPS = 3  #: the sharpness exposure, 205 µs steps: the light box at ≈ 130 DN
CHART_LONG_STEPS = 120  #: the glare exposure: 40× longer, the squares' insides at tens of DN
EDGE_MARGIN_PX = 16  #: the slanted-edge ROI's reach either side of the edge, px
INSIDE_MARGIN_PX = 12  #: the glare is read this far inside a square (clear of the PSF and the demosaic)
GLARE_SCALES_PX = tuple(float(s) for s in np.geomspace(4, 160, 25))  #: the core radii tried, px
DARK_FRACTION = 0.5  #: a pixel below this share of the chart's bright level is on a square


@dataclass(frozen=True)
class LensMeasurement:
    """One camera's lens as the chart measured it: the mean horizontal SFR (``freqs`` cycles/px), MTF50
    (cycles/px), effective horizontal pixels (MTF10 limit), the Gaussian σ (px) fitting the SFR, the glare's
    share of the light and its kernel's core radius (px), and how many edges and squares it used."""

    freqs: np.ndarray
    sfr: np.ndarray
    mtf50: float
    effective_px: float
    blur_sigma_px: float
    glare_fraction: float
    glare_scale_px: float
    edges: int
    squares: int

    def to_json(self) -> dict:
        d = asdict(self)
        d.pop("freqs")
        d.pop("sfr")
        return d


def measure_lenses(chart, registers: dict, responses: dict, flats: dict) -> dict[int, LensMeasurement]:
    """Every camera's :class:`LensMeasurement` through the host ``chart`` photographing the lens chart, with
    ``registers`` (camera → Registers, their exposure replaced), inverted ``responses`` and flat fields."""
    from pipeline.flatfield import expand_flat_field  # noqa: PLC0415
    from sensors.registers import EXPOSURE_STEP_S  # noqa: PLC0415

    takes = {}
    for steps in (CHART_SHORT_STEPS, CHART_LONG_STEPS):
        for k, r in registers.items():
            chart.set_registers(k, r.with_(exposure=steps))
        takes[steps] = chart.capture_rgb()
    out = {}
    for k in registers:
        short, long = (takes[s][k] for s in (CHART_SHORT_STEPS, CHART_LONG_STEPS))
        flat = expand_flat_field(flats[k], short.shape[1::-1])[..., None]
        e_short, e_long = (responses[k].irradiance(f, s * EXPOSURE_STEP_S) / flat
                           for f, s in ((short, CHART_SHORT_STEPS), (long, CHART_LONG_STEPS)))
        try:
            out[k] = measure_lens(e_short.mean(-1), e_long.mean(-1))
        except ValueError as exc:
            raise ValueError(f"camera {k}: {exc}") from None
    return out


def measure_lens(short: np.ndarray, long: np.ndarray) -> LensMeasurement:
    """A camera's lens from two (H, W) relative-irradiance views of the chart: ``short`` unclipped, ``long``
    clipped off the squares but reading their glare."""
    import cv2  # noqa: PLC0415

    level = float(np.median(short))  # the squares cover a quarter of the chart: the median is bright
    bright = short > DARK_FRACTION * level
    n, labels, stats, _ = cv2.connectedComponentsWithStats((~bright).astype(np.uint8), connectivity=8)
    h, w = short.shape
    whole = [i for i in range(1, n) if stats[i, 0] > EDGE_MARGIN_PX and stats[i, 1] > EDGE_MARGIN_PX
             and stats[i, 0] + stats[i, 2] < w - EDGE_MARGIN_PX and stats[i, 1] + stats[i, 3] < h - EDGE_MARGIN_PX
             and stats[i, 4] > 4 * (2 * INSIDE_MARGIN_PX) ** 2]
    if not whole:
        raise ValueError("no whole square of the lens chart in view: bring the chart closer or use smaller squares")
    curves = []
    for i in whole:
        x0, y0, bw, bh = stats[i, :4]
        rows = slice(y0 + bh // 4, y0 + 3 * bh // 4)
        square = labels[rows] == i
        cols = np.where(square.any(0))[0]  # the square's extent over the ROI's rows
        left = np.argmax(square, 1)
        right = square.shape[1] - 1 - np.argmax(square[:, ::-1], 1)
        for edge in (left, right):
            c0, c1 = max(edge.min() - EDGE_MARGIN_PX, 0), min(edge.max() + EDGE_MARGIN_PX + 1, w)
            if c0 < cols[0] - EDGE_MARGIN_PX - 1 or c1 > cols[-1] + EDGE_MARGIN_PX + 2:
                continue
            try:
                curves.append(edge_sfr(short[rows, c0:c1]))
            except ValueError:
                continue
    if not curves:
        raise ValueError("no usable slanted edge on the lens chart (too little contrast?)")
    freqs, sfr = SFR_FREQUENCIES, mean_sfr(curves)
    inside = cv2.erode((labels > 0).astype(np.uint8) * np.isin(labels, whole).astype(np.uint8),
                       np.ones((2 * INSIDE_MARGIN_PX + 1,) * 2, np.uint8)).astype(bool)
    g, s = _fit_glare(long[inside], bright.astype(np.float32), inside, level)
    return LensMeasurement(freqs, sfr, mtf_frequency(freqs, sfr, 0.5), effective_pixels(freqs, sfr, w),
                           gaussian_sigma_px(freqs, sfr), g, s, len(curves), len(whole))


def _fit_glare(inside_values: np.ndarray, bright: np.ndarray, inside: np.ndarray, level: float) -> tuple[float, float]:
    """(g, s): the glare share and core radius that best explain the squares' insides, E ≈ g·L·(B ⊛ G_s)."""
    best = None
    for s in GLARE_SCALES_PX:
        v = level * veil(bright, s)[inside]
        g = float(np.dot(inside_values, v) / np.dot(v, v))
        cost = float(np.sum((inside_values - g * v) ** 2))
        if best is None or cost < best[0]:
            best = (cost, g, s)
    _, g, s = best
    return max(g, 0.0), s


def veil(image: np.ndarray, scale_px: float) -> np.ndarray:
    """(H, W[, C]) ``image`` spread by the veil model G_s, normalised over all the offsets a frame spans (zero
    beyond the frame)."""
    from scipy.signal import fftconvolve  # noqa: PLC0415

    h, w = image.shape[:2]
    y, x = np.mgrid[-h:h, -w:w]
    kernel = (1.0 + (x * x + y * y) / scale_px**2) ** -1.5
    kernel /= kernel.sum()
    if image.ndim == 3:
        kernel = kernel[..., None]
    full = fftconvolve(np.asarray(image, np.float64), kernel, mode="full", axes=(0, 1))
    return full[h:2 * h, w:2 * w]


def remove_glare(image: np.ndarray, estimate: np.ndarray, glare_fraction: float, scale_px: float) -> np.ndarray:
    """(H, W, 3) the frame without its veil: (E − g·(Ê ⊛ G_s)) / (1 − g), ``estimate`` Ê the light that made it
    (the frame itself where unclipped); never below 0."""
    out = (np.asarray(image, np.float64) - glare_fraction * veil(estimate, scale_px)) / (1 - glare_fraction)
    return np.maximum(out, 0).astype(np.float32)
