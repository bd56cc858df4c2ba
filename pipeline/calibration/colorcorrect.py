"""Radiometric calibration, post-processing side (CVPR04 §3.4 step 2) and colour disagreement.

Step 2a: per camera and channel a lookup table maps the measured greys onto the
common target line (undoing what nonlinearity step 1 left); step 2b: per camera a
3×3 matrix maps its 24 LUT-corrected patches, least squares, onto the mean of the
included cameras. Cameras whose response is broken are flagged and left out of
the mean (:func:`flag_outliers`). :func:`delta_e_table` measures the inter-camera
disagreement in CIE ΔE2000.

Conventions: patch arrays are (n_cam, 24, 3) DN (R, G, B), greys are patches 18…23
(white → black); a CCM ``M`` acts on column vectors: corrected = values @ M.T.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from pipeline.calibration.colorchecker import GREY_PATCHES
from pipeline.calibration.radiometric import (
    GREY_TARGET_BRIGHT_DN,
    GREY_TARGET_DARK_DN,
    grey_fit_residual,
    grey_shape,
)

__all__ = ["LutFit", "fit_luts", "apply_lut", "fit_ccms", "apply_ccm", "flag_outliers",
           "ColourCalibration", "calibrate_colour", "delta_e_table", "dn_to_lab"]


def _colour():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour warns that matplotlib is missing
        import colour  # noqa: PLC0415
    return colour


@dataclass
class LutFit:
    """``luts`` (n_cam, 3, 256) output DN for input DN 0…255; ``targets`` (6,) grey targets [DN];
    ``monotone`` (n_cam, 3): whether the channel's greys were strictly ordered (else a linear fit)."""

    luts: np.ndarray
    targets: np.ndarray
    monotone: np.ndarray


def fit_luts(greys: np.ndarray, target_dark: float = GREY_TARGET_DARK_DN, target_bright: float = GREY_TARGET_BRIGHT_DN,
             shape: np.ndarray | None = None, mask: np.ndarray | None = None) -> LutFit:
    """Per camera and channel a monotone table taking the measured greys to the target line.

    Parameters
    ----------
    greys : (n_cam, 6, 3) array
        Measured greys [DN], white → black.
    target_dark, target_bright : float
        Line ends [DN] for the black and white greys.
    shape : (6,) array, optional
        Positions of the greys on the line (1 white … 0 black); default
        :func:`~pipeline.calibration.radiometric.grey_shape` of the ``mask``-ed cameras.
    mask : (n_cam,) bool array, optional
        Cameras that define the default shape.

    Returns
    -------
    LutFit
        PCHIP (monotone cubic) through the six points, extended beyond them linearly
        with the slope of the least-squares line; clipped to 0…255.
    """
    g = np.asarray(greys, float)
    mask = np.ones(len(g), bool) if mask is None else np.asarray(mask, bool)
    if shape is None:
        shape = grey_shape(g[mask])
    t = target_dark + (target_bright - target_dark) * np.asarray(shape, float)
    x = np.arange(256.0)
    luts = np.empty((len(g), 3, 256))
    mono = np.all(np.diff(g, axis=1) < 0, axis=1)
    for k in range(len(g)):
        for c in range(3):
            m = g[k, ::-1, c]  # ascending: black → white
            if not np.isfinite(m).all():  # not measured (camera excluded, greys out of view)
                luts[k, c] = np.nan
                continue
            slope, icpt = np.polyfit(m, t[::-1], 1)
            if not mono[k, c]:
                luts[k, c] = icpt + slope * x
                continue
            y = PchipInterpolator(m, t[::-1])(np.clip(x, m[0], m[-1]))
            y = np.where(x < m[0], t[-1] + slope * (x - m[0]), y)
            luts[k, c] = np.where(x > m[-1], t[0] + slope * (x - m[-1]), y)
    return LutFit(np.clip(luts, 0.0, 255.0), t, mono)  # NaN stays NaN


def apply_lut(values: np.ndarray, lut: np.ndarray) -> np.ndarray:
    """Apply one camera's (3, 256) table to (..., 3) DN (linear interpolation between entries)."""
    v = np.asarray(values, float)
    x = np.arange(lut.shape[1], dtype=float)
    return np.stack([np.interp(v[..., c], x, lut[c]) for c in range(3)], axis=-1)


def fit_ccms(patches: np.ndarray, mask: np.ndarray | None = None,
             use: np.ndarray | None = None) -> np.ndarray:
    """Per camera the least-squares 3×3 taking its patches onto the mean of the included cameras.

    Parameters
    ----------
    patches : (n_cam, 24, 3) array
        LUT-corrected patch means [DN].
    mask : (n_cam,) bool array, optional
        Cameras averaged into the reference (default all).
    use : (24,) bool array, optional
        Patches fitted (default all; e.g. 18 to hold 6 out).

    Returns
    -------
    (n_cam, 3, 3) array
        ``M`` with corrected = values @ M.T; patches not measured (NaN) are skipped;
        NaN for a camera with fewer than three.
    """
    p = np.asarray(patches, float)
    mask = np.ones(len(p), bool) if mask is None else np.asarray(mask, bool)
    use = np.ones(p.shape[1], bool) if use is None else np.asarray(use, bool)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a patch no included camera measured
        ref = np.nanmean(p[mask][:, use], axis=0) if mask.any() else np.full((use.sum(), 3), np.nan)
    out = np.full((len(p), 3, 3), np.nan)
    for k in range(len(p)):
        rows = np.isfinite(p[k, use]).all(axis=1) & np.isfinite(ref).all(axis=1)  # patches in view
        if rows.sum() >= 3:
            out[k] = np.linalg.lstsq(p[k, use][rows], ref[rows], rcond=None)[0].T
    return out


def apply_ccm(values: np.ndarray, ccm: np.ndarray) -> np.ndarray:
    """(..., 3) values @ ccm.T."""
    return np.asarray(values, float) @ np.asarray(ccm).T


def _robust_high(x: np.ndarray, ref: np.ndarray, z: float, floor: float) -> np.ndarray:
    """x above the median of ``ref`` by more than max(z · 1.4826 · MAD, floor)."""
    med = np.median(ref)
    mad = 1.4826 * np.median(np.abs(ref - med))
    return x - med > max(z * mad, floor)


def flag_outliers(greys: np.ndarray, patches_lut: np.ndarray, ccms: np.ndarray,
                  mask: np.ndarray | None = None, z: float = 4.0, floor_grey_dn: float = 3.0,
                  floor_fit_dn: float = 3.0, floor_ccm: float = 0.3) -> dict[int, str]:
    """Cameras whose response is broken, with the reason.

    Tests, each against the robust spread (median, MAD) of the ``mask``-ed cameras and
    with an absolute floor so that uniformly good cameras are never flagged:
    greys not strictly ordered in a channel; grey-line RMS residual [DN] (a nonlinear
    response); RMS residual of the CCM fit [DN]; Frobenius distance of the CCM from the
    median CCM (e.g. swapped channels, which a 3×3 can undo but which are a fault).

    Returns
    -------
    dict
        camera index → reason, for the flagged cameras only.
    """
    g, p = np.asarray(greys, float), np.asarray(patches_lut, float)
    mask = np.ones(len(g), bool) if mask is None else np.asarray(mask, bool)
    out: dict[int, str] = {}
    measured = np.isfinite(g).all(axis=(1, 2)) & np.isfinite(ccms).all(axis=(1, 2))
    mono = np.all(np.diff(g, axis=1) < 0, axis=(1, 2))
    for k in np.flatnonzero(~measured):
        out[int(k)] = "greys or patches not measured"
    for k in np.flatnonzero(measured & ~mono):
        out[int(k)] = "greys not ordered white → black"
    ok = mask & mono & measured
    if ok.sum() < 3:
        return out
    lin = grey_fit_residual(g, grey_shape(g[ok]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # unmeasured cameras: NaN
        ref = np.nanmean(p[ok], axis=0)
        fit = np.array([np.sqrt(np.nanmean((apply_ccm(p[k], ccms[k]) - ref) ** 2)) for k in range(len(p))])
    dist = np.linalg.norm(ccms - np.median(ccms[ok], axis=0), axis=(1, 2))
    for name, x, floor, unit in (("grey response nonlinear", lin, floor_grey_dn, " DN"),
                                 ("colour fit residual", fit, floor_fit_dn, " DN"),
                                 ("colour matrix far from the others", dist, floor_ccm, "")):
        for k in np.flatnonzero(_robust_high(x, x[ok], z, floor) & measured):
            out.setdefault(int(k), f"{name} ({x[k]:.2f}{unit}; median {np.median(x[ok]):.2f}{unit})")
    return out


@dataclass
class ColourCalibration:
    """Result of :func:`calibrate_colour`: tables, matrices, included cameras and reasons."""

    luts: np.ndarray  #: (n_cam, 3, 256)
    ccms: np.ndarray  #: (n_cam, 3, 3)
    targets: np.ndarray  #: (6,) grey targets, DN
    included: np.ndarray  #: (n_cam,) bool
    flagged: dict[int, str]
    corrected: np.ndarray  #: (n_cam, 24, 3) patches after LUT and CCM, DN

    def apply(self, camera: int, values: np.ndarray) -> np.ndarray:
        """Correct (..., 3) DN of one camera (LUT, then CCM)."""
        return apply_ccm(apply_lut(values, self.luts[camera]), self.ccms[camera])


def calibrate_colour(patches: np.ndarray, mask: np.ndarray | None = None, target_dark: float = GREY_TARGET_DARK_DN,
                     target_bright: float = GREY_TARGET_BRIGHT_DN, use: np.ndarray | None = None,
                     max_rounds: int = 4, **flag_kw) -> ColourCalibration:
    """Step 2: LUTs, CCMs and outlier rejection, repeated until the included set is stable.

    ``patches``: (n_cam, 24, 3) measured DN after step 1; ``mask``: cameras eligible
    (e.g. step 1's 'ok' ones); ``use``: patches the CCMs are fitted on; ``flag_kw``: passed
    to :func:`flag_outliers`. Flagged cameras still get a LUT and CCM (fitted to the others).
    """
    p = np.asarray(patches, float)
    included = np.ones(len(p), bool) if mask is None else np.asarray(mask, bool).copy()
    flagged: dict[int, str] = {}
    greys = p[:, GREY_PATCHES]
    for _ in range(max_rounds):
        lut = fit_luts(greys, target_dark, target_bright, mask=included)
        after = np.stack([apply_lut(p[k], lut.luts[k]) for k in range(len(p))])
        ccms = fit_ccms(after, included, use)
        new = {k: r for k, r in flag_outliers(greys, after, ccms, included, **flag_kw).items()
               if included[k]}
        if not new:
            break
        flagged.update(new)
        included[list(new)] = False
    corrected = np.stack([apply_ccm(after[k], ccms[k]) for k in range(len(p))])
    return ColourCalibration(lut.luts, ccms, lut.targets, included, flagged, corrected)


def dn_to_lab(values: np.ndarray) -> np.ndarray:
    """CIE Lab (D65) of (..., 3) camera DN, read as linear sRGB: RGB = DN / 255 → XYZ → Lab."""
    colour = _colour()
    xyz = colour.RGB_to_XYZ(np.asarray(values, float) / 255.0, "sRGB")
    d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    return colour.XYZ_to_Lab(xyz, d65)


def delta_e_table(patches: np.ndarray, mask: np.ndarray | None = None) -> dict:
    """ΔE2000 between each camera's patches and the mean of the included cameras.

    Parameters
    ----------
    patches : (n_cam, 24, 3) array
        Patch means [DN], treated as linear sRGB after dividing by 255 (no pedestal removed:
        the black grey's 20 DN counts as light), white point D65.
    mask : (n_cam,) bool array, optional
        Cameras forming the mean and the overall statistics (default all).

    Returns
    -------
    dict
        'per_patch' (n_cam, 24); 'per_camera_mean', 'per_camera_max' (n_cam,) for every camera;
        'mean', 'max': over the included cameras and all patches. Patches not measured (NaN)
        are left out of the means and maxima.
    """
    p = np.asarray(patches, float)
    mask = np.ones(len(p), bool) if mask is None else np.asarray(mask, bool)
    colour = _colour()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # NaN: patches not measured
        ref = dn_to_lab(np.nanmean(p[mask], axis=0))
        de = np.asarray(colour.delta_E(dn_to_lab(p), ref[None], method="CIE 2000"))
        return {"per_patch": de, "per_camera_mean": np.nanmean(de, axis=1),
                "per_camera_max": np.nanmax(de, axis=1),
                "mean": float(np.nanmean(de[mask])), "max": float(np.nanmax(de[mask]))}
