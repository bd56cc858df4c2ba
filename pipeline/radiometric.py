"""Radiometric calibration, register side: configure gains and offsets (CVPR04 §3.4 step 1).

The SIGGRAPH 2005 white-card variant is in :mod:`pipeline.whitecard`.

Only images and the documented register semantics are used (:mod:`sensors.registers`):
a channel's output is DN ≈ offset + gain · s, with gain = 1 + code/16 and s the
signal per unit gain (∝ scene radiance). From one measurement with registers
(gain₀, offset₀): s = (DN − offset₀) / gain₀, and the registers that put two signals
s_b, s_w at DN t_b, t_w are gain = (t_w − t_b)/(s_w − s_b), offset = t_b − gain · s_b.
Repeating this after each capture is a Newton step on the camera's (slightly
nonlinear, quantised, possibly clipped) response.

**The target line for the greys (step 1).** The paper fits the six grey patches
to "a line that maps the brightest and darkest squares to 220 and 20". With two
registers per channel and a linear sensor, hitting the two end greys *is* the best
fit: the middle greys then lie on the line in scene radiance. The greys'
reflectances are unknown, so their ideal positions on the line are taken from the
cameras themselves: x̄_i = median over cameras of the normalised greys
(DN_i − DN_black)/(DN_white − DN_black) (channel-averaged). The reported fit
residual is the RMS of DN − (t_b + (t_w − t_b) · x̄) over the six greys and three
channels; it measures the camera's nonlinearity relative to the others.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.colorchecker import (
    GREY_PATCHES,
    ColorCheckerLocation,
    find_colorchecker,
    measure_patches_raw,
)
from sensors.cfa import demosaic
from sensors.registers import GAIN_CODE_MAX, OFFSET_MAX_DN, Registers, analog_gain

__all__ = ["ConfigureResult", "CameraConfig", "configure_sensors", "solve_registers", "grey_shape",
           "grey_fit_residual", "GREY_TARGET_DARK_DN", "GREY_TARGET_BRIGHT_DN"]

GREY_TARGET_DARK_DN = 20.0  #: the darkest grey's target: "a range of 20-220" (CVPR04 §3.4)
GREY_TARGET_BRIGHT_DN = 220.0  #: the brightest grey's target (CVPR04 §3.4)
SETTLE_MARGIN_DN = 1.0  #: measurement noise allowed above the quantisation limit when settling
SATURATION_DN = 240.0  #: the sensors are "usable over 16–240" (CVPR04 §3.4)
Capture = Callable[[dict[int, Registers]], dict[int, np.ndarray]]


@dataclass
class CameraConfig:
    """One camera's outcome of :func:`configure_sensors`.

    ``note``: why it stopped unconverged; ``greys``: (6, 3) greys [DN] measured with the final
    registers (white → black, R G B); ``residual_dn``: grey-line RMS residual [DN];
    ``history``: (registers, end-grey errors (2, 3) [DN]: white − t_w, black − t_b) per capture;
    ``grey_history``: the greys of each capture.
    """

    registers: Registers
    iterations: int = 0
    converged: bool = False
    status: str = "ok"
    note: str = ""
    residual_dn: float = float("nan")
    greys: np.ndarray | None = None
    location: ColorCheckerLocation | None = None
    history: list = field(default_factory=list)
    grey_history: list = field(default_factory=list)


@dataclass
class ConfigureResult:
    """Per camera :class:`CameraConfig`; ``shape``: (6,) grey positions x̄ on the target line."""

    cameras: dict[int, CameraConfig]
    shape: np.ndarray
    target_dark: float
    target_bright: float

    @property
    def registers(self) -> dict[int, Registers]:
        return {k: c.registers for k, c in self.cameras.items()}

    @property
    def included(self) -> list[int]:
        return [k for k, c in self.cameras.items() if c.status == "ok"]


def solve_registers(greys: np.ndarray, registers: Registers, target_dark: float,
                    target_bright: float, shape: np.ndarray | None = None,
                    saturation_dn: float = SATURATION_DN) -> tuple[Registers, np.ndarray]:
    """Registers that map the measured white and black greys onto the targets.

    Parameters
    ----------
    greys : (6, 3) array
        Measured greys [DN], white → black, channels R, G, B, taken with ``registers``.
    registers : Registers
        The registers of that measurement (exposure and phase are kept).
    target_dark, target_bright : float
        Desired DN of the black and white greys.
    shape : (6,) array, optional
        Grey positions on the line (:func:`grey_shape`). Where the white is at or above
        ``saturation_dn`` its signal is extrapolated from the brightest unsaturated grey
        with it; without it (or no usable grey) the white's signal is taken as twice the
        measured one (the gain roughly halves).
    saturation_dn : float
        DN from which the output is compressed or clipped (the response's upper knee).

    Returns
    -------
    registers : Registers
        Integer, clamped gain codes and offsets; of the two gain codes around the
        continuous solution, the one whose (re-centred) end errors are smaller.
    predicted_error : (3,) array
        The largest end-grey error [DN] these registers leave per channel if the response
        is linear: the quantisation limit (a gain code step moves the white−black span by
        (t_w − t_b) / (16 + code) DN).
    """
    gains, offsets, predicted = [], [], []
    for c in range(3):
        g0, o0 = analog_gain(registers.gain[c]), registers.offset[c]
        s = (greys[:, c] - o0) / g0
        s_w, s_b = s[0], s[-1]
        if greys[0, c] >= saturation_dn:
            usable = np.flatnonzero((greys[:, c] < saturation_dn) & (shape > 0.2)) if shape is not None else []
            j = usable[0] if len(usable) else None
            s_w = s_b + (s[j] - s_b) / shape[j] if j is not None else s_b + 2 * (s_w - s_b)
        span = max(s_w - s_b, 1e-3)
        code = 16.0 * ((target_bright - target_dark) / span - 1.0)
        best = None
        for q in {int(np.clip(np.floor(code), 0, GAIN_CODE_MAX)), int(np.clip(np.ceil(code), 0, GAIN_CODE_MAX))}:
            g = analog_gain(q)
            off = int(np.clip(np.round(0.5 * (target_dark - g * s_b + target_bright - g * s_w)), 0, OFFSET_MAX_DN))
            err = max(abs(off + g * s_b - target_dark), abs(off + g * s_w - target_bright))
            if best is None or err < best[0]:
                best = (err, q, off)
        predicted.append(best[0])
        gains.append(best[1])
        offsets.append(best[2])
    return registers.with_(gain=tuple(gains), offset=tuple(offsets)), np.array(predicted)


def grey_shape(greys: np.ndarray) -> np.ndarray:
    """(6,) median over cameras of the channel-averaged normalised greys (1 = white … 0 = black).

    ``greys``: (n_cam, 6, 3) [DN]. Cameras whose greys are not ordered are skipped.
    """
    g = np.asarray(greys, float)
    norm = (g - g[:, -1:, :]) / (g[:, :1, :] - g[:, -1:, :])
    ok = np.all(np.diff(g, axis=1) < 0, axis=(1, 2))
    if not ok.any():
        return np.linspace(1.0, 0.0, g.shape[1])
    return np.median(norm[ok].mean(axis=2), axis=0)


def grey_fit_residual(greys: np.ndarray, shape: np.ndarray, target_dark: float = GREY_TARGET_DARK_DN,
                      target_bright: float = GREY_TARGET_BRIGHT_DN) -> np.ndarray:
    """RMS [DN] over greys and channels of greys − target line (…, 6, 3) → (…)."""
    t = target_dark + (target_bright - target_dark) * np.asarray(shape)
    return np.sqrt(np.mean((np.asarray(greys, float) - t[:, None]) ** 2, axis=(-2, -1)))


def _keep_best(cam: CameraConfig, note: str) -> None:
    """Go back to the registers (and greys) of the capture with the smallest end-grey error."""
    i = int(np.argmin([np.abs(e).max() for _, e in cam.history]))
    cam.registers, cam.greys, cam.note = cam.history[i][0], cam.grey_history[i], note


def configure_sensors(capture: Capture, n_cameras: int, initial_registers: dict[int, Registers],
                      target_dark: float = GREY_TARGET_DARK_DN, target_bright: float = GREY_TARGET_BRIGHT_DN, max_iterations: int = 8,
                      tolerance_dn: float = 2.0, cfa: str = "BGGR",
                      locations: dict | None = None) -> ConfigureResult:
    """Iteratively set each camera's gains and offsets from ColorChecker captures (CVPR04 §3.4 step 1).

    Parameters
    ----------
    capture : callable
        ``capture({camera: Registers}) -> {camera: (H, W) uint8 Bayer mosaic}`` of the
        ColorChecker scene; called once per iteration with the cameras still being adjusted.
    n_cameras : int
        Cameras are numbered 0 … n_cameras − 1.
    initial_registers : dict
        Starting registers per camera (exposure and phase are never changed).
    target_dark, target_bright : float
        DN wanted for the black and white greys.
    max_iterations : int
        Captures per camera at most.
    tolerance_dn : float
        A camera has converged when both end greys of every channel are within this of the targets.
    cfa : str
        CFA pattern, top-left first.
    locations : dict, optional
        Known chart locations per camera (e.g. found once and mapped through the geometric
        calibration's homographies); cameras not in it are searched on their first capture.

    Returns
    -------
    ConfigureResult
        Final registers, captures used, convergence, grey-line residual and status per camera
        ('ok' or 'excluded: <reason>'). A camera whose end greys cannot all get within
        ``tolerance_dn`` — a gain code step changes the span by 200/(16 + code) DN, ≈ 7 DN at
        code 12 — stops once its gains no longer change and its errors are at that limit
        (+ ``SETTLE_MARGIN_DN``), or when it would return to registers already tried; it
        keeps the registers of its best capture and stays 'ok' with ``converged`` False
        and a ``note``.
    """
    cams = {k: CameraConfig(initial_registers[k]) for k in range(n_cameras)}
    for k, loc in (locations or {}).items():
        cams[k].location = loc
    active = set(cams)
    for _ in range(max_iterations):
        if not active:
            break
        raws = capture({k: cams[k].registers for k in sorted(active)})
        for k in sorted(active):  # measure every camera first: the shape uses them all
            cam = cams[k]
            cam.iterations += 1
            if cam.location is None:
                cam.location = find_colorchecker(demosaic(np.asarray(raws[k]), cfa, "bilinear"))
                if cam.location is None:
                    cam.status = "excluded: chart not found"
                elif not cam.location.visible[GREY_PATCHES].all():
                    cam.status = "excluded: grey patches out of view"
                if cam.status != "ok":
                    active.discard(k)
                    continue
            cam.greys = measure_patches_raw(np.asarray(raws[k]), cam.location, cfa)[GREY_PATCHES]
            cam.history.append((cam.registers, np.stack([cam.greys[0] - target_bright,
                                                         cam.greys[-1] - target_dark])))
            cam.grey_history.append(cam.greys)
        unsaturated = [c.greys for c in cams.values() if c.status == "ok" and c.greys is not None
                       and c.greys.max() < SATURATION_DN]
        shape = grey_shape(np.stack(unsaturated)) if unsaturated else None
        for k in sorted(active):
            cam = cams[k]
            if np.all(np.abs(cam.history[-1][1]) <= tolerance_dn):
                cam.converged = True
                active.discard(k)
            elif np.any(cam.greys[0] <= cam.greys[-1]):
                cam.status = "excluded: white grey not brighter than black"
                active.discard(k)
            else:
                new, predicted = solve_registers(cam.greys, cam.registers, target_dark, target_bright, shape)
                settled = (new.gain == cam.registers.gain
                           and np.abs(np.subtract(new.offset, cam.registers.offset)).max() <= 1
                           and np.abs(cam.history[-1][1]).max() <= predicted.max() + SETTLE_MARGIN_DN)
                tried = any(new == r for r, _ in cam.history)  # a cycle between neighbouring codes
                if tried or settled:  # quantisation / clamping limit
                    _keep_best(cam, "stopped at the register quantisation limit")
                    active.discard(k)
                else:
                    cam.registers = new
    for k in active:  # out of captures: never leave registers that were not measured
        _keep_best(cams[k], f"not converged in {max_iterations} captures")
    measured = [k for k, c in cams.items() if c.status == "ok" and c.greys is not None]
    shape = grey_shape(np.stack([cams[k].greys for k in measured])) if measured else np.linspace(1, 0, 6)
    for k in measured:
        cams[k].residual_dn = float(grey_fit_residual(cams[k].greys, shape, target_dark, target_bright))
    return ConfigureResult(cams, shape, target_dark, target_bright)
