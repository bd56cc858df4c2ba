"""Hybrid synchronous/asynchronous aperture photography (SIG05 §6.2, fig. 12): a fast subject in a deep, dim
scene, sharp in time and deep in focus, from three apertures captured at once.

The array is split (:func:`checkerboard_roles`): the reference camera alone is the spatially narrow,
temporally wide aperture ``s`` (long exposure: everything in focus, the subject blurred by its motion); the
other cameras, in a checkerboard over their plane + parallax positions, are the wide, short aperture ``t``
(short exposures, synthetic aperture focused on the subject: no motion blur, everything off the focal plane
defocused) and the wide, long aperture ``w`` (long exposures, the same focus: both blurs). After normalising
each image to the reference's exposure (:func:`normalise_exposure`: the black level stays, the signal
scales; the vignetting is already divided out where the frames were loaded, :meth:`Calibration.correct`),

    I = I_s + I_t − I_w

keeps I_s's depth of field and I_t's sharp subject: the subject's motion blur is the same in I_s and I_w
(in focus in both), the defocus of the rest the same in I_t and I_w (same focus). I_t and I_w are point
samplings of the aperture from slightly different places, so their defocused regions alias differently and
the difference keeps the aliases. The **alias matte** (:func:`alias_matte`) removes them: each of I_w's
views is low-passed (the reconstruction filter, a Gaussian of σ = :data:`ALIAS_FILTER_SIGMA_PX`), and where
the views still disagree by more than the noise explains — variance across the views above
:data:`pipeline.aperture.matting.MATTE_FACTOR` times a photon-transfer line measured from the same variances
(:func:`pipeline.aperture.matting.noise_curve`) — the pixel is off the focal plane. Matted, I = I_s + m·(I_t − I_w):
the off-focus pixels are I_s's alone.

Host data only: the calibration (homographies, positions, registers) and the captured frames.
"""

from __future__ import annotations

import numpy as np

from common.errors import SensorError
from pipeline.aperture.matting import MATTE_FACTOR, noise_curve
from pipeline.aperture.refocus import FocalPlane, combine, refocus_homographies, warp_views
from pipeline.calibration.file import Calibration

__all__ = ["checkerboard_roles", "normalise_exposure", "alias_matte", "hybrid_aperture",
           "ALIAS_FILTER_SIGMA_PX", "ALIAS_GROW_PX"]

ALIAS_FILTER_SIGMA_PX = 2.0  #: σ of the reconstruction filter on I_w's samples, px (ours: the paper gives none)
ALIAS_GROW_PX = 2  #: the off-focus region is grown by this many pixels: an alias's fringe sits beside it


def checkerboard_roles(positions_m: dict[int, np.ndarray], reference: int, spacing_m: float) -> dict[int, str]:
    """Each camera's aperture: ``'s'`` the reference; of the others, on the grid of their (x, y) offsets from
    the reference in units of ``spacing_m``, ``'t'`` where column + row is odd (the reference's four
    neighbours among them), ``'w'`` where it is even."""
    if reference not in positions_m:
        raise SensorError(f"the reference camera {reference} has no calibrated position; run camarray calibrate")
    out = {}
    for k, p in positions_m.items():
        i, j = np.rint((np.asarray(p, float)[:2] - np.asarray(positions_m[reference], float)[:2]) / spacing_m)
        out[k] = "s" if k == reference else ("t" if int(i + j) % 2 else "w")
    return out


def normalise_exposure(cal: Calibration, camera: int, image: np.ndarray, ratio: float) -> np.ndarray:
    """Camera ``camera``'s calibrated frame (:meth:`Calibration.correct`: colour-corrected, flat-fielded by
    the switch) as the camera exposed ``ratio`` times as long would report it: the black level stays, the
    signal above it scales."""
    black = cal.black_dn(camera).astype(np.float32)
    return (black + (np.asarray(image, np.float32) - black) * np.float32(ratio)).astype(np.float32)


def alias_matte(views: np.ndarray, valid: np.ndarray, sigma_px: float = ALIAS_FILTER_SIGMA_PX,
                factor: float = MATTE_FACTOR, grow_px: int = ALIAS_GROW_PX) -> tuple[np.ndarray, np.ndarray]:
    """The in-focus matte (H, W) float (1 on the focal plane, 0 off it) from one aperture's (K, H, W, 3)
    warped views and (K, H, W) validity; and the variance image it was thresholded from. Views are low-passed
    by a Gaussian (normalised by the filtered validity, so borders do not darken); a pixel is off focus where
    the brightness variance across the views that see it exceeds ``factor`` × the noise line."""
    import cv2  # noqa: PLC0415

    k = len(views)
    if k < 3:
        raise SensorError(f"an alias matte needs the views of at least 3 cameras (got {k})")
    brightness = np.where(valid, np.nan_to_num(views).mean(-1), 0).astype(np.float32)
    smooth = np.empty_like(brightness)
    for i in range(k):
        num = cv2.GaussianBlur(brightness[i], (0, 0), sigma_px)
        den = cv2.GaussianBlur(valid[i].astype(np.float32), (0, 0), sigma_px)
        smooth[i] = num / np.maximum(den, 1e-6)
    n = valid.sum(0)
    seen = n >= 3
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(valid, smooth, 0).sum(0) / n
        var = np.where(valid, (smooth - mean) ** 2, 0).sum(0) / (n - 1)
    noise = noise_curve(mean[seen], var[seen], int(np.median(n[seen])))
    off = np.zeros(mean.shape, np.uint8)
    off[seen] = var[seen] > factor * noise
    if grow_px:
        off = cv2.dilate(off, np.ones((2 * grow_px + 1,) * 2, np.uint8))
    return (1 - off).astype(np.float32), np.where(seen, var, np.nan).astype(np.float32)


def hybrid_aperture(images: dict[int, np.ndarray], exposures_s: dict[int, float], roles: dict[int, str],
                    cal: Calibration, plane: FocalPlane, sigma_px: float = ALIAS_FILTER_SIGMA_PX) -> dict[str, np.ndarray]:
    """The pictures of SIG05 fig. 12 from one synchronous frame of every camera (colour-corrected float DN),
    each camera's exposure [s] and its aperture (:func:`checkerboard_roles`), focused on ``plane``: ``single``
    (I_s), ``short_sap`` (I_t), ``long_sap`` (I_w), ``hybrid`` (I_s + I_t − I_w), ``hybrid_matted`` (I_s +
    m·(I_t − I_w)), ``matte`` (m) and ``variance`` (what m was thresholded from); every image at the
    reference's exposure; ``sigma_px`` the alias matte's reconstruction filter."""
    ref = cal.reference
    if roles.get(ref) != "s" or ref not in images:
        raise SensorError(f"the reference camera {ref} must be the single aperture and have a frame")
    h, w = images[ref].shape[:2]
    H = refocus_homographies(cal, plane, (w, h))
    normalised = {k: normalise_exposure(cal, k, v, exposures_s[ref] / exposures_s[k]) for k, v in images.items()
                  if k in H}
    out = {"single": normalised[ref]}
    for role, name in (("t", "short_sap"), ("w", "long_sap")):
        group = {k: v for k, v in normalised.items() if roles.get(k) == role}
        if len(group) < 3:
            raise SensorError(f"aperture {role!r} has {len(group)} calibrated cameras; a synthetic aperture needs 3 "
                              "or more")
        views, valid = warp_views(group, H, (w, h))
        out[name] = combine(views, valid, "mean")[0]
        if role == "w":
            out["matte"], out["variance"] = alias_matte(views, valid, sigma_px)
    difference = np.nan_to_num(out["short_sap"] - out["long_sap"])  # where an aperture sees nothing: I_s alone
    out["hybrid"] = out["single"] + difference
    out["hybrid_matted"] = out["single"] + out["matte"][..., None] * difference
    return out
