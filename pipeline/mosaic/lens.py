"""Each camera's lens, measured on a chart: its sharpness and its veiling glare (SIG05 §4.1: the cameras
resolve "about 400 pixels horizontally, not 640", and lose contrast to "light leakage and aberrations").

The chart (scene ``lens-chart``) is the light box behind a grid of opaque black squares tilted a few degrees,
close enough to fill every view. Through the host, per camera, in relative irradiance (the inverted response,
the flat field divided out):

* **Sharpness**: the ISO 12233 slanted-edge SFR (:mod:`pipeline.mosaic.sfr`) of every whole square's left and right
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

from dataclasses import asdict, dataclass, replace

import numpy as np

from pipeline.mosaic.sfr import (
    SFR_FREQUENCIES,
    edge_sfr,
    effective_pixels,
    gaussian_sigma_px,
    mean_sfr,
    mtf_frequency,
)

__all__ = ["LensMeasurement", "ChartLayout", "measure_lens", "measure_lenses", "fit_distortion", "undistort",
           "undistort_points", "remove_glare", "veil", "CHART_SHORT_STEPS",
           "CHART_LONG_STEPS"]

CHART_SHORT_STEPS = 3  #: the sharpness exposure, 205 µs steps: the light box at ≈ 130 DN
CHART_LONG_STEPS = 120  #: the glare exposure: 40× longer, the squares' insides at tens of DN
CHART_FRAMES = 4  #: frames averaged per exposure (temporal noise: the corners and edges are read to ~0.1 px)
EDGE_MARGIN_PX = 16  #: the slanted-edge ROI's reach either side of the edge, px
INSIDE_MARGIN_PX = 12  #: the glare is read this far inside a square (clear of the PSF and the demosaic)
GLARE_SCALES_PX = tuple(float(s) for s in np.geomspace(8, 160, 25))  #: the core radii tried, px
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
    radial_k1: float = 0.0  #: Brown's k1 (normalised image coordinates); 0 when not measured
    corner_residual_px: float | None = None  #: the chart's corners off their fitted projection, RMS px
    radial_k1_own: float | None = None  #: this camera's own fit (NaN: too few squares), before the model's median

    def to_json(self) -> dict:
        d = asdict(self)
        d.pop("freqs")
        d.pop("sfr")
        return d


def measure_lenses(chart, registers: dict, responses: dict, flats: dict, layout: ChartLayout | None = None,
                   focal_px: float | None = None) -> dict[int, LensMeasurement]:
    """Every camera's :class:`LensMeasurement` through the host ``chart`` photographing the lens chart, with
    ``registers`` (camera → Registers, their exposure replaced), inverted ``responses`` and flat fields; with the
    chart's ``layout`` and the lenses' nominal ``focal_px``, their radial distortion too."""
    from pipeline.calibration.flatfield import expand_flat_field  # noqa: PLC0415
    from sensors.registers import EXPOSURE_STEP_S  # noqa: PLC0415

    takes = {}
    for steps in (CHART_SHORT_STEPS, CHART_LONG_STEPS):
        for k, r in registers.items():
            chart.set_registers(k, r.with_(exposure=steps))
        frames = [chart.capture_rgb() for _ in range(CHART_FRAMES)]
        takes[steps] = {k: np.mean([f[k] for f in frames], 0) for k in registers}
    out = {}
    for k in registers:
        short, long = (takes[s][k] for s in (CHART_SHORT_STEPS, CHART_LONG_STEPS))
        flat = expand_flat_field(flats[k], short.shape[1::-1])[..., None]
        e_short, e_long = (responses[k].irradiance(f, s * EXPOSURE_STEP_S) / flat
                           for f, s in ((short, CHART_SHORT_STEPS), (long, CHART_LONG_STEPS)))
        try:
            out[k] = measure_lens(e_short.mean(-1), e_long.mean(-1), layout, focal_px)
        except ValueError as exc:
            raise ValueError(f"camera {k}: {exc}") from None
    if layout is None or focal_px is None:
        return out
    measured = [m.radial_k1 for m in out.values() if np.isfinite(m.radial_k1)]
    if not measured:
        raise ValueError(f"no camera saw {MIN_DISTORTION_SQUARES} whole squares of the lens chart: bring it closer")
    # one camera's fit scatters by ~1 in k1 (a few squares' corners, to ~0.2 px), far more than lenses of one
    # model differ (~10 %): every camera takes the model's, the median of all
    model = float(np.median(measured))
    return {k: replace(m, radial_k1_own=m.radial_k1, radial_k1=model) for k, m in out.items()}


def measure_lens(short: np.ndarray, long: np.ndarray, layout: ChartLayout | None = None,
                 focal_px: float | None = None) -> LensMeasurement:
    """A camera's lens from two (H, W) relative-irradiance views of the chart: ``short`` unclipped, ``long``
    clipped off the squares but reading their glare; its distortion when the chart's ``layout`` and the
    nominal ``focal_px`` are given (:func:`fit_distortion`)."""
    import cv2  # noqa: PLC0415

    level = float(np.median(short))  # the squares cover a quarter of the chart: the median is bright
    bright = short > DARK_FRACTION * level
    n, labels, stats, _ = cv2.connectedComponentsWithStats((~bright).astype(np.uint8), connectivity=8)
    h, w = short.shape
    whole = [i for i in range(1, n) if stats[i, 0] > EDGE_MARGIN_PX and stats[i, 1] > EDGE_MARGIN_PX
             and stats[i, 0] + stats[i, 2] < w - EDGE_MARGIN_PX and stats[i, 1] + stats[i, 3] < h - EDGE_MARGIN_PX
             and stats[i, 4] > (2 * INSIDE_MARGIN_PX + 8) ** 2]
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
    k1, residual = 0.0, None
    if layout is not None and focal_px is not None:
        k1, residual = fit_distortion(short, labels, stats, whole, layout, focal_px)
    return LensMeasurement(freqs, sfr, mtf_frequency(freqs, sfr, 0.5), effective_pixels(freqs, sfr, w),
                           gaussian_sigma_px(freqs, sfr), g, s, len(curves), len(whole), k1, residual)


@dataclass(frozen=True)
class ChartLayout:
    """What the lab knows of its lens chart (as of a checkerboard's squares): the squares' side over their
    pitch, and their tilt (degrees, clockwise as the array sees it)."""

    square_over_pitch: float
    tilt_deg: float


RADIAL_K1_RANGE = (-2.0, 8.0)  #: the k1 searched (normalised coordinates): ±4 px at a 640×480 telephoto's corner
RADIAL_K1_STEPS = 51
MIN_DISTORTION_SQUARES = 4  #: fewer whole squares in view leave k1 unmeasured (NaN: the other lenses' median)
APPARENT_SIZE_RANGE = (0.9, 1.1)  #: the squares' apparent size, × the layout's (the blur rounds their corners)


def fit_distortion(image: np.ndarray, labels: np.ndarray, stats: np.ndarray, whole: list[int],
                   layout: ChartLayout, focal_px: float) -> tuple[float, float]:
    """(k1, RMS residual px): the radial distortion about the image's centre under which the whole squares'
    corners (sub-pixel, ``cv2.cornerSubPix``) are one projective image of the chart's lattice — the straight
    lines of a planar chart stay straight only without distortion (the plumb-line principle, Brown 1971). Each
    square's place in the lattice comes from its neighbours' offsets in units of its own sides."""
    import cv2  # noqa: PLC0415
    from scipy.optimize import minimize_scalar  # noqa: PLC0415

    h, w = image.shape
    if len(whole) < MIN_DISTORTION_SQUARES:
        return float("nan"), None
    grey = np.asarray(image / max(float(np.median(image)), 1e-12), np.float32)
    corners, centres = [], []
    for i in whole:
        contours, _ = cv2.findContours((labels == i).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        poly = cv2.approxPolyDP(contours[0], 0.05 * cv2.arcLength(contours[0], True), True)[:, 0]
        if len(poly) != 4:
            continue
        c = cv2.cornerSubPix(grey, poly.astype(np.float32).reshape(-1, 1, 2), (5, 5), (-1, -1),
                             (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4))[:, 0]
        corners.append(c.astype(np.float64) + 0.5)  # OpenCV's pixel centres are integers, ours at .5
        centres.append(c.mean(0))
    if len(corners) < MIN_DISTORTION_SQUARES:
        return float("nan"), None
    # chart → image, locally: the first square's sides are the chart's tilted unit square (side
    # square_over_pitch, in pitches); the squares' centres lie on the chart's untilted lattice of pitch 1
    t = np.deg2rad(layout.tilt_deg)
    rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    c0 = corners[0][np.argsort(np.arctan2(*(corners[0] - centres[0]).T[::-1]))]  # TL, TR, BR, BL (y down)
    J = np.c_[c0[1] - c0[0], c0[3] - c0[0]] / layout.square_over_pitch @ rot.T
    to_chart = np.linalg.inv(J)
    half = layout.square_over_pitch / 2
    model = np.array([[-half, -half], [half, -half], [half, half], [-half, half]]) @ rot.T
    image_pts, lattice, offsets = [], [], []
    for c, m in zip(corners, centres, strict=True):
        ij = np.round(to_chart @ (m - centres[0]))
        for p in c:  # each corner: the model corner nearest it
            image_pts.append(p)
            lattice.append(ij)
            offsets.append(model[np.argmin(np.linalg.norm(model - to_chart @ (p - m), axis=1))])
    image_pts, lattice, offsets = np.array(image_pts), np.array(lattice), np.array(offsets)
    centre = np.array([w / 2, h / 2])

    def misfit(k1, size):
        chart_pts = lattice + size * offsets
        x = undistort_points(image_pts, k1, focal_px, centre)
        H, _ = cv2.findHomography(chart_pts, x, 0)
        pred = cv2.perspectiveTransform(chart_pts[None], H)[0]
        return float(np.sqrt(np.mean(np.sum((pred - x) ** 2, 1))))

    def residual(k1):
        # the corners a blurred square shows sit a little inside its true ones: its apparent size is free
        return minimize_scalar(lambda size: misfit(k1, size), bounds=APPARENT_SIZE_RANGE, method="bounded",
                               options={"xatol": 1e-4}).fun

    grid = np.linspace(*RADIAL_K1_RANGE, RADIAL_K1_STEPS)
    costs = np.array([residual(k) for k in grid])
    j = int(np.clip(np.argmin(costs), 1, len(grid) - 2))
    c_m, c_0, c_p = costs[j - 1:j + 2]
    step = grid[1] - grid[0]
    curvature = c_m - 2 * c_0 + c_p
    k1 = grid[j] + (0.5 * step * (c_m - c_p) / curvature if curvature > 0 else 0.0)
    return float(k1), residual(k1)


def undistort_points(points_px: np.ndarray, k1: float, focal_px: float, centre: np.ndarray) -> np.ndarray:
    """Where the pinhole would have imaged the (N, 2) distorted ``points_px``: x_u with x_d = x_u·(1 + k1·r_u²),
    by fixed-point iteration (normalised coordinates about ``centre``)."""
    xd = (np.asarray(points_px, float) - centre) / focal_px
    xu = xd.copy()
    for _ in range(8):
        xu = xd / (1.0 + k1 * np.sum(xu * xu, -1, keepdims=True))
    return xu * focal_px + centre


def undistort(image: np.ndarray, k1: float, focal_px: float, fill: float | None = None) -> np.ndarray:
    """The frame as a pinhole camera would have taken it: each output pixel's centre x_u samples the frame at
    x_d = x_u·(1 + k1·r_u²) (about the image's centre; bilinear). Pixels whose x_d leaves the frame take
    ``fill`` (give a confidence 0 there), or, with None, the frame's nearest edge (so that an irradiance is not
    darkened by mixing with a fill)."""
    import cv2  # noqa: PLC0415

    if not k1:
        return image
    h, w = image.shape[:2]
    v, u = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    xu, yu = (u - w / 2) / focal_px, (v - h / 2) / focal_px
    scale = 1.0 + k1 * (xu * xu + yu * yu)
    map_x = (focal_px * xu * scale + w / 2 - 0.5).astype(np.float32)
    map_y = (focal_px * yu * scale + h / 2 - 0.5).astype(np.float32)
    border = {"borderMode": cv2.BORDER_REPLICATE} if fill is None else {"borderMode": cv2.BORDER_CONSTANT,
                                                                          "borderValue": fill}
    return cv2.remap(np.asarray(image, np.float32), map_x, map_y, cv2.INTER_LINEAR, **border)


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


VEIL_DOWNSAMPLE = 4  #: the veil is computed on a 4× coarser grid: its kernel's core (≥ 8 px) is smooth there


def veil(image: np.ndarray, scale_px: float) -> np.ndarray:
    """(H, W[, C]) ``image`` spread by the veil model G_s, normalised over all the offsets a frame spans (zero
    beyond the frame); on a :data:`VEIL_DOWNSAMPLE` × coarser grid, bilinear back."""
    import cv2  # noqa: PLC0415
    from scipy.signal import fftconvolve  # noqa: PLC0415

    h, w = image.shape[:2]
    n = VEIL_DOWNSAMPLE
    small = cv2.resize(np.asarray(image, np.float32), (max(w // n, 1), max(h // n, 1)), interpolation=cv2.INTER_AREA)
    sh, sw = small.shape[:2]
    y, x = np.mgrid[-sh:sh, -sw:sw]
    kernel = (1.0 + (x * x + y * y) * (n / scale_px) ** 2) ** -1.5
    kernel /= kernel.sum()
    if small.ndim == 3:
        kernel = kernel[..., None]
    full = fftconvolve(small.astype(np.float64), kernel, mode="full", axes=(0, 1))[sh:2 * sh, sw:2 * sw]
    return cv2.resize(full.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float64)


def remove_glare(image: np.ndarray, estimate: np.ndarray, glare_fraction: float, scale_px: float) -> np.ndarray:
    """(H, W, 3) the frame without its veil: (E − g·(Ê ⊛ G_s)) / (1 − g), ``estimate`` Ê the light that made it
    (the frame itself where unclipped); never below 0."""
    out = (np.asarray(image, np.float64) - glare_fraction * veil(estimate, scale_px)) / (1 - glare_fraction)
    return np.maximum(out, 0).astype(np.float32)
