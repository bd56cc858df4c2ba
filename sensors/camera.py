"""One physical camera's sensor: its own spectral response, gains, curve, optics and fixed patterns.

:func:`draw_sensor` draws everything that differs between two cameras of the
same model from one ``numpy.random.Generator`` (spawned per camera from the
capture's root seed), so that uncalibrated cameras disagree in colour and
brightness as the paper's did (CVPR04 §3.4), and so that the same seed gives the
same camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.errors import SensorError
from sensors.cfa import cfa_channels
from sensors.presets import SensorConfig
from sensors.registers import GAIN_CODE_MAX, OFFSET_MAX_DN, Registers
from sensors.response import ResponseCurve
from sensors.spectral import camera_qe, rgb_to_electron_rate

__all__ = ["CameraSensor", "draw_sensor", "relative_illumination", "check_sensor_size"]

def relative_illumination(K: np.ndarray, resolution: tuple[int, int], lens_falloff: float) -> np.ndarray:
    """(H, W) cos⁴ of each pixel centre's field angle, times (1 − falloff · (r / r_corner)²)."""
    w, h = resolution
    v, u = np.mgrid[0:h, 0:w] + 0.5
    x = (u - K[0, 2]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    r2 = x * x + y * y
    cos4 = 1.0 / (1.0 + r2) ** 2  # cos θ = 1/√(1 + tan²θ)
    corner2 = ((w / 2) / K[0, 0]) ** 2 + ((h / 2) / K[1, 1]) ** 2
    return cos4 * (1.0 - lens_falloff * r2 / corner2)


@dataclass
class CameraSensor:
    """Everything one camera's sensor model needs (true values: the pipeline never reads them)."""

    cfg: SensorConfig
    electron_rate: np.ndarray  #: 3×3, electrons/s per unit linear-sRGB radiance, on axis
    conversion_gain_dn_per_e: float
    read_noise_e: float
    dark_current_e_per_s: float
    response: ResponseCurve
    factory_registers: Registers
    illumination: np.ndarray  #: (H, W) relative illumination (vignetting)
    dsnu_e: np.ndarray  #: (H, W) fixed dark-signal pattern, e⁻
    prnu: np.ndarray  #: (H, W) fixed gain pattern, fraction
    channels: np.ndarray  #: (H, W) CFA channel index
    qe: np.ndarray  #: (N, 3) quantum efficiency
    wavelengths_nm: np.ndarray

    def pixel_weights(self, exposure_s: float) -> np.ndarray:
        """(H, W, 3) float32: row of M for each pixel's channel × exposure × illumination (cached)."""
        key = float(exposure_s)
        if getattr(self, "_weights_key", None) != key:
            w = self.electron_rate[self.channels] * (exposure_s * self.illumination)[..., None]
            self._weights, self._weights_key = w.astype(np.float32), key
        return self._weights

    def summary(self) -> dict:
        """The drawn parameters as JSON-able data (for the manifest)."""
        return {
            "electron_rate_per_rgb": self.electron_rate.tolist(),
            "conversion_gain_dn_per_e": self.conversion_gain_dn_per_e,
            "read_noise_e": self.read_noise_e,
            "dark_current_e_per_s": self.dark_current_e_per_s,
            "response": vars(self.response),
            "factory_registers": self.factory_registers.to_json(),
            "dsnu_e": float(self.dsnu_e.std()),
            "prnu": float(self.prnu.std()),
            "vignetting_corner": float(self.illumination.min()),
        }


def check_sensor_size(resolution: tuple[int, int]) -> None:
    """A Bayer sensor needs at least one whole 2×2 CFA tile: refuse anything smaller."""
    w, h = resolution
    if w < 2 or h < 2:
        raise SensorError(f"a {w}x{h} image is smaller than one 2x2 Bayer tile, so the sensor model cannot "
                          "expose it; render at --resolution 2x2 or larger")


def draw_sensor(cfg: SensorConfig, K: np.ndarray, resolution: tuple[int, int],
                rng: np.random.Generator) -> CameraSensor:
    """Draw one camera's sensor. ``K`` is the camera's true intrinsic matrix (for field angles)."""
    check_sensor_size(resolution)
    v = cfg.variation
    w, h = resolution

    def spread(sigma, n=None):
        return rng.normal(0.0, sigma, n) if sigma > 0 else (np.zeros(n) if n else 0.0)

    wl, qe = camera_qe(cfg.qe_reference, cfg.peak_qe, spread(v.spectral_shift_nm, 3),
                       1.0 + spread(v.channel_gain_rel, 3))
    gains = np.clip(np.round(8 + spread(v.default_gain_code, 3)), 0, GAIN_CODE_MAX).astype(int)
    offsets = np.clip(np.round(cfg.black_level_dn + spread(v.default_offset_dn, 3)), 0, OFFSET_MAX_DN).astype(int)
    top = 2**cfg.bits - 1
    response = ResponseCurve(cfg.response, cfg.black_level_dn * (1 + spread(v.knee_rel)),
                             min(top - 1.0, cfg.white_knee_dn * (1 + spread(v.knee_rel) / 4)),
                             spread(v.curvature), float(top))
    falloff = max(0.0, cfg.lens_falloff + spread(v.vignetting))
    noise = 1 + spread(v.noise_rel, 3)
    patterns = rng.standard_normal((2, h, w))
    return CameraSensor(
        cfg=cfg,
        electron_rate=rgb_to_electron_rate(wl, qe, cfg),
        conversion_gain_dn_per_e=cfg.conversion_gain_dn_per_e * (1 + spread(v.conversion_gain_rel)),
        read_noise_e=cfg.read_noise_e * noise[0],
        dark_current_e_per_s=cfg.dark_current_e_per_s * max(0.0, 1 + spread(v.dark_current_rel)),
        response=response,
        factory_registers=Registers(tuple(int(g) for g in gains), tuple(int(o) for o in offsets), 3, 0.0),
        illumination=relative_illumination(K, resolution, falloff),
        dsnu_e=patterns[0] * cfg.dsnu_e * noise[1] if cfg.noise else np.zeros((h, w)),
        prnu=patterns[1] * cfg.prnu * noise[2] if cfg.noise else np.zeros((h, w)),
        channels=cfa_channels(cfg.cfa, h, w),
        qe=qe,
        wavelengths_nm=wl,
    )
