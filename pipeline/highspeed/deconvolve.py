"""Overlapped exposures and space-time deconvolution (CVPR04 §6, figure 11).

With exposures longer than 1/h the staggered cameras' windows overlap. Each frame then gets more light, but
each sample is a box average over several high-speed frame times. The boxes are known (each sample's own
mid-exposure time and the exposure), so the high-speed frames follow from a linear system. Units: times in
seconds, images in DN, h in Hz, the exposure E in seconds.

**Model.** Every reference pixel p has its own samples y_pk (DN), with their own mid-exposure times t_pk
(:class:`pipeline.highspeed.volume.AlignedVolume` ``times_s``: trigger skew, rolling-shutter row offsets,
retiming phases; not 1/h apart in general). Sample k integrates [t_pk − E/2, t_pk + E/2). The unknowns
x_jp are the scene on one common grid of bins [t₀ + j/h, t₀ + (j+1)/h), t₀ the earliest exposure start:

    y_pk = Σ_j A_pkj x_jp + n,    A_pkj = |[t_pk − E/2, t_pk + E/2) ∩ bin j| / E.

A sample overlaps at most m = ceil(E·h) + 1 bins, so each pixel's AᵀA is banded. A sample that is NaN or
not ``valid`` (outside the camera's view) has zero weight: it is missing, not filled in.

**Regulariser** (space-time, after Shechtman, Caspi & Irani, "Space-time super-resolution", PAMI 2005, which
CVPR04 §6 cites; edge-preserving as in robust image restoration):

    x = argmin ‖A x − y‖² + λ_t Σ ρ_δ(D_t x) + λ_s Σ [ρ_δ(D_x x) + ρ_δ(D_y x)],

ρ_δ the Huber function (quadratic below δ, linear above), δ = :attr:`DeconvolutionSettings.huber_sigmas`
times the noise σ: differences above the noise are edges (an object boundary passing a pixel, or the
boundary itself), smoothed linearly instead of quadratically, so the regulariser removes noise without
blurring them. Quadratic smoothing of time differences (the old solver) has to trade one for the other.
Solved per colour channel by iteratively reweighted least squares. With λ_s = 0 each step is exact: a
batched banded LDLᵀ per pixel. Otherwise each step is a few preconditioned conjugate-gradient iterations,
preconditioned by that per-pixel temporal factorisation.

**Choice of λ** (reads only the samples, never the ground truth): the corner of the L-curve (Hansen, "Analysis
of discrete ill-posed problems by means of the L-curve", SIAM Review 1992): the point of maximum curvature
of log ‖A x − y‖² against log(penalty) as λ sweeps a log grid. λ_t comes from a random subset of pixels
(the time-only problem is separable per pixel); then λ_s from a central crop, with λ_t fixed. On the fan's
low-light capture, discrepancy-principle and hold-out (cross-validation) rules chose λ_t ≈ 0.3. Both count
as signal what the cameras disagree on (parallax off the focal plane, small colour differences), because it
varies with the firing order; CHANGELOG, issue 10.

The old solver assumed every pixel's samples sit exactly 1/h apart, filled missing samples with the temporal
mean, regularised time only, and used λ = 0.1 from a sweep scored on the fan.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from pipeline.highspeed.volume import AlignedVolume

__all__ = ["Deconvolution", "DeconvolutionSettings", "deconvolve_volume", "noise_sigma", "l_curve_corner",
           "working_memory_bytes"]

#: peak memory of :func:`deconvolve_volume` per (box overlap × (sample or bin) × pixel), bytes: tracemalloc peak
#: 2.10 GB on the fan's low-light volume at 320×240 (104 samples, 149 bins, 6 overlaps per sample)
WORKING_BYTES_PER_CELL = 18.1


@dataclasses.dataclass(frozen=True)
class DeconvolutionSettings:
    """The solver's parameters (none is tuned against ground truth)."""

    huber_sigmas: float = 1.0  #: Huber threshold δ in units of the noise σ: differences above the noise are edges
    irls_iterations: int = 4  #: reweighting steps (the weights settle in 3–4 on the fan)
    cg_iterations: int = 2  #: PCG steps per reweighting when λ_s > 0 (the temporal preconditioner is exact for λ_s = 0)
    lcurve_pixels: int = 4096  #: random pixels for λ_t's L-curve
    lcurve_crop_px: int = 64  #: side of the central crop for λ_s's L-curve
    lambda_t_grid: tuple = tuple(10.0 ** np.arange(-1.5, 1.76, 0.25))  #: log grid, λ_t
    lambda_s_grid: tuple = tuple(10.0 ** np.arange(-2.0, 0.01, 0.25))  #: log grid, λ_s / λ_t
    seed: int = 0  #: the subset's draw


@dataclasses.dataclass(frozen=True)
class Deconvolution:
    """The deconvolved volume and what the solver chose, per colour channel."""

    volume: AlignedVolume
    lambda_t: tuple  #: temporal weight λ_t
    lambda_s: tuple  #: spatial weight λ_s
    noise_sigma_dn: tuple  #: σ (DN) estimated from the samples; δ = huber_sigmas · σ

    def summary(self) -> dict:
        return {"lambda_t": list(self.lambda_t), "lambda_s": list(self.lambda_s),
                "noise_sigma_dn": list(self.noise_sigma_dn)}


def _bins_per_sample(exposure_s: float, high_speed_hz: float) -> int:
    """m: how many 1/h bins one exposure can overlap."""
    return int(np.ceil(exposure_s * high_speed_hz)) + 1


def working_memory_bytes(n_samples: int, resolution: tuple[int, int], high_speed_hz: float, exposure_s: float,
                         row_time_s: float) -> int:
    """The memory :func:`deconvolve_volume` needs for ``n_samples`` frames at ``resolution``, bytes: the bins
    span the samples plus one frame's rolling-shutter readout (each pixel's own times)."""
    w, h = resolution
    m = _bins_per_sample(exposure_s, high_speed_hz)
    n_bins = n_samples + int(np.ceil(h * row_time_s * high_speed_hz)) + m + 1
    return int(WORKING_BYTES_PER_CELL * m * (n_samples + n_bins) * w * h)


def noise_sigma(y: np.ndarray) -> np.ndarray:
    """(C,) robust noise σ (DN) per channel from samples in time order y (K, P, C), NaN = missing. The
    box-blurred signal is smooth across neighbouring samples; different cameras' noise is independent:
    d_k = y_k − (y_{k−1} + y_{k+1})/2 has variance 1.5 σ², σ = 1.4826 · median|d| / √1.5 (MAD)."""
    d = y[1:-1] - 0.5 * (y[:-2] + y[2:])
    return np.array([1.4826 * np.nanmedian(np.abs(d[..., c])) / np.sqrt(1.5) for c in range(y.shape[-1])])


def _sorted_samples(volume: AlignedVolume) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel, samples in time order: t (K, P), y (K, P, C) with NaN where missing, ok (K, P)."""
    k = len(volume.times_s)
    t = volume.times_s.reshape(k, -1).astype(np.float64)
    y = volume.images.reshape(k, -1, volume.images.shape[-1])
    ok = volume.valid.reshape(k, -1) & np.isfinite(t) & np.isfinite(y).all(axis=-1)
    order = np.argsort(np.where(ok, t, np.inf), axis=0, kind="stable")  # missing samples last
    t = np.take_along_axis(t, order, axis=0)
    ok = np.take_along_axis(ok, order, axis=0)
    y = np.take_along_axis(y, order[..., None], axis=0).astype(np.float32)
    y[~ok] = np.nan
    return t, y, ok


@dataclasses.dataclass
class _System:
    """Each pixel's box weights and normal equations on the common bin grid (float32)."""

    weights: np.ndarray | None  # (m, K, P): overlap of each sample with bin first_bin + i, / E·h
    first_bin: np.ndarray | None  # (K, P)
    samples: np.ndarray | None  # (K, P, C), 0 where missing (the three kept only for residuals)
    band: np.ndarray  # (m, J, P): band[d][j, p] = (AᵀA)[j, j + d] of pixel p
    rhs: np.ndarray  # (J, P, C): Aᵀy
    cover: np.ndarray  # (J, P): Aᵀ1, how much of each bin the samples saw
    t0_bins: float  # the grid's origin, in bins of 1/h

    @classmethod
    def build(cls, t: np.ndarray, y: np.ndarray, ok: np.ndarray, high_speed_hz: float, exposure_s: float,
              keep_samples: bool = True) -> _System:
        k, n_pix = ok.shape
        e = exposure_s * high_speed_hz
        m = _bins_per_sample(exposure_s, high_speed_hz)
        start = (t - exposure_s / 2) * high_speed_hz  # exposure starts, bins
        t0 = float(np.floor(np.min(start[ok])))
        rel = np.where(ok, start - t0, 0.0)
        j0 = np.floor(rel).astype(np.int64)
        n_bins = int(np.max(j0[ok])) + m + 1
        w = np.empty((m, k, n_pix), np.float32)
        for i in range(m):
            lo = j0 + i
            w[i] = np.clip(np.minimum(rel + e, lo + 1) - np.maximum(rel, lo), 0.0, 1.0) / e
        w *= ok
        pix, size = np.arange(n_pix), n_bins * n_pix
        band = np.zeros((m, n_bins, n_pix), np.float32)
        rhs = np.zeros((n_bins, n_pix, y.shape[-1]), np.float32)
        cover = np.zeros((n_bins, n_pix), np.float32)
        y0 = np.where(ok[..., None], y, 0.0).astype(np.float32)
        for a in range(m):
            idx = ((j0 + a) * n_pix + pix).ravel()
            for d in range(m - a):
                band[d] += np.bincount(idx, (w[a] * w[a + d]).ravel(), size).reshape(n_bins, n_pix)
            cover += np.bincount(idx, w[a].ravel(), size).reshape(n_bins, n_pix)
            for c in range(y.shape[-1]):
                rhs[..., c] += np.bincount(idx, (w[a] * y0[..., c]).ravel(), size).reshape(n_bins, n_pix)
        if not keep_samples:  # the full-size solve needs only the normal equations
            return cls(None, None, None, band, rhs, cover, t0)
        return cls(w, j0, y0, band, rhs, cover, t0)

    @property
    def n_bins(self) -> int:
        return self.band.shape[1]

    def residual_sq(self, x: np.ndarray, c: int) -> float:
        """‖A x − y‖² of channel c, x (J, P), over the samples present."""
        pix = np.arange(x.shape[1])
        pred = np.zeros(self.first_bin.shape, np.float64)
        for a in range(len(self.weights)):
            pred += self.weights[a] * x[np.minimum(self.first_bin + a, self.n_bins - 1), pix]
        r = pred - self.samples[..., c]  # a missing sample has zero weight and zero value: no residual
        return float(np.sum(r * r))


def _huber_weights(g: np.ndarray, delta: float) -> np.ndarray:
    """IRLS weights of ρ_δ: 1 below δ, δ/|g| above (ρ_δ(g) = g² below δ, 2δ|g| − δ² above)."""
    a = np.abs(g)
    return np.where(a <= delta, 1.0, delta / np.maximum(a, 1e-12)).astype(np.float32)


def _huber(g: np.ndarray, delta: float) -> float:
    a = np.abs(g)
    return float(np.sum(np.where(a <= delta, a * a, 2 * delta * a - delta * delta)))


def _band_ldl(tb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched LDLᵀ of symmetric banded matrices: tb[d][j, p] = T_p[j, j + d] → (L[d][j, p] = L_p[j, j − d],
    D[j, p]); accumulated in float64."""
    b, n = len(tb) - 1, tb.shape[1]
    L = np.zeros_like(tb)
    D = np.empty(tb.shape[1:], np.float64)
    for j in range(n):
        for d in range(min(b, j), 0, -1):
            i = j - d
            acc = tb[d, i].astype(np.float64)
            for d2 in range(d + 1, min(b, j) + 1):
                acc -= L[d2, j] * L[d2 - d, i] * D[j - d2]
            L[d, j] = acc / D[i]
        acc = tb[0, j].astype(np.float64)
        for d in range(1, min(b, j) + 1):
            acc -= L[d, j] ** 2 * D[j - d]
        D[j] = np.maximum(acc, 1e-12)
    return L, D


def _band_solve(L: np.ndarray, D: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Solve L D Lᵀ z = r for every pixel (r: (J, P))."""
    b, n = len(L) - 1, len(D)
    z = r.astype(np.float64)
    for j in range(1, n):
        for d in range(1, min(b, j) + 1):
            z[j] -= L[d, j] * z[j - d]
    z /= D
    for j in range(n - 2, -1, -1):
        for d in range(1, min(b, n - 1 - j) + 1):
            z[j] -= L[d, j + d] * z[j + d]
    return z.astype(np.float32)


def _add_difference_operator(out: np.ndarray, v: np.ndarray, w: np.ndarray, axis: int) -> None:
    """out += Dᵀ W D v along ``axis`` (first differences, free ends)."""
    g = np.diff(v, axis=axis) * w
    hi, lo = [slice(None)] * v.ndim, [slice(None)] * v.ndim
    hi[axis], lo[axis] = slice(1, None), slice(None, -1)
    out[tuple(hi)] += g
    out[tuple(lo)] -= g


def _solve_channel(system: _System, c: int, lam_t: float, lam_s: float, delta: float, shape: tuple[int, int],
                   settings: DeconvolutionSettings) -> np.ndarray:
    """Channel c of the Huber-regularised estimate, (J, P), by IRLS."""
    hgt, wid = shape
    n_bins, m = system.n_bins, len(system.band)
    b = system.rhs[..., c]
    w_t = np.ones((n_bins - 1, hgt * wid), np.float32)
    w_x = np.ones((n_bins, hgt, wid - 1), np.float32)
    w_y = np.ones((n_bins, hgt - 1, wid), np.float32)
    x = None
    for _ in range(settings.irls_iterations):
        tb = system.band.copy()
        tb[0, :-1] += lam_t * w_t
        tb[0, 1:] += lam_t * w_t
        tb[1, :-1] -= lam_t * w_t
        tb[0] += 1e-6  # bins no sample saw and no neighbour ties down stay defined
        if lam_s > 0:  # the spatial terms' diagonal, so that the preconditioner sees them
            deg = np.zeros((n_bins, hgt, wid), np.float32)
            deg[:, :, 1:] += w_x
            deg[:, :, :-1] += w_x
            deg[:, 1:] += w_y
            deg[:, :-1] += w_y
            tb[0] += lam_s * deg.reshape(n_bins, -1)
        L, D = _band_ldl(tb)
        if lam_s == 0 or x is None:
            x = _band_solve(L, D, b)
        if lam_s > 0:
            x = _pcg(system, x, b, L, D, lam_t * w_t, lam_s * w_x, lam_s * w_y, shape, m, settings.cg_iterations)
        w_t = _huber_weights(np.diff(x, axis=0), delta)
        if lam_s > 0:
            xi = x.reshape(n_bins, hgt, wid)
            w_x, w_y = _huber_weights(np.diff(xi, axis=2), delta), _huber_weights(np.diff(xi, axis=1), delta)
    return x


def _pcg(system: _System, x: np.ndarray, b: np.ndarray, L: np.ndarray, D: np.ndarray, w_t: np.ndarray,
         w_x: np.ndarray, w_y: np.ndarray, shape: tuple[int, int], m: int, iterations: int) -> np.ndarray:
    """Conjugate gradient on (AᵀA + Dᵀ_t W_t D_t + Dᵀ_x W_x D_x + Dᵀ_y W_y D_y) x = Aᵀy from x, preconditioned by
    each pixel's own temporal system (the factor L, D)."""
    n_bins = len(b)
    band = system.band

    def apply(v: np.ndarray) -> np.ndarray:
        out = band[0] * v
        for d in range(1, m):
            out[:-d] += band[d, :-d] * v[d:]
            out[d:] += band[d, :-d] * v[:-d]
        _add_difference_operator(out, v, w_t, 0)
        vi, oi = v.reshape(n_bins, *shape), out.reshape(n_bins, *shape)
        _add_difference_operator(oi, vi, w_y, 1)
        _add_difference_operator(oi, vi, w_x, 2)
        return out

    r = b - apply(x)
    z = _band_solve(L, D, r)
    p, rz = z, float(np.sum(r * z, dtype=np.float64))
    for _ in range(iterations):
        q = apply(p)
        alpha = rz / max(float(np.sum(p * q, dtype=np.float64)), 1e-30)
        x = x + alpha * p
        r = r - alpha * q
        z = _band_solve(L, D, r)
        rz_new = float(np.sum(r * z, dtype=np.float64))
        p, rz = z + (rz_new / max(rz, 1e-30)) * p, rz_new
    return x


def l_curve_corner(residuals: np.ndarray, penalties: np.ndarray, lambdas: np.ndarray) -> float:
    """The λ of maximum curvature of (log residual, log penalty) along the log-λ grid (Hansen 1992)."""
    s = np.log(lambdas)
    a, b = np.log(np.maximum(residuals, 1e-30)), np.log(np.maximum(penalties, 1e-30))
    da, db = np.gradient(a, s), np.gradient(b, s)
    kappa = (da * np.gradient(db, s) - db * np.gradient(da, s)) / np.maximum((da * da + db * db) ** 1.5, 1e-30)
    return float(lambdas[int(np.argmax(np.where(np.isfinite(kappa), kappa, -np.inf)))])


def _choose_lambdas(t: np.ndarray, y: np.ndarray, ok: np.ndarray, shape: tuple[int, int], high_speed_hz: float,
                    exposure_s: float, delta: np.ndarray, settings: DeconvolutionSettings) -> tuple[np.ndarray, np.ndarray]:
    """(λ_t, λ_s) per channel, each the L-curve corner on a part of the data (module docstring)."""
    hgt, wid = shape
    n_ch = y.shape[-1]
    seen = np.nonzero(ok.sum(axis=0) > 2)[0]
    pix = np.random.default_rng(settings.seed).choice(seen, min(settings.lcurve_pixels, len(seen)), replace=False)
    pix.sort()
    sub = _System.build(t[:, pix], y[:, pix], ok[:, pix], high_speed_hz, exposure_s)
    grid_t = np.array(settings.lambda_t_grid)
    lam_t = np.empty(n_ch)
    for c in range(n_ch):
        fits = [_solve_channel(sub, c, lt, 0.0, delta[c], (1, len(pix)), settings) for lt in grid_t]
        lam_t[c] = l_curve_corner(np.array([sub.residual_sq(x, c) for x in fits]),
                                  np.array([_huber(np.diff(x, axis=0), delta[c]) for x in fits]), grid_t)
    side_y, side_x = min(settings.lcurve_crop_px, hgt), min(settings.lcurve_crop_px, wid)
    r0, c0 = (hgt - side_y) // 2, (wid - side_x) // 2
    crop = (np.arange(r0, r0 + side_y)[:, None] * wid + np.arange(c0, c0 + side_x)[None, :]).ravel()
    box = _System.build(t[:, crop], y[:, crop], ok[:, crop], high_speed_hz, exposure_s)
    grid_s = np.array(settings.lambda_s_grid)
    lam_s = np.empty(n_ch)
    for c in range(n_ch):
        fits = [_solve_channel(box, c, lam_t[c], ls * lam_t[c], delta[c], (side_y, side_x), settings)
                for ls in grid_s]
        spatial = [x.reshape(-1, side_y, side_x) for x in fits]
        lam_s[c] = lam_t[c] * l_curve_corner(
            np.array([box.residual_sq(x, c) for x in fits]),
            np.array([_huber(np.diff(x, axis=1), delta[c]) + _huber(np.diff(x, axis=2), delta[c]) for x in spatial]),
            grid_s)
    return lam_t, lam_s


def deconvolve_volume(volume: AlignedVolume, high_speed_hz: float, exposure_s: float,
                      regularisation: tuple[float, float] | None = None,
                      settings: DeconvolutionSettings = DeconvolutionSettings(),
                      log: Callable[[str], None] = lambda message: None) -> Deconvolution:
    """High-speed frames from overlapped box exposures at each pixel's own times. The result is a volume of
    instantaneous samples (bin middles t₀ + (j + ½)/h, common to all pixels), ready for
    :func:`pipeline.highspeed.volume.slice_volume`. ``regularisation``: fixed (λ_t, λ_s) instead of the L-curve rule;
    ``log`` hears of each step (a minute or more each at 640×480)."""
    _, hgt, wid = volume.times_s.shape
    t, y, ok = _sorted_samples(volume)
    n_ch = y.shape[-1]
    sigma = noise_sigma(y)
    delta = settings.huber_sigmas * sigma
    if regularisation is None:
        log("choosing λ_t and λ_s (L-curves on a subset)")
        lam_t, lam_s = _choose_lambdas(t, y, ok, (hgt, wid), high_speed_hz, exposure_s, delta, settings)
    else:
        lam_t, lam_s = np.full(n_ch, float(regularisation[0])), np.full(n_ch, float(regularisation[1]))
    system = _System.build(t, y, ok, high_speed_hz, exposure_s, keep_samples=False)
    del t, y, ok
    channels = []
    for c in range(n_ch):
        log(f"solving channel {c + 1} of {n_ch} (λ_t = {lam_t[c]:.3g}, λ_s = {lam_s[c]:.3g})")
        channels.append(_solve_channel(system, c, lam_t[c], lam_s[c], delta[c], (hgt, wid), settings))
    x = np.stack(channels, axis=-1)
    n_bins = system.n_bins
    bin_times = (system.t0_bins + np.arange(n_bins) + 0.5) / high_speed_hz
    supported = (system.cover > 0).reshape(n_bins, hgt, wid)
    # bins a pixel's samples never saw are extrapolation: their times are clamped to the pixel's first and
    # last seen bin, so that slicing stays inside what each pixel observed
    idx = np.arange(n_bins)[:, None, None]
    first = np.where(supported, idx, n_bins).min(axis=0)
    last = np.where(supported, idx, -1).max(axis=0)
    first = np.minimum(first, n_bins - 1)  # a pixel no sample saw: any bin, it stays not valid
    times = bin_times[np.clip(idx, first, np.maximum(last, first))]
    images = x.reshape(n_bins, hgt, wid, n_ch)
    volume = AlignedVolume(images.astype(np.float32), times, supported, np.arange(n_bins), bin_times)
    return Deconvolution(volume, tuple(map(float, lam_t)), tuple(map(float, lam_s)), tuple(map(float, sigma)))
