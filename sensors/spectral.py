"""From scene radiance (linear sRGB) to electrons per second in each CFA channel.

Chain (per camera, per channel c):

1. Mitsuba's RGB radiance is given a spectrum with Smits' (1999) RGB → spectrum
   basis (colour-science), scaled so that RGB (1, 1, 1) is a flat spectral
   radiance of ``radiance_scale_w_per_sr_m2_nm``;
2. the lens forms irradiance by the camera equation E = π L / (4 N²) on axis
   (vignetting is applied per pixel elsewhere);
3. photons per second on a pixel: E · A_pixel · λ / (h c), integrated against
   the channel's quantum efficiency QE_c(λ) — a measured camera's relative
   sensitivities (colour-science's ``MSDS_CAMERA_SENSITIVITIES``), scaled to
   ``peak_qe``, each channel's peak shifted and scaled per camera.

The result is a 3×3 matrix M with electrons/s = M @ rgb_radiance.
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = ["camera_qe", "rgb_to_electron_rate", "PLANCK_J_S", "LIGHT_SPEED_M_S", "wavelengths_nm"]

PLANCK_J_S = 6.62607015e-34  #: Planck constant, J·s (SI 2019, exact)
LIGHT_SPEED_M_S = 299_792_458.0  #: speed of light, m/s (exact)
_CACHE: dict = {}


def _colour():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour warns that matplotlib is missing
        import colour  # noqa: PLC0415

    return colour


def wavelengths_nm(reference: str) -> np.ndarray:
    return _template(reference)[0]


def _template(reference: str) -> tuple[np.ndarray, np.ndarray]:
    """(wavelengths nm, (N, 3) relative sensitivities R, G, B) of a measured camera."""
    if reference not in _CACHE:
        colour = _colour()
        if reference not in colour.MSDS_CAMERA_SENSITIVITIES:
            names = ", ".join(colour.MSDS_CAMERA_SENSITIVITIES)
            raise ValueError(f"unknown camera sensitivities {reference!r}; choose one of: {names}")
        msds = colour.MSDS_CAMERA_SENSITIVITIES[reference]
        _CACHE[reference] = (np.asarray(msds.wavelengths, float), np.asarray(msds.values, float))
    return _CACHE[reference]


def camera_qe(reference: str, peak_qe: float, shift_nm=(0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0)):
    """(wavelengths, (N, 3) QE) of one camera: the template, each channel shifted and scaled.

    The template is normalised so that its green channel peaks at ``peak_qe``.
    """
    wl, s = _template(reference)
    s = s / s[:, 1].max()
    qe = np.stack([np.interp(wl - shift_nm[c], wl, s[:, c], left=0.0, right=0.0) * scale[c]
                   for c in range(3)], axis=1)
    return wl, np.clip(qe * peak_qe, 0.0, 1.0)


def _smits_basis(wl: np.ndarray) -> np.ndarray:
    """(N, 3) spectra of unit linear-sRGB red, green and blue (Smits 1999)."""
    key = ("smits", tuple(wl))
    if key not in _CACHE:
        recovery = _colour().recovery
        cols = []
        for rgb in np.eye(3):
            sd = recovery.RGB_to_sd_Smits1999(rgb)
            cols.append(np.interp(wl, np.asarray(sd.wavelengths), np.asarray(sd.values)))
        _CACHE[key] = np.stack(cols, axis=1)
    return _CACHE[key]


def rgb_to_electron_rate(wl: np.ndarray, qe: np.ndarray, cfg) -> np.ndarray:
    """3×3 M: electrons/s in channels (R, G, B) = M @ linear-sRGB radiance, on the optical axis."""
    basis = _smits_basis(wl) * cfg.radiance_scale_w_per_sr_m2_nm  # W·sr⁻¹·m⁻²·nm⁻¹ per unit RGB
    irradiance = basis * np.pi / (4.0 * cfg.f_number**2)  # W·m⁻²·nm⁻¹
    photon_energy = PLANCK_J_S * LIGHT_SPEED_M_S / (wl * 1e-9)  # J
    photons = irradiance * cfg.pixel_pitch_m**2 / photon_energy[:, None]  # photons·s⁻¹·nm⁻¹
    dwl = np.gradient(wl)
    return np.einsum("nc,ni,n->ci", qe, photons, dwl)
