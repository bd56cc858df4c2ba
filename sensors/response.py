"""Response curves: DN before the ADC (linear in charge) → DN the camera outputs.

The papers' sensors are "usable over 16–240" and nonlinear near those ends
(CVPR04 §3.4). ``'ov8610-knee'``: identity between the two knees, compressive
beyond them (tanh shoulders that approach 0 and 2^bits − 1 without reaching
them), with a small mid-range curvature β; each camera draws its own knees
and β. ``'linear'``: identity (the ADC still clips). Every curve is strictly
increasing, so :func:`invert_response` exists.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ResponseCurve", "RESPONSES", "apply_response", "invert_response"]

RESPONSES = ("ov8610-knee", "linear")


@dataclass(frozen=True)
class ResponseCurve:
    """One camera's curve: ``kind`` from :data:`RESPONSES`, knees in DN, curvature β, full scale in DN."""

    kind: str
    low_knee_dn: float
    high_knee_dn: float
    curvature: float
    full_scale_dn: float


def _knee(y: np.ndarray, r: ResponseCurve) -> np.ndarray:
    lo, hi, top = r.low_knee_dn, r.high_knee_dn, r.full_scale_dn
    mid = (lo + hi) / 2
    half = (hi - lo) / 2
    # mid-range curvature that keeps both knees fixed: y + β·half·(1 − ((y − mid)/half)²)
    x = np.clip((y - mid) / half, -1.0, 1.0)
    out = y + r.curvature * half * (1.0 - x * x) * 0.25
    out = np.where(y > hi, hi + (top - hi) * np.tanh((y - hi) / (top - hi)), out)
    return np.where(y < lo, lo * (1.0 - np.tanh((lo - y) / lo)), out)


def apply_response(y_lin: np.ndarray, r: ResponseCurve) -> np.ndarray:
    """The camera's output (float DN, before rounding) for linear DN ``y_lin``."""
    if r.kind == "linear":
        return np.asarray(y_lin, float)
    if r.kind == "ov8610-knee":
        return _knee(np.asarray(y_lin, float), r)
    raise ValueError(f"unknown response {r.kind!r}; choose one of: {', '.join(RESPONSES)}")


def invert_response(y: np.ndarray, r: ResponseCurve, samples: int = 8192) -> np.ndarray:
    """Linear DN giving output ``y`` (numerical inverse on a dense monotone table)."""
    if r.kind == "linear":
        return np.asarray(y, float)
    grid = np.linspace(-4 * r.full_scale_dn, 5 * r.full_scale_dn, samples * 9)
    return np.interp(np.asarray(y, float), apply_response(grid, r), grid)
