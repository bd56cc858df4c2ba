"""Scoring overlapped low-light exposures and their temporal deconvolution (CVPR04 §6, fig. 11).

The low-light captures (the same cameras under :data:`LOW_LIGHT_FACTOR` of the light, exposures of 1 and k
high-speed frame times) are sliced, the long one also deconvolved, and each is compared with the ground
truth through the ideal camera, its colour map scaled by the light and by each exposure (the calibrated
response is linear in charge), in DN rescaled to the shortest exposure. Sharpness is the edge contrast kept
(:func:`edge_contrast`), which noise does not inflate.
"""

from __future__ import annotations

import numpy as np

from evaluation.highspeed.rupture import MOVING_ID
from evaluation.metrics import ideal_camera_dn, psnr_db
from evaluation.truth import GroundTruth
from pipeline.highspeed.reconstruct import Reconstruction
from pipeline.regions import centre_third
from sensors.registers import EXPOSURE_STEP_S

__all__ = ["score_overlap", "edge_contrast", "LOW_LIGHT_PRESET", "LOW_LIGHT_FACTOR"]

LOW_LIGHT_PRESET = "ov8610-low-light"  #: the same cameras under 1/8 of the light
LOW_LIGHT_FACTOR = 1 / 8


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def edge_contrast(frames: np.ndarray, ideal: np.ndarray, region) -> float:
    """How much of the ideal's edge contrast a reconstruction keeps inside ``region``: the projection of its
    spatial gradients on the ideal's, Σ ∇x·∇x̂ / Σ |∇x̂|² — 1 when as sharp, < 1 when blurred; noise,
    uncorrelated with the ideal's edges, adds nothing on average (a gradient magnitude would count it as
    sharpness)."""
    def grad(x):
        g = np.nan_to_num(x[(slice(None),) + region].mean(axis=-1))
        return np.diff(g, axis=1)[:, :, :-1], np.diff(g, axis=2)[:, :-1, :]

    (ey, ex), (iy, ix) = grad(frames), grad(ideal)
    return float(np.sum(ey * iy + ex * ix) / max(np.sum(iy * iy + ix * ix), 1e-9))


def score_overlap(recon: Reconstruction, gt: GroundTruth, colour_map: np.ndarray, calibrated_exposure_steps: int,
                  light: float = LOW_LIGHT_FACTOR) -> dict:
    """The ``overlapped`` part of ``scores.json``: every low-light sequence of ``recon`` against the ground
    truth; ``colour_map`` is the ideal camera at the calibration's exposure (``calibrated_exposure_steps``)."""
    names = [n for n in recon.sequences if n.startswith("lowlight-")]
    w, h = gt.rgb.shape[2], gt.rgb.shape[1]
    centre = centre_third((w, h))
    calibrated_exposure = calibrated_exposure_steps * EXPOSURE_STEP_S
    reference_exposure = min(recon.exposures_s[n] for n in names)
    result = {"light_factor": light, "compared_in": "DN rescaled to the shortest exposure (same light units)"}
    for name in names:
        sliced = recon.sequences[name]
        keep = [i for i, t in enumerate(sliced.times_s) if np.min(np.abs(gt.times_s - t)) < 1e-9]
        idx = [int(np.argmin(np.abs(gt.times_s - sliced.times_s[i]))) for i in keep]
        exposure = recon.exposures_s[name]
        M = colour_map.copy()
        M[:, :3] *= light * exposure / calibrated_exposure
        ideal = ideal_camera_dn(M, gt.rgb[idx])
        scale = reference_exposure / exposure  # compare signals in the same units
        seq = (sliced.frames[keep] - M[:, 3]) * scale + M[:, 3]
        ideal = (ideal - M[:, 3]) * scale + M[:, 3]
        subject = [(gt.ids[j] == MOVING_ID) for j in idx]
        ys, xs = np.nonzero(np.any(subject, axis=0))  # where the subject moves
        box = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
        result[name[len("lowlight-"):]] = {
            "exposure_s": exposure, "frames": len(idx),
            "psnr_center_db": _mean([psnr_db(seq[i][centre], ideal[i][centre], np.isfinite(seq[i][centre]).all(-1))
                                     for i in range(len(idx))]),
            "psnr_subject_db": _mean([psnr_db(seq[i], ideal[i], subject[i] & np.isfinite(seq[i]).all(-1))
                                      for i in range(len(idx)) if subject[i].any()]),
            "edge_contrast_center": edge_contrast(seq, ideal, centre),
            "edge_contrast_subject": edge_contrast(seq, ideal, box),
        }
    return result
