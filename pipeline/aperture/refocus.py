"""Synthetic aperture refocusing (SIG05 §6; Vaish et al. 2004, 2005): the array as one camera with a huge
aperture, focused on any plane after the fact.

A camera's homography to the reference (calibration, on the reference plane at Z0) aligns everything on
that plane. Plane + parallax (:func:`pipeline.geometric.parallax_positions`) says where everything else
goes: on the reference plane's own coordinates q (``plane_from_reference``: the board's squares), camera
k's ray to a point at depth Z lands ΔC_k·(1 − Z0/Z) from the reference camera's, ΔC_k the camera's offset
from the reference. Translating camera k's aligned image back by that amount focuses the array on depth Z
(**shift-and-add**: the shift ∝ offset × (1/Z − 1/Z0) in image terms). A plane tilted by (θx, θy) through
the point at depth Z on the board's centre ray (Vaish et al. 2005) has 1/Z affine in q: the shift becomes an
affine map of q, so every camera still needs only one homography

    H_k(plane) = G⁻¹ · B_k⁻¹ · G · H_k(Z0),   B_k(q) = q + (ΔC_k / u)·(1 − Z0/Z(q)),

G the reference pixels → plane units map and u one plane unit in metres. The warped views are combined
per pixel (:func:`combine`): their mean or median over the cameras that see the pixel, with the weight
(how many did) beside it, so the image borders do not darken (as light-field toolboxes normalise by a
weight channel). A focal stack is the same at a sequence of depths.

Host data only: the calibration and the streamed frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.errors import SensorError
from pipeline.calibration.file import Calibration
from pipeline.geometric import apply_homography
from pipeline.robust import nanmedian0

__all__ = ["FocalPlane", "refocus_homographies", "warp_views", "combine", "refocus", "COMBINERS",
           "MAX_TILT_DEG"]

COMBINERS = ("mean", "median")
MAX_TILT_DEG = 80.0  #: steeper, the plane runs nearly along the optical axes: nothing on it is in view twice


@dataclass(frozen=True)
class FocalPlane:
    """The plane to focus on: at ``depth_m`` where the reference camera's central ray meets it, tilted by
    ``tilt_x_deg`` (about the horizontal axis: a positive tilt takes the bottom of the view farther) and
    ``tilt_y_deg`` (about the vertical axis: a positive tilt takes the right farther). The tilt is taken
    relative to the reference plane as the reference camera sees it: exact when the reference camera faces
    the plane squarely; a reference camera aimed W0 off its own foot on the plane (a converged rig: W0 ≈ the
    reference's offset from the rig's centre) gets the slope off by a factor 1 − tan θ·W0/Z0 (0.2 % for a 20°
    tilt on the SIG05 rigs)."""

    depth_m: float
    tilt_x_deg: float = 0.0
    tilt_y_deg: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.depth_m) and self.depth_m > 0):
            raise SensorError(f"focal depth {self.depth_m!r} m must be in front of the cameras (> 0 m)")
        for name, t in (("x", self.tilt_x_deg), ("y", self.tilt_y_deg)):
            if not (math.isfinite(t) and abs(t) < MAX_TILT_DEG):
                raise SensorError(f"a plane tilted {t!r}° about {name} runs (nearly) along the optical axes; "
                                  f"tilt it less than ±{MAX_TILT_DEG:g}°")


def _check(cal: Calibration) -> None:
    if cal.plane_from_reference is None or not cal.positions_m:
        raise SensorError("this calibration has no plane + parallax positions (made before them); run camarray "
                          "calibrate again")


def refocus_homographies(cal: Calibration, plane: FocalPlane, resolution: tuple[int, int]) -> dict[int, np.ndarray]:
    """Camera → reference homography for every calibrated camera with a position, focusing on ``plane``."""
    _check(cal)
    G = np.asarray(cal.plane_from_reference, float)
    Gi = np.linalg.inv(G)
    z0, unit = float(cal.object_distance_m), float(cal.plane_unit_m)
    w, h = resolution
    centre = apply_homography(G, np.array([[w / 2, h / 2]]))[0]  # the tilt pivots on the reference image's centre
    g = np.array([math.tan(math.radians(plane.tilt_y_deg)), math.tan(math.radians(plane.tilt_x_deg))])
    # 1 − Z0/Z(q) = α + β·(q − centre) (module docstring), q in plane units
    alpha = 1.0 - z0 / plane.depth_m
    beta = g * unit / plane.depth_m
    corners = apply_homography(G, np.array([[0, 0], [w, 0], [0, h], [w, h]], float))
    inv_depth = (1 - alpha - (corners - centre) @ beta) / z0  # 1/Z at the view's corners
    if (inv_depth <= 0).any():
        raise SensorError(f"the tilted plane ({plane.tilt_x_deg:g}°, {plane.tilt_y_deg:g}°) through {plane.depth_m:g} m "
                          "passes behind the cameras inside the view; tilt it less or focus farther")
    out = {}
    for k, H in cal.homographies.items():
        if k not in cal.positions_m:
            continue
        # B maps the reference's plane point q to camera k's, q + ΔC_k/u·(1 − Z0/Z(q)), with Z(q) on the
        # reference camera's ray (exact for a tilted plane too); the view is warped by its inverse
        d = np.asarray(cal.positions_m[k], float) / unit
        B = np.eye(3)
        B[:2, :2] += np.outer(d, beta)
        B[:2, 2] += d * (alpha - beta @ centre)
        M = Gi @ np.linalg.inv(B) @ G @ np.asarray(H, float)
        out[k] = M / M[2, 2]
    return out


def warp_views(images: dict[int, np.ndarray], homographies: dict[int, np.ndarray],
               size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(K, H, W, C) float32 views in the reference image (NaN where a camera does not see) and (K, H, W)
    their validity, for the cameras in both ``images`` (H, W, C ≤ 4 channels) and ``homographies``."""
    import cv2  # noqa: PLC0415

    from pipeline.highspeed.volume import opencv_homography, taps_inside  # noqa: PLC0415

    keys = sorted(k for k in images if k in homographies)
    channels = np.shape(images[keys[0]])[-1]
    views = np.empty((len(keys), size[1], size[0], channels), np.float32)
    valid = np.empty((len(keys), size[1], size[0]), bool)
    for i, k in enumerate(keys):
        views[i] = cv2.warpPerspective(np.asarray(images[k], np.float32), opencv_homography(homographies[k]), size,
                                       flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        valid[i] = taps_inside(homographies[k], size)
    views[~valid] = np.nan
    return views, valid


def combine(views: np.ndarray, valid: np.ndarray, how: str = "mean") -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the ``how`` (mean or median) of the views that see it, and the weight: how many do.
    A pixel no view sees is NaN with weight 0."""
    if how not in COMBINERS:
        raise SensorError(f"unknown combiner {how!r}; choose one of: {', '.join(COMBINERS)}")
    weight = valid.sum(0).astype(np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        if how == "mean":
            image = np.where(valid[..., None], views, 0).sum(0) / weight[..., None]
        else:  # all-NaN pixels: NaN, weight 0
            image = nanmedian0(views)
    return image.astype(np.float32), weight


def refocus(images: dict[int, np.ndarray], cal: Calibration, plane: FocalPlane,
            how: str = "mean") -> tuple[np.ndarray, np.ndarray]:
    """The synthetic aperture image focused on ``plane`` from colour-corrected frames (one per camera, float
    DN) and the weight channel."""
    h, w = next(iter(images.values())).shape[:2]
    views, valid = warp_views(images, refocus_homographies(cal, plane, (w, h)), (w, h))
    return combine(views, valid, how)
