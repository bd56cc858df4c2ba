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

**Memory.** The normal equations take about :data:`WORKING_BYTES_PER_CELL` bytes per (box overlap × (sample or
bin) × pixel): 11.2 GB for the fan's overlapped capture at 640×480. Above
:attr:`DeconvolutionSettings.memory_budget_bytes` the solve runs in bands of rows on one common bin grid, each
band with :attr:`DeconvolutionSettings.halo_rows` rows of its neighbours either side, and keeps its own rows.
The reweighted solve reaches at most 12 rows, but the conjugate-gradient steps' inner products are sums over
the band rather than the frame, so a banded solve is close to, not equal to, the whole-frame one
(``tests/test_highspeed.py`` bounds the difference); a volume within the budget is solved whole, as before.

The old solver assumed every pixel's samples sit exactly 1/h apart, filled missing samples with the temporal
mean, regularised time only, and used λ = 0.1 from a sweep scored on the fan.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from pipeline.highspeed.volume import AlignedVolume

__all__ = ["Deconvolution", "DeconvolutionSettings", "deconvolve_volume", "noise_sigma", "l_curve_corner",
           "working_memory_bytes", "peak_memory_bytes"]

#: peak memory of :func:`deconvolve_volume` per (box overlap × (sample or bin) × pixel), bytes: tracemalloc peak
#: 2.10 GB on the fan's low-light volume at 320×240 (104 samples, 149 bins, 6 overlaps per sample)
WORKING_BYTES_PER_CELL = 18.1
#: held over the whole frame while the bands are solved: each sample's time, value and validity in time order
#: (float64 + 3 float32 + bool), and the result's value, coverage, time and support per bin (3 float32 + float32
#: + float64 + bool)
OUTPUT_BYTES_PER_BIN_PIXEL = 12 + 4 + 8 + 1
#: a band's samples in time order while its system is built: time, value and validity copied (float64 + 3 float32
#: + bool) and the sort's order (int64), per sample and pixel
_SORTING_BYTES = 8 + 12 + 1 + 8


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
    #: the solve's working-memory budget, bytes: a volume whose normal equations need more is solved in bands
    #: of rows, each with ``halo_rows`` rows of its neighbours either side (module docstring, "Memory")
    memory_budget_bytes: int = 2 * 2**30
    #: rows shared with each neighbouring band: the solve's reach across rows is at most 3 px per reweighting
    #: step (one residual and two PCG products, each coupling 4-neighbours), 12 px in 4 steps
    halo_rows: int = 16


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
                         row_time_s: float, n_bins: int | None = None) -> int:
    """The memory the normal equations of ``n_samples`` frames at ``resolution`` need, bytes, solved whole:
    the bins span the samples plus one frame's rolling-shutter readout (each pixel's own times), or
    ``n_bins``."""
    w, h = resolution
    m = _bins_per_sample(exposure_s, high_speed_hz)
    if n_bins is None:
        n_bins = n_samples + int(np.ceil(h * row_time_s * high_speed_hz)) + m + 1
    return int(WORKING_BYTES_PER_CELL * m * (n_samples + n_bins) * w * h)


def peak_memory_bytes(n_samples: int, resolution: tuple[int, int], high_speed_hz: float, exposure_s: float,
                      row_time_s: float, settings: DeconvolutionSettings = DeconvolutionSettings()) -> int:
    """What :func:`deconvolve_volume` needs at most: the normal equations of its largest band (the whole
    frame within the budget)."""
    w, h = resolution
    m = _bins_per_sample(exposure_s, high_speed_hz)
    n_bins = n_samples + int(np.ceil(h * row_time_s * high_speed_hz)) + m + 1
    per_row = _bytes_per_row(n_samples, w, n_bins, high_speed_hz, exposure_s)
    r0, r1, a, b = max(_bands(h, per_row, settings), key=lambda band: band[3] - band[2])
    return int(per_row * (b - a) + w * h * n_bins * OUTPUT_BYTES_PER_BIN_PIXEL)


def _bytes_per_row(n_samples: int, width: int, n_bins: int, high_speed_hz: float, exposure_s: float) -> float:
    """What one row of a band costs while it is solved: its normal equations and its sorted samples."""
    return (working_memory_bytes(n_samples, (width, 1), high_speed_hz, exposure_s, 0.0, n_bins)
            + _SORTING_BYTES * n_samples * width)


def _bands(height: int, bytes_per_row: float, settings: DeconvolutionSettings) -> list[tuple[int, int, int, int]]:
    """The row bands of the solve: (first row, end row, first row with halo, end row with halo). One band —
    the whole frame — when it fits the budget; else bands whose rows with halo fit it."""
    if bytes_per_row * height <= settings.memory_budget_bytes:
        return [(0, height, 0, height)]
    halo = settings.halo_rows
    own = max(1, int(settings.memory_budget_bytes // bytes_per_row) - 2 * halo)
    return [(r0, min(height, r0 + own), max(0, r0 - halo), min(height, r0 + own + halo))
            for r0 in range(0, height, own)]


def noise_sigma(y: np.ndarray) -> np.ndarray:
    """(C,) robust noise σ (DN) per channel from samples in time order y (K, P, C), NaN = missing. The
    box-blurred signal is smooth across neighbouring samples; different cameras' noise is independent:
    d_k = y_k − (y_{k−1} + y_{k+1})/2 has variance 1.5 σ², σ = 1.4826 · median|d| / √1.5 (MAD)."""
    d = y[1:-1] - 0.5 * (y[:-2] + y[2:])
    return np.array([1.4826 * np.nanmedian(np.abs(d[..., c])) / np.sqrt(1.5) for c in range(y.shape[-1])])


def _flat(volume: AlignedVolume, pixels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples of the flat pixel indices ``pixels`` (a slice or an index array), in capture order: t (K, P)
    float64, y (K, P, C), and whether each is usable (valid, finite time and value)."""
    k = len(volume.times_s)
    t = volume.times_s.reshape(k, -1)[:, pixels].astype(np.float64)
    y = volume.images.reshape(k, -1, volume.images.shape[-1])[:, pixels]
    return t, y, volume.valid.reshape(k, -1)[:, pixels] & np.isfinite(t) & np.isfinite(y).all(axis=-1)


def _sorted_samples(volume: AlignedVolume, pixels=slice(None)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel of ``pixels`` (every pixel by default), samples in time order: t (K, P), y (K, P, C) with NaN
    where missing, ok (K, P). Each pixel is sorted on its own, so a part of the frame comes out as it would
    from the whole."""
    t, y, ok = _flat(volume, pixels)
    order = np.argsort(np.where(ok, t, np.inf), axis=0, kind="stable")  # missing samples last
    t = np.take_along_axis(t, order, axis=0)
    ok = np.take_along_axis(ok, order, axis=0)
    y = np.take_along_axis(y, order[..., None], axis=0).astype(np.float32)
    y[~ok] = np.nan
    return t, y, ok


def _frame_noise_sigma(volume: AlignedVolume, bands: list) -> np.ndarray:
    """:func:`noise_sigma` of the whole frame, from one band of rows at a time (the median of the same
    differences: the same value)."""
    wid = volume.times_s.shape[2]
    parts = []
    for r0, r1, _, _ in bands:
        _, y, _ = _sorted_samples(volume, slice(r0 * wid, r1 * wid))
        parts.append(np.abs(y[1:-1] - 0.5 * (y[:-2] + y[2:])).reshape(-1, y.shape[-1]))
    d = np.concatenate(parts)
    return np.array([1.4826 * np.nanmedian(d[:, c]) / np.sqrt(1.5) for c in range(d.shape[1])])


def _frame_grid(volume: AlignedVolume, bands: list, high_speed_hz: float, exposure_s: float) -> tuple[float, int]:
    """:meth:`_System.grid` of the whole frame, from one band of rows at a time."""
    wid = volume.times_s.shape[2]
    lo, hi = np.inf, -np.inf
    for r0, r1, _, _ in bands:
        t, _, ok = _flat(volume, slice(r0 * wid, r1 * wid))
        if ok.any():
            lo, hi = min(lo, float(t[ok].min())), max(hi, float(t[ok].max()))
    return _System.grid(np.array([[lo], [hi]]), np.ones((2, 1), bool), high_speed_hz, exposure_s)  # the extremes'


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

    @staticmethod
    def grid(t: np.ndarray, ok: np.ndarray, high_speed_hz: float, exposure_s: float) -> tuple[float, int]:
        """The bin grid of these samples: its origin t₀ (bins of 1/h, the earliest exposure start) and size."""
        start = (t - exposure_s / 2) * high_speed_hz
        t0 = float(np.floor(np.min(start[ok])))
        return t0, int(np.max(np.floor(start[ok] - t0))) + _bins_per_sample(exposure_s, high_speed_hz) + 1

    @classmethod
    def build(cls, t: np.ndarray, y: np.ndarray, ok: np.ndarray, high_speed_hz: float, exposure_s: float,
              keep_samples: bool = True, grid: tuple[float, int] | None = None) -> _System:
        """The system of samples t, y, ok on their own bin grid, or on ``grid`` (t₀, size) shared with others."""
        k, n_pix = ok.shape
        e = exposure_s * high_speed_hz
        m = _bins_per_sample(exposure_s, high_speed_hz)
        start = (t - exposure_s / 2) * high_speed_hz  # exposure starts, bins
        t0, n_bins = grid or cls.grid(t, ok, high_speed_hz, exposure_s)
        rel = np.where(ok, start - t0, 0.0)
        j0 = np.floor(rel).astype(np.int64)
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


def _choose_lambdas(volume: AlignedVolume, high_speed_hz: float, exposure_s: float, delta: np.ndarray,
                    settings: DeconvolutionSettings) -> tuple[np.ndarray, np.ndarray]:
    """(λ_t, λ_s) per channel, each the L-curve corner on a part of the data (module docstring)."""
    _, hgt, wid = volume.times_s.shape
    n_ch = volume.images.shape[-1]
    seen = np.nonzero(np.concatenate([_flat(volume, slice(r * wid, (r + 1) * wid))[2].sum(axis=0)
                                      for r in range(hgt)]) > 2)[0]
    pix = np.random.default_rng(settings.seed).choice(seen, min(settings.lcurve_pixels, len(seen)), replace=False)
    pix.sort()
    sub = _System.build(*_sorted_samples(volume, pix), high_speed_hz, exposure_s)
    grid_t = np.array(settings.lambda_t_grid)
    lam_t = np.empty(n_ch)
    for c in range(n_ch):
        fits = [_solve_channel(sub, c, lt, 0.0, delta[c], (1, len(pix)), settings) for lt in grid_t]
        lam_t[c] = l_curve_corner(np.array([sub.residual_sq(x, c) for x in fits]),
                                  np.array([_huber(np.diff(x, axis=0), delta[c]) for x in fits]), grid_t)
    side_y, side_x = min(settings.lcurve_crop_px, hgt), min(settings.lcurve_crop_px, wid)
    r0, c0 = (hgt - side_y) // 2, (wid - side_x) // 2
    crop = (np.arange(r0, r0 + side_y)[:, None] * wid + np.arange(c0, c0 + side_x)[None, :]).ravel()
    box = _System.build(*_sorted_samples(volume, crop), high_speed_hz, exposure_s)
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
    k, hgt, wid = volume.times_s.shape
    n_ch = volume.images.shape[-1]
    t0_bins, n_bins = _frame_grid(volume, [(r, r + 1, r, r + 1) for r in range(hgt)], high_speed_hz, exposure_s)
    bands = _bands(hgt, _bytes_per_row(k, wid, n_bins, high_speed_hz, exposure_s), settings)
    sigma = _frame_noise_sigma(volume, bands)
    delta = settings.huber_sigmas * sigma
    if regularisation is None:
        log("choosing λ_t and λ_s (L-curves on a subset)")
        lam_t, lam_s = _choose_lambdas(volume, high_speed_hz, exposure_s, delta, settings)
    else:
        lam_t, lam_s = np.full(n_ch, float(regularisation[0])), np.full(n_ch, float(regularisation[1]))
    x = np.empty((n_bins, hgt * wid, n_ch), np.float32)
    cover = np.empty((n_bins, hgt * wid), np.float32)
    for r0, r1, a, b in bands:
        inner = slice((r0 - a) * wid, (r1 - a) * wid)
        system = _System.build(*_sorted_samples(volume, slice(a * wid, b * wid)), high_speed_hz, exposure_s,
                               keep_samples=False, grid=(t0_bins, n_bins))
        where = f" in rows {r0}–{r1 - 1}" if len(bands) > 1 else ""
        for c in range(n_ch):
            log(f"solving channel {c + 1} of {n_ch}{where} (λ_t = {lam_t[c]:.3g}, λ_s = {lam_s[c]:.3g})")
            x[:, r0 * wid:r1 * wid, c] = _solve_channel(system, c, lam_t[c], lam_s[c], delta[c], (b - a, wid),
                                                        settings)[:, inner]
        cover[:, r0 * wid:r1 * wid] = system.cover[:, inner]
        del system
    bin_times = (t0_bins + np.arange(n_bins) + 0.5) / high_speed_hz
    supported = (cover > 0).reshape(n_bins, hgt, wid)
    # bins a pixel's samples never saw are extrapolation: their times are clamped to the pixel's first and
    # last seen bin, so that slicing stays inside what each pixel observed
    idx = np.arange(n_bins)[:, None, None]
    first = np.where(supported, idx, n_bins).min(axis=0)
    last = np.where(supported, idx, -1).max(axis=0)
    first = np.minimum(first, n_bins - 1)  # a pixel no sample saw: any bin, it stays not valid
    times = bin_times[np.clip(idx, first, np.maximum(last, first))]
    volume = AlignedVolume(x.reshape(n_bins, hgt, wid, n_ch), times, supported, np.arange(n_bins), bin_times)
    return Deconvolution(volume, tuple(map(float, lam_t)), tuple(map(float, lam_s)), tuple(map(float, sigma)))
