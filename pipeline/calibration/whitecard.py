"""White-card response matching (SIG05 §4.1): per camera and channel DN = offset + slope · exposure.

"Each iteration of our calibration routine takes images of a white target under
several different exposure levels ... calculates the slopes and offsets of the
sensor responses, then computes new settings to match a target response."
The exposure register is exact (205 µs steps), so the slope is the channel's
DN per second; matching slopes and offsets across cameras and channels matches
(and white-balances) their linear responses. Register semantics as in
:mod:`pipeline.calibration.radiometric`: DN ≈ offset + gain · s, gain = 1 + code/16.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.calibration.radiometric import GREY_TARGET_BRIGHT_DN, GREY_TARGET_DARK_DN
from sensors.registers import GAIN_CODE_MAX, OFFSET_MAX_DN, Registers

__all__ = ["white_card_response", "match_response", "ResponseMatch"]


def white_card_response(exposure_s: np.ndarray, values: np.ndarray, low_dn: float = GREY_TARGET_DARK_DN,
                        high_dn: float = 235.0) -> tuple[np.ndarray, np.ndarray]:
    """Per camera and channel line DN = offset + slope · exposure from a white card (SIG05 §4.1).

    Parameters
    ----------
    exposure_s : (n,) array
        Exposure durations [s].
    values : (n_cam, n, 3) array
        Mean white-card DN per camera, exposure and channel.
    low_dn, high_dn : float
        Only points inside [low_dn, high_dn] (the linear range: no knee, no saturation) are fitted.

    Returns
    -------
    slopes : (n_cam, 3) array
        DN/s; NaN where fewer than two points are usable.
    offsets : (n_cam, 3) array
        DN at zero exposure.
    """
    t = np.asarray(exposure_s, float)
    v = np.asarray(values, float)
    slopes = np.full(v.shape[::2], np.nan)
    offsets = np.full(v.shape[::2], np.nan)
    for k in range(v.shape[0]):
        for c in range(3):
            ok = (v[k, :, c] >= low_dn) & (v[k, :, c] <= high_dn)
            if np.unique(t[ok]).size >= 2:
                slopes[k, c], offsets[k, c] = np.polyfit(t[ok], v[k, ok, c], 1)
    return slopes, offsets


@dataclass
class ResponseMatch:
    """Corrections to a target response DN = target_offset + target_slope · exposure.

    ``gain_factor`` (n_cam, 3): multiply each channel's analog gain by it; ``offset_dn``
    (n_cam, 3): the offset register value (continuous) that then gives the target offset;
    ``registers``: the rounded, clamped register suggestions (None without current registers).
    """

    gain_factor: np.ndarray
    offset_dn: np.ndarray
    target_slope: float
    target_offset: float
    registers: list[Registers] | None


def match_response(slopes: np.ndarray, offsets: np.ndarray, exposure_s: np.ndarray,
                   registers: list[Registers] | None = None, target: str = "median",
                   target_dark: float = GREY_TARGET_DARK_DN, target_bright: float = GREY_TARGET_BRIGHT_DN) -> ResponseMatch:
    """Gains and offsets that give every camera and channel the same response (SIG05 §4.1).

    Parameters
    ----------
    slopes, offsets : (n_cam, 3) arrays
        From :func:`white_card_response` [DN/s, DN].
    exposure_s : (n,) array
        The exposures used [s].
    registers : list of Registers, optional
        Each camera's registers during the white-card captures (needed for suggestions).
    target : {'median', 'paper'}
        'median': the median slope and offset over all cameras and channels (one line for all
        channels: this white-balances). 'paper': the line mapping the shortest exposure to
        ``target_dark`` and the longest to ``target_bright``; its offset at zero exposure is
        negative unless the shortest exposure is ≪ the longest, and offset registers clamp at 0.

    Returns
    -------
    ResponseMatch
    """
    s, b = np.asarray(slopes, float), np.asarray(offsets, float)
    t = np.asarray(exposure_s, float)
    if target == "paper":
        ts = (target_bright - target_dark) / (t.max() - t.min())
        tb = target_dark - ts * t.min()
    elif target == "median":
        ts, tb = float(np.nanmedian(s)), float(np.nanmedian(b))
    else:
        raise ValueError(f"unknown target {target!r}; choose 'paper' or 'median'")
    factor = ts / s
    if registers is None:
        return ResponseMatch(factor, np.full_like(s, np.nan), ts, tb, None)
    off = np.asarray([r.offset for r in registers], float)
    new_off = tb - (b - off) * factor  # the part of the offset that scales with the gain (dark signal)
    suggestions = []
    for k, r in enumerate(registers):
        g = np.asarray(r.gains()) * factor[k]
        code = np.clip(np.round(16 * (g - 1)), 0, GAIN_CODE_MAX).astype(int)
        o = np.clip(np.round(new_off[k]), 0, OFFSET_MAX_DN).astype(int)
        suggestions.append(r.with_(gain=tuple(int(x) for x in code), offset=tuple(int(x) for x in o)))
    return ResponseMatch(factor, new_off, ts, tb, suggestions)
