"""The sensor model: mean radiance over each row's exposure → the 8-bit Bayer frame the camera streams.

Per pixel, for its own CFA channel c only (the mosaic acts on the light), in order
(EMVA 1288's linear camera model plus the nonlinearity of a cheap sensor):

1. mean electrons μ = (M @ rgb)_c · exposure · relative illumination · (1 + PRNU);
2. photo-electrons ~ Poisson(μ), dark electrons ~ Poisson(dark current · exposure)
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

from sensors.camera import CameraSensor
from sensors.registers import Registers
from sensors.response import apply_response, invert_response

__all__ = ["expose", "expose_electrons", "electrons", "mean_electrons", "invert", "Exposure"]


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
    e = rng.poisson(np.maximum(mu, 0.0)).astype(np.float64) + rng.poisson(dark, mu.shape)
    e = np.minimum(e + cam.dsnu_e, cfg.full_well_e)
    e += rng.normal(0.0, cam.read_noise_e, e.shape)
    if e.ndim == 2:  # images: one row-noise draw per row
        e += rng.normal(0.0, cfg.row_noise_e, (e.shape[0], 1))
    return e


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
