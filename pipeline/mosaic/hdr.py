"""Pixels → relative irradiance, and how much to trust each (SIG05 §4.1: "we use our response curves and
the cameras' exposure durations to transform pixel values from the cameras into a floating point, relative
irradiance value", with "a confidence measure that is high for pixel values in the middle of the sensor
response and low for saturated or underexposed pixels, as well as being low for pixels at the edges of each
camera").

**The response curve**, per camera and channel, from a sweep of exposures of the light box (scene ``flat``:
uniform radiance, so every exposure gives one DN per channel; :func:`pipeline.calibration.calibrate.exposure_sweep`): the
pairs (DN, exposure) are the curve itself, knees included — the camera's DN for the light box's radiance
exposed that long. Inverted (monotone cubic interpolation, PCHIP, which follows a knee's curvature between
sweep points; below the sweep, the straight line of its linear part
down to its zero-exposure offset), a DN gives the *light-box-equivalent exposure*; divided by the frame's own
exposure it is the **relative irradiance** E, in units of the light box's radiance (1: as bright as the box).
The flat field (:mod:`pipeline.calibration.flatfield`) then divides the vignetting out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.calibration.radiometric import SATURATION_DN
from pipeline.calibration.whitecard import white_card_response

__all__ = ["InverseResponse", "inverse_response", "confidence", "USABLE_LOW_DN", "RAMP_DN", "EDGE_FRACTION"]

USABLE_LOW_DN = 16.0  #: below, underexposed: the sensors are "usable over 16–240" (CVPR04 §3.4)
RAMP_DN = 24.0  #: the confidence rises from 0 to 1 over this many DN inside the usable range (ours)
EDGE_FRACTION = 0.1  #: the confidence falls to 0 over this fraction of the image's smaller side at its edges


@dataclass(frozen=True)
class InverseResponse:
    """One camera's inverted response: per channel, increasing DN (``dn[c]``) and the light-box exposure that
    gives it (``exposure_s[c]``), interpolated by PCHIP; beyond the last point the line of the linear part
    continues (DN below the first point, its zero-exposure offset, give 0)."""

    dn: tuple[np.ndarray, np.ndarray, np.ndarray]
    exposure_s: tuple[np.ndarray, np.ndarray, np.ndarray]
    slope_dn_per_s: np.ndarray  #: (3,) the linear part's slope

    def irradiance(self, rgb: np.ndarray, exposure_s: float) -> np.ndarray:
        """(H, W, 3) float32 relative irradiance of a frame (8-bit RGB) exposed ``exposure_s``."""
        from scipy.interpolate import PchipInterpolator  # noqa: PLC0415

        v = np.asarray(rgb, np.float64)
        out = np.empty(v.shape, np.float32)
        for c in range(3):
            x, t = self.dn[c], self.exposure_s[c]
            e = PchipInterpolator(x, t, extrapolate=False)(np.clip(v[..., c], x[0], x[-1]))
            above = v[..., c] > x[-1]
            e[above] = t[-1] + (v[..., c][above] - x[-1]) / self.slope_dn_per_s[c]
            out[..., c] = e / exposure_s
        return out

    def to_json(self) -> dict:
        return {"dn": [d.tolist() for d in self.dn], "exposure_s": [t.tolist() for t in self.exposure_s],
                "slope_dn_per_s": self.slope_dn_per_s.tolist()}

    @classmethod
    def from_json(cls, d: dict) -> InverseResponse:
        return cls(tuple(np.array(x) for x in d["dn"]), tuple(np.array(x) for x in d["exposure_s"]),
                   np.array(d["slope_dn_per_s"]))


def inverse_response(exposures_s: np.ndarray, values: np.ndarray) -> InverseResponse:
    """One camera's :class:`InverseResponse` from a light-box sweep: ``values`` (n, 3) mean DN at each of
    ``exposures_s`` (n,). Saturated points (≥ :data:`~pipeline.calibration.radiometric.SATURATION_DN`) are left out; the
    curve starts at the linear part's offset (zero exposure)."""
    t = np.asarray(exposures_s, float)
    v = np.asarray(values, float)
    slopes, offsets = white_card_response(t, v[None])
    dn, ts = [], []
    for c in range(3):
        if not np.isfinite(slopes[0, c]) or slopes[0, c] <= 0:
            raise ValueError(f"channel {c}: the light-box sweep has fewer than two points in the linear range; "
                             "sweep more exposures")
        ok = v[:, c] < SATURATION_DN
        x = np.concatenate([[offsets[0, c]], v[ok, c]])
        y = np.concatenate([[0.0], t[ok]])
        order = np.argsort(y)
        x, y = np.maximum.accumulate(x[order]), y[order]
        keep = np.concatenate([[True], np.diff(x) > 1e-6])  # strictly increasing DN for the interpolation
        dn.append(x[keep])
        ts.append(y[keep])
    return InverseResponse(tuple(dn), tuple(ts), slopes[0].copy())


def confidence(rgb: np.ndarray) -> np.ndarray:
    """(H, W) float32 weight in [0, 1]: 0 where any channel is outside the usable 16–240 DN, rising to 1 over
    :data:`RAMP_DN` inside it, times a taper to 0 at the image's edges (over :data:`EDGE_FRACTION` of its
    smaller side)."""
    v = np.asarray(rgb, np.float32)
    lo = np.clip((v - USABLE_LOW_DN) / RAMP_DN, 0, 1).min(-1)
    hi = np.clip((SATURATION_DN - v) / RAMP_DN, 0, 1).min(-1)
    h, w = v.shape[:2]
    band = EDGE_FRACTION * min(h, w)
    y, x = np.arange(h)[:, None] + 0.5, np.arange(w)[None, :] + 0.5
    edge = np.clip(np.minimum(np.minimum(x, w - x), np.minimum(y, h - y)) / band, 0, 1)
    return (lo * hi * edge).astype(np.float32)
