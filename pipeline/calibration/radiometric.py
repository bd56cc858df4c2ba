"""Radiometric calibration, register side: configure gains and offsets (CVPR04 §3.4 step 1).

The SIGGRAPH 2005 white-card variant is in :mod:`pipeline.calibration.whitecard`.

Only images and the documented register semantics are used (:mod:`sensors.registers`):
a channel's output is DN ≈ offset + gain · s, with gain = 1 + code/16 and s the
signal per unit gain (∝ scene radiance). From one measurement with registers
(gain₀, offset₀): s = (DN − offset₀) / gain₀, so new registers act on the measured
greys as an affine map DN → offset + gain · (DN − offset₀) / gain₀.

**The target line for the greys (step 1).** CVPR04 §3.4: "We first adjust the sensor
gains and offsets so their outputs for the six grayscale patches on the chart best fit
a line that maps the brightest and darkest squares to RGB values of (220,220,220) and
(20,20,20)". The greys' reflectances are unknown, so their positions x̄ on the line are
taken from the cameras themselves: x̄_i = median over cameras of the normalised greys
(DN_i − DN_black)/(DN_white − DN_black), channel-averaged (:func:`grey_shape`); grey i's
target is t_i = t_b + (t_w − t_b) · x̄_i [DN] with t_b = 20, t_w = 220.

Per camera and channel the gain and offset minimise the least-squares misfit
Σ_i (offset + gain · s_i − t_i)² over the six greys (:func:`solve_registers`;
saturated greys, ≥ :data:`SATURATION_DN`, are left out). For a linear sensor whose
greys sit at the positions x̄ this hits the two end greys exactly (what the previous
end-grey solve did); for a nonlinear one (knees, mid-range curvature), or greys whose
positions differ slightly per channel, it spreads the misfit over all six greys instead
of putting it all on the middle four. Each capture gives a new measurement and
a new solve (a Newton step on the camera's slightly nonlinear, quantised, possibly
clipped response) until the registers stop changing. The reported fit residual
(:func:`grey_fit_residual`) is the RMS of DN − t over the six greys and three
channels — the quantity minimised; it measures the camera's nonlinearity relative to
the others.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from pipeline.calibration.colorchecker import (
    GREY_PATCHES,
    ColorCheckerLocation,
    find_colorchecker,
    measure_patches_raw,
)
from sensors.cfa import demosaic
from sensors.registers import GAIN_CODE_MAX, OFFSET_MAX_DN, Registers, analog_gain

__all__ = ["ConfigureResult", "CameraConfig", "configure_sensors", "solve_registers", "grey_shape",
           "grey_fit_residual", "grey_line_error", "GREY_TARGET_DARK_DN", "GREY_TARGET_BRIGHT_DN"]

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
    ``history``: (registers, line errors (2, 3) [DN] of :func:`grey_line_error`: white, black)
    per capture; ``grey_history``: the greys of each capture.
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


def _grey_targets(greys_c: np.ndarray, shape: np.ndarray | None, target_dark: float, target_bright: float,
                  saturation_dn: float) -> tuple[np.ndarray, np.ndarray]:
    """(points [DN], targets [DN]) of one channel's least-squares fit onto the target line.

    The unsaturated greys with their targets t_b + (t_w − t_b) · x̄; without ``shape`` the
    camera's own normalised greys are the positions (the fit then hits the end greys).
    Where fewer than two greys spanning ≥ 0.2 of the line are usable, the white and black
    with the white's signal taken as twice the measured one (the gain roughly halves).
    """
    dn = np.asarray(greys_c, float)
    if shape is None:
        if dn[0] >= saturation_dn:
            return np.array([dn[0] + (dn[0] - dn[-1]), dn[-1]]), np.array([target_bright, target_dark])
        shape = (dn - dn[-1]) / max(dn[0] - dn[-1], 1e-6)
    x = np.asarray(shape, float)
    use = dn < saturation_dn
    if use.sum() < 2 or np.ptp(x[use]) < 0.2:
        return np.array([dn[0] + (dn[0] - dn[-1]), dn[-1]]), np.array([target_bright, target_dark])
    return dn[use], target_dark + (target_bright - target_dark) * x[use]


def _fit_line(points: np.ndarray, targets: np.ndarray) -> tuple[float, float]:
    """(b, a) of the least-squares affine map targets ≈ a + b · points."""
    p = points - points.mean()
    b = float(p @ (targets - targets.mean()) / max(p @ p, 1e-9))
    return b, float(targets.mean() - b * points.mean())


def grey_line_error(greys: np.ndarray, shape: np.ndarray | None, target_dark: float = GREY_TARGET_DARK_DN,
                    target_bright: float = GREY_TARGET_BRIGHT_DN,
                    saturation_dn: float = SATURATION_DN) -> np.ndarray:
    """How far the registers are from the six-grey least-squares fit (CVPR04 §3.4 step 1).

    Parameters
    ----------
    greys : (6, 3) array
        Measured greys [DN], white → black, channels R, G, B.
    shape : (6,) array or None
        Grey positions x̄ on the target line (:func:`grey_shape`); None: the camera's own.
    target_dark, target_bright : float
        Target DN of the darkest and brightest grey (20, 220).
    saturation_dn : float
        Greys at or above it are left out of the fit.

    Returns
    -------
    (2, 3) array
        Per channel, DN − (a + b · DN) [DN] of the white (row 0) and black (row 1) grey, where
        DN → a + b · DN is the affine change of the output — what new gain and offset
        registers can do — that best fits the greys to the line (least squares). Zero at the
        best-fitting registers even for a nonlinear sensor; for a linear sensor whose greys
        have the positions x̄ it equals the end-grey errors (white − t_w, black − t_b).
    """
    out = np.empty((2, 3))
    for c in range(3):
        b, a = _fit_line(*_grey_targets(greys[:, c], shape, target_dark, target_bright, saturation_dn))
        out[:, c] = greys[[0, -1], c] - (a + b * greys[[0, -1], c])
    return out


def solve_registers(greys: np.ndarray, registers: Registers, target_dark: float,
                    target_bright: float, shape: np.ndarray | None = None,
                    saturation_dn: float = SATURATION_DN) -> tuple[Registers, np.ndarray]:
    """Integer registers whose outputs for the six greys best fit the target line (CVPR04 §3.4 step 1).

    Model, per channel c: the measured greys DN_i [DN] taken with (gain₀, offset₀) give the
    signals s_i = (DN_i − offset₀) / gain₀; new registers would read offset + gain · s_i.
    The continuous least-squares solution of min Σ_i (offset + gain · s_i − t_i)², with
    t_i = t_b + (t_w − t_b) · x̄_i the greys' targets [DN], is rounded to integer registers:
    of the gain codes around it, the one (with its best offset, rounded and clamped to
    0 … 127 DN) whose six-grey squared misfit is smallest.

    Parameters
    ----------
    greys : (6, 3) array
        Measured greys [DN], white → black, channels R, G, B, taken with ``registers``.
    registers : Registers
        The registers of that measurement (exposure and phase are kept).
    target_dark, target_bright : float
        Target DN of the black and white greys (t_b, t_w).
    shape : (6,) array, optional
        Grey positions x̄ on the line (:func:`grey_shape`, 1 = white … 0 = black). Without
        it the camera's own normalised greys are used, and the solution hits the two end
        greys (the least-squares fit of a linear sensor).
    saturation_dn : float
        DN from which the output is compressed or clipped (the response's upper knee):
        such greys are left out of the fit, which extrapolates from the others; with fewer
        than two usable greys the white's signal is taken as twice the measured one.

    Returns
    -------
    registers : Registers
        Integer, clamped gain codes (0 … 63, gain 1 + code/16) and offsets.
    predicted_error : (3,) array
        Per channel, the largest difference [DN] at the end greys between these integer
        registers and the continuous least-squares solution if the response is linear: the
        quantisation limit of :func:`grey_line_error` (a gain code step moves the
        white−black span by (t_w − t_b) / (16 + code) DN).
    """
    gains, offsets, predicted = [], [], []
    for c in range(3):
        g0, o0 = analog_gain(registers.gain[c]), registers.offset[c]
        points, targets = _grey_targets(greys[:, c], shape, target_dark, target_bright, saturation_dn)
        s = (points - o0) / g0
        b, a = _fit_line(s, targets)  # continuous optimum: gain b, offset a
        ends = (np.asarray(greys[[0, -1], c], float) - o0) / g0
        code = 16.0 * (b - 1.0)
        best = None
        for q in sorted({int(np.clip(q, 0, GAIN_CODE_MAX)) for q in range(int(np.floor(code)) - 1,
                                                                          int(np.ceil(code)) + 2)}):
            g = analog_gain(q)
            off = int(np.clip(np.round(np.mean(targets - g * s)), 0, OFFSET_MAX_DN))
            sse = float(np.sum((off + g * s - targets) ** 2))
            if best is None or sse < best[0] - 1e-9:
                best = (sse, q, off, float(np.abs(off + g * ends - (a + b * ends)).max()))
        predicted.append(best[3])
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


def _keep_best(cam: CameraConfig, note: str, shape: np.ndarray | None, target_dark: float,
               target_bright: float) -> None:
    """Go back to the registers (and greys) of the capture whose six greys fit the line best."""
    if shape is None:
        i = int(np.argmin([np.abs(e).max() for _, e in cam.history]))
    else:
        i = int(np.argmin(grey_fit_residual(np.stack(cam.grey_history), shape, target_dark, target_bright)))
    cam.registers, cam.greys, cam.note = cam.history[i][0], cam.grey_history[i], note


def _measure(cam: CameraConfig, raw: np.ndarray, cfa: str) -> bool:
    """One capture of a camera: find its chart on its first capture, measure its six greys. False when the
    camera is excluded (chart not found, greys out of view)."""
    cam.iterations += 1
    if cam.location is None:
        cam.location = find_colorchecker(demosaic(raw, cfa, "bilinear"))
        if cam.location is None:
            cam.status = "excluded: chart not found"
        elif not cam.location.visible[GREY_PATCHES].all():
            cam.status = "excluded: grey patches out of view"
        if cam.status != "ok":
            return False
    cam.greys = measure_patches_raw(raw, cam.location, cfa)[GREY_PATCHES]
    cam.grey_history.append(cam.greys)
    return True


def _step(cam: CameraConfig, shape, target_dark: float, target_bright: float, tolerance_dn: float) -> str:
    """One step of a camera's loop on its latest greys: "converged", "excluded", "stopped" (at the register
    quantisation limit, keeping its best capture) or "continue" (with new registers to capture)."""
    cam.history.append((cam.registers, grey_line_error(cam.greys, shape, target_dark, target_bright)))
    if np.all(np.abs(cam.history[-1][1]) <= tolerance_dn) and cam.greys.max() < SATURATION_DN:
        cam.converged = True
        return "converged"
    if np.any(cam.greys[0] <= cam.greys[-1]):
        cam.status = "excluded: white grey not brighter than black"
        return "excluded"
    new, predicted = solve_registers(cam.greys, cam.registers, target_dark, target_bright, shape)
    settled = (new.gain == cam.registers.gain
               and np.abs(np.subtract(new.offset, cam.registers.offset)).max() <= 1
               and np.abs(cam.history[-1][1]).max() <= predicted.max() + SETTLE_MARGIN_DN)
    tried = any(new == r for r, _ in cam.history)  # a cycle between neighbouring codes
    if tried or settled:  # quantisation / clamping limit
        _keep_best(cam, "stopped at the register quantisation limit", shape, target_dark, target_bright)
        return "stopped"
    cam.registers = new
    return "continue"


def configure_sensors(capture: Capture, cameras: int | Iterable[int], initial_registers: dict[int, Registers],
                      target_dark: float = GREY_TARGET_DARK_DN, target_bright: float = GREY_TARGET_BRIGHT_DN, max_iterations: int = 8,
                      tolerance_dn: float = 2.0, cfa: str = "BGGR",
                      locations: dict | None = None) -> ConfigureResult:
    """Iteratively set each camera's gains and offsets from ColorChecker captures (CVPR04 §3.4 step 1).

    Closed loop: capture, measure the six greys, update the registers with
    :func:`solve_registers` (per channel, the least-squares fit of all six greys to the
    line t_b + (t_w − t_b) · x̄, x̄ from :func:`grey_shape` of this capture's cameras), and
    capture again with the new registers, until each camera has converged or stopped.

    Parameters
    ----------
    capture : callable
        ``capture({camera: Registers}) -> {camera: (H, W) uint8 Bayer mosaic}`` of the
        ColorChecker scene; called once per iteration with the cameras still being adjusted.
    cameras : int or iterable of int
        The cameras to configure, by index (those a block of the rig streams), or their number n: cameras
        0 … n − 1.
    initial_registers : dict
        Starting registers per camera (exposure and phase are never changed).
    target_dark, target_bright : float
        DN [DN] of the target line at the black and white greys (20, 220).
    max_iterations : int
        Captures per camera at most.
    tolerance_dn : float
        A camera has converged [DN] when no grey is saturated and, in every channel, both
        :func:`grey_line_error` values (how far the white and black are from where the
        best-fitting registers would put them) are within this; for a linear sensor these
        are the end-grey errors.
    cfa : str
        CFA pattern, top-left first.
    locations : dict, optional
        Known chart locations per camera (e.g. found once and mapped through the geometric
        calibration's homographies); cameras not in it are searched on their first capture.

    Returns
    -------
    ConfigureResult
        Final registers, captures used, convergence, grey-line residual and status per camera
        ('ok' or 'excluded: <reason>'). A camera whose line errors cannot all get within
        ``tolerance_dn`` — a gain code step changes the span by 200/(16 + code) DN, ≈ 7 DN at
        code 12 — stops once its gains no longer change and its errors are at that limit
        (+ ``SETTLE_MARGIN_DN``), or when it would return to registers already tried; it
        keeps the registers of its best capture (smallest six-grey RMS misfit,
        :func:`grey_fit_residual`) and stays 'ok' with ``converged`` False and a ``note``.
    """
    cams = {k: CameraConfig(initial_registers[k]) for k in (range(cameras) if isinstance(cameras, int) else cameras)}
    for k, loc in (locations or {}).items():
        cams[k].location = loc
    active = set(cams)
    shape = None
    for _ in range(max_iterations):
        if not active:
            break
        raws = capture({k: cams[k].registers for k in sorted(active)})
        active -= {k for k in sorted(active) if not _measure(cams[k], np.asarray(raws[k]), cfa)}
        unsaturated = [c.greys for c in cams.values() if c.status == "ok" and c.greys is not None
                       and c.greys.max() < SATURATION_DN]  # every camera measured first: the shape uses them all
        shape = grey_shape(np.stack(unsaturated)) if unsaturated else None
        active -= {k for k in sorted(active)
                   if _step(cams[k], shape, target_dark, target_bright, tolerance_dn) != "continue"}
    for k in active:  # out of captures: never leave registers that were not measured
        _keep_best(cams[k], f"not converged in {max_iterations} captures", shape, target_dark, target_bright)
    measured = [k for k, c in cams.items() if c.status == "ok" and c.greys is not None]
    shape = grey_shape(np.stack([cams[k].greys for k in measured])) if measured else np.linspace(1, 0, 6)
    for k in measured:
        cams[k].residual_dn = float(grey_fit_residual(cams[k].greys, shape, target_dark, target_bright))
    return ConfigureResult(cams, shape, target_dark, target_bright)
