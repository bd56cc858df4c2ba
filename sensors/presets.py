"""Sensor presets: OV8610-class CMOS parameters with units and sources.

The papers give the array's *behaviour* (CVPR04 §3.1, §3.4; SIG05 §3–4): 8-bit
output usable over 16–240 and nonlinear near those ends, per-camera colour and
brightness differences, 205 µs exposure steps, per-channel gains and offsets
set by the host, MPEG-2 at 4 Mb/s. The OmniVision OV8610 datasheet gives the
format (640×480, 6.2 µm pixels, Bayer RGB, 8-bit output); the noise and
charge figures below are **this project's assumptions**, typical of 2003-era
3T VGA CMOS sensors with 6 µm pixels, marked "assumed". Every value is a
field of :class:`SensorConfig`, so a user can replace them with measurements.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from common.errors import SensorError

__all__ = ["SensorConfig", "VariationConfig", "SENSOR_PRESETS", "DEFAULT_SENSOR", "sensor_preset"]


DEFAULT_SENSOR = "ov8610"  #: the array's sensor: OmniVision OV8610 CMOS, 640×480 Bayer (CVPR04 §3.1; SIG05 §3)


@dataclass(frozen=True)
class VariationConfig:
    """Relative (σ) spreads of per-camera parameters, drawn once per camera (assumed)."""

    spectral_shift_nm: float = 4.0  #: σ of each channel's peak-wavelength shift, nm
    channel_gain_rel: float = 0.08  #: σ of each channel's sensitivity
    conversion_gain_rel: float = 0.04  #: σ of K
    default_gain_code: float = 4.0  #: σ of the factory gain codes
    default_offset_dn: float = 2.0  #: σ of the factory black level, DN
    knee_rel: float = 0.05  #: σ of the response knees
    curvature: float = 0.03  #: σ of the mid-range curvature β
    vignetting: float = 0.03  #: σ of the lens falloff coefficient
    noise_rel: float = 0.10  #: σ of read noise, DSNU, PRNU
    dark_current_rel: float = 0.20  #: σ of dark current


@dataclass(frozen=True)
class SensorConfig:
    """One sensor model. Units in the names; see the module docstring for sources."""

    name: str = DEFAULT_SENSOR
    cfa: str = "BGGR"  #: top-left-first CFA pattern (OV8610 raw Bayer RGB; order assumed)
    bits: int = 8  #: ADC resolution (OV8610 datasheet: 8-bit output)
    pixel_pitch_m: float = 6.2e-6  #: OV8610 datasheet
    f_number: float = 2.0  #: assumed for the array's M12 6 mm lenses
    peak_qe: float = 0.40  #: peak quantum efficiency of the green channel (assumed)
    full_well_e: float = 10_000.0  #: saturation charge, e⁻ (assumed)
    conversion_gain_dn_per_e: float = 0.0224  #: K at analog gain 1: 10 ke⁻ → 224 DN above black (assumed)
    read_noise_e: float = 15.0  #: temporal dark noise σ, e⁻ (assumed)
    row_noise_e: float = 2.0  #: per-row temporal noise σ, e⁻ (assumed)
    dark_current_e_per_s: float = 300.0  #: at room temperature, e⁻/s (assumed)
    dsnu_e: float = 6.0  #: dark signal non-uniformity σ, e⁻ (assumed)
    prnu: float = 0.015  #: photo-response non-uniformity σ, fraction (assumed)
    black_level_dn: float = 16.0  #: "usable over 16–240" (CVPR04 §3.4)
    white_knee_dn: float = 240.0  #: "usable over 16–240" (CVPR04 §3.4)
    response: str = "ov8610-knee"  #: response curve, see :mod:`sensors.response`
    lens_falloff: float = 0.15  #: extra relative-illumination loss at the image corner (assumed)
    radiance_scale_w_per_sr_m2_nm: float = 0.02  #: spectral radiance of Mitsuba RGB (1,1,1), flat spectrum
    qe_reference: str = "Nikon 5100 (NPL)"  #: measured curves in colour-science used as the template
    noise: bool = True  #: False: no temporal noise and no fixed patterns (deterministic, invertible)
    variation: VariationConfig = field(default_factory=VariationConfig)

    def replace(self, **kw) -> SensorConfig:
        return dataclasses.replace(self, **kw)



SENSOR_PRESETS: dict[str, SensorConfig] = {
    DEFAULT_SENSOR: SensorConfig(),
    "ov8610-linear": SensorConfig(name="ov8610-linear", response="linear"),
    # the same cameras under an eighth of the light (overlapped-exposure experiments, CVPR04 §6)
    "ov8610-low-light": SensorConfig(radiance_scale_w_per_sr_m2_nm=0.02 / 8),
    "ideal": SensorConfig(name="ideal", response="linear", noise=False,
                          variation=VariationConfig(**{f.name: 0.0 for f in dataclasses.fields(VariationConfig)}),
                          lens_falloff=0.0),
}


def sensor_preset(name: str) -> SensorConfig:
    """The preset called ``name``; :class:`SensorError` names the choices otherwise."""
    if name not in SENSOR_PRESETS:
        raise SensorError(f"unknown sensor preset {name!r}; choose one of: {', '.join(SENSOR_PRESETS)}")
    return SENSOR_PRESETS[name]
