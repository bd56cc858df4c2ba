"""The sensor model: mean radiance over each row's exposure → the 8-bit Bayer frame the camera streams.

Per pixel, for its own CFA channel c only (the mosaic acts on the light), in order
(EMVA 1288's linear camera model plus the nonlinearity of a cheap sensor):

1. mean electrons μ = (M @ rgb)_c · exposure · relative illumination · (1 + PRNU);
2. photo-electrons ~ Poisson(μ) (by inverting its CDF at one uniform per pixel:
   :func:`poisson_by_inversion`), dark electrons ~ Poisson(dark current · exposure)
   (exact at low counts), plus the fixed DSNU pattern (e⁻); clipped to the full well;
3. read noise N(0, σ_r²) and row noise N(0, σ_row²) (one draw per row), e⁻;
4. linear DN = K · analog gain_c · electrons + offset_c (the gain and offset registers);
5. the camera's response curve; 6. ADC: round, clip to 0 … 2^bits − 1.

With ``cfg.noise = False`` steps 2–3 use the means and no fixed patterns: the
model is then deterministic and :func:`invert` recovers the radiance up to
quantisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special

from sensors.camera import CameraSensor
from sensors.registers import Registers
from sensors.response import apply_response, invert_response

__all__ = ["expose", "expose_electrons", "electrons", "mean_electrons", "invert", "Exposure", "poisson_by_inversion",
           "cornish_fisher_start"]


@dataclass
class Exposure:
    """Intermediate results of one frame (kept for tests and the EMVA simulation)."""

    electrons: np.ndarray  #: (H, W) after noise and full-well clipping, e⁻
    linear_dn: np.ndarray  #: (H, W) before the response curve
    raw: np.ndarray  #: (H, W) uint8/uint16 mosaic


def mean_electrons(cam: CameraSensor, radiance_rgb: np.ndarray, exposure_s: float) -> np.ndarray:
    """(H, W) mean photo-electrons of each pixel's own channel (no noise, no PRNU)."""
    weights = cam.pixel_weights(exposure_s)  # (H, W, 3): M[own channel] · exposure · illumination
    r = np.asarray(radiance_rgb, np.float32)
    return r[..., 0] * weights[..., 0] + r[..., 1] * weights[..., 1] + r[..., 2] * weights[..., 2]


def electrons(cam: CameraSensor, mu_photo: np.ndarray, exposure_s: float,
              rng: np.random.Generator | None) -> np.ndarray:
    """Electrons after shot noise, dark current, DSNU, full well, read and row noise."""
    cfg = cam.cfg
    mu = mu_photo * (1.0 + cam.prnu)
    dark = cam.dark_current_e_per_s * exposure_s
    if not cfg.noise or rng is None:
        return np.minimum(np.maximum(mu, 0) + dark, cfg.full_well_e)
    e = poisson_by_inversion(rng.random(np.shape(mu)), np.maximum(mu, 0.0)) + rng.poisson(dark, np.shape(mu))
    e = np.minimum(e + cam.dsnu_e, cfg.full_well_e)
    e += rng.normal(0.0, cam.read_noise_e, e.shape)
    if e.ndim == 2:  # images: one row-noise draw per row
        e += rng.normal(0.0, cfg.row_noise_e, (e.shape[0], 1))
    return e


CDF_MARGIN = 1e-9  #: a CDF step decided from P(K ≤ k) − P(K = k) only this far from u
PROVEN_MAX_LAMBDA = 1e8  #: above it the margin is not proof: P(K ≤ k) − P(K = k) drifts from P(K ≤ k − 1) by
#: about ε·√λ·ln λ (6e-13 at λ = 1e5, 1e-9 at 1e11); a full well is 1e4–1e5 e⁻, so only direct calls reach it


def poisson_by_inversion(u: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Poisson(λ) counts by inverting the CDF at one uniform ``u`` per pixel: the least k with P(K ≤ k) ≥ u
    (float64). Exact, and a continuous function of λ almost everywhere: a change of λ in its last bits — the
    renders of two CPUs differ there (Dr.Jit's LLVM back end compiles for the host) — moves a count only where
    u lies within that change of a step of the CDF, by one, and never shifts the random stream. NumPy's
    ``Generator.poisson`` is a rejection sampler whose number of draws depends on λ: one changed decision and
    every later pixel of the frame, and every later noise draw, took other numbers (0.02–0.08 dB on the suite's
    small run between an AVX2 and an AVX-512 render). Start: the Cornish–Fisher quantile
    λ + √λ·z + (z² − 1)/6, right at 98–99.9 % of the pixels; then steps of the exact CDF (``scipy.special.pdtr``)
    to the least k.

    The start is proven right with one exact CDF value, P(K ≤ k) ≥ u, and P(K ≤ k − 1) = P(K ≤ k) − P(K = k)
    below u by more than :data:`CDF_MARGIN` (the probability from ``gammaln``, which costs a tenth of a
    ``pdtr``), up to λ = :data:`PROVEN_MAX_LAMBDA`; every other pixel takes the exact steps (:func:`_settle`), so
    the counts are those of the exact steps everywhere (``tests/test_sensors.py`` compares them), in 0.6 of the
    time."""
    shape = np.shape(u)
    lam = np.broadcast_to(np.asarray(lam, np.float64), shape).ravel()
    u = np.asarray(u, np.float64).ravel()
    k = cornish_fisher_start(u, lam)
    at_k = special.pdtr(k, lam)
    with np.errstate(divide="ignore", invalid="ignore"):  # λ = 0: log 0 = −inf, a probability of 0
        below = at_k - np.exp(k * np.log(lam) - lam - special.gammaln(k + 1.0))
    proven = (at_k >= u) & ((k == 0) | (below < u - CDF_MARGIN)) & (lam <= PROVEN_MAX_LAMBDA)
    rest = np.flatnonzero(~proven)
    k[rest] = _settle(k[rest], lam[rest], u[rest])
    return k.reshape(shape)


def cornish_fisher_start(u: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """The start of :func:`poisson_by_inversion` (flat float64 ``u`` and ``lam``): the Cornish–Fisher quantile
    λ + √λ·z + (z² − 1)/6 at z = Φ⁻¹(u), rounded, at least 0."""
    z = special.ndtri(np.clip(u, 1e-300, 1.0 - 2.0**-53))
    return np.maximum(np.floor(lam + np.sqrt(lam) * z + (z * z - 1.0) / 6.0 + 0.5), 0.0)


def _settle(k: np.ndarray, lam: np.ndarray, u: np.ndarray) -> np.ndarray:
    """From the start ``k``, exact steps of the CDF to the least k with P(K ≤ k) ≥ u."""
    idx = np.flatnonzero(k > 0)  # step down while P(K ≤ k − 1) ≥ u
    while idx.size:
        down = special.pdtr(k[idx] - 1.0, lam[idx]) >= u[idx]
        idx = idx[down]
        k[idx] -= 1.0
        idx = idx[k[idx] > 0]
    idx = np.flatnonzero(special.pdtr(k, lam) < u)  # step up while P(K ≤ k) < u
    while idx.size:
        k[idx] += 1.0
        idx = idx[special.pdtr(k[idx], lam[idx]) < u[idx]]
    return k


def _per_pixel(values, channels):
    return np.asarray(values, float)[channels]


def expose(cam: CameraSensor, radiance_rgb: np.ndarray, registers: Registers,
           rng: np.random.Generator | None) -> Exposure:
    """One frame: ``radiance_rgb`` (H, W, 3) mean radiance over each row's exposure."""
    return expose_electrons(cam, mean_electrons(cam, radiance_rgb, registers.exposure_s), registers, rng)


def expose_electrons(cam: CameraSensor, mu_photo: np.ndarray, registers: Registers,
                     rng: np.random.Generator | None) -> Exposure:
    """Steps 2–6 from mean photo-electrons per pixel (e.g. a uniform EMVA 1288 illumination)."""
    e = electrons(cam, mu_photo, registers.exposure_s, rng)
    k = cam.conversion_gain_dn_per_e * _per_pixel(registers.gains(), cam.channels)
    linear = k * e + _per_pixel(registers.offset, cam.channels)
    top = 2**cam.cfg.bits - 1
    out = np.clip(np.round(apply_response(linear, cam.response)), 0, top)
    return Exposure(e, linear, out.astype(np.uint8 if cam.cfg.bits <= 8 else np.uint16))


def invert(cam: CameraSensor, raw: np.ndarray, registers: Registers) -> np.ndarray:
    """(H, W) radiance of each pixel's own channel, in units of that channel's on-axis
    electron rate per unit RGB (i.e. μ / (rate·exposure)); exact for the noise-free model
    up to quantisation and clipping."""
    k = cam.conversion_gain_dn_per_e * _per_pixel(registers.gains(), cam.channels)
    linear = invert_response(raw.astype(float), cam.response)
    e = (linear - _per_pixel(registers.offset, cam.channels)) / k
    e -= cam.dark_current_e_per_s * registers.exposure_s
    return e / (registers.exposure_s * cam.illumination)
