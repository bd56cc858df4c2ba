"""Scoring HDR mosaics against the truth (SIG05 §4.1): a render of a virtual wide camera with the mosaic's
field of view and resolution.

* **Alignment.** The bundle adjustment leaves the world's orientation free; the pipeline fixes it on the
  mount's design, which the built rig misses by its cameras' orientation errors. The rotation Q that best maps
  the true rotations onto the estimated ones (R̂_k ≈ R_k·Q) says where the mosaic looks: the mosaic is
  resampled into the truth camera by K·Qᵀ·K⁻¹.
* **Colour.** The mosaic's relative irradiance is in the cameras' own RGB and in units of the light box
  ("our final mosaics can be converted to another color space with one last transformation", SIG05 §4.1):
  one 3×3 matrix per method, least squares against the truth over the pixels it measured.
* **Scores** on luminance (Rec. 709 weights): the RMS log₂ error in stops over the measured pixels; the
  share of the mosaic's pixels with no usable measurement (every camera there clipped or underexposed); the
  dynamic range the measured pixels span in the truth (stops between its 0.1st and 99.9th percentiles).
"""

from __future__ import annotations

import numpy as np

from evaluation.truth import camera_radiance, load_rig

__all__ = ["align_to_truth", "score_mosaics", "LUMA"]

LUMA = np.array([0.2126, 0.7152, 0.0722])  #: Rec. 709 luminance weights of linear sRGB


def align_to_truth(capture_dir: str, rotations: dict[int, np.ndarray]) -> np.ndarray:
    """Q (3×3) with R̂_k ≈ R_k·Q over the registered cameras, R_k the true world → camera rotations."""
    rig = load_rig(capture_dir)
    m = sum(rig.cameras[k].R.T @ R for k, R in rotations.items())
    u, _, vt = np.linalg.svd(m)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def score_mosaics(truth_dir: str, capture_dir: str, rotations: dict[int, np.ndarray], K: np.ndarray,
                  mosaics: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[dict, np.ndarray, dict]:
    """``mosaics``: name → (irradiance (H, W, 3), weight (H, W), coverage (H, W)). Returns the scores, the
    truth (H, W, 3) linear radiance and each mosaic aligned and colour-mapped into it (NaN where unmeasured)."""
    import cv2  # noqa: PLC0415

    truth = camera_radiance(truth_dir, 0)
    h, w = truth.shape[:2]
    Q = align_to_truth(capture_dir, rotations)
    warp = K @ Q.T @ np.linalg.inv(K)  # truth pixel → mosaic pixel
    y_truth = truth @ LUMA
    scores = {"alignment_deg": float(np.degrees(np.arccos(np.clip((np.trace(Q) - 1) / 2, -1, 1)))),
              "truth_size": [w, h], "methods": {}}
    aligned = {}
    for name, (E, weight, cover) in mosaics.items():
        E_t = cv2.warpPerspective(np.nan_to_num(E), warp, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        w_t = cv2.warpPerspective(weight, warp, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        c_t = cv2.warpPerspective(cover.astype(np.float32), warp, (w, h),
                                  flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP)
        measured = (w_t > 1e-3) & (y_truth > 0)
        covered = c_t > 0
        M, *_ = np.linalg.lstsq(E_t[measured].astype(np.float64), truth[measured].astype(np.float64), rcond=None)
        mapped = np.where(measured[..., None], E_t @ M, np.nan).astype(np.float32)
        y = mapped[measured] @ LUMA
        ok = y > 0
        err = np.log2(y[ok] / y_truth[measured][ok])
        yt = y_truth[measured]
        scores["methods"][name] = {
            "log2_error_rms_stops": float(np.sqrt(np.mean(err**2))),
            "log2_error_median_abs_stops": float(np.median(np.abs(err))),
            "unmeasured_fraction": float((covered & ~measured).sum() / max(covered.sum(), 1)),
            "dynamic_range_stops": float(np.log2(np.percentile(yt, 99.9) / max(np.percentile(yt, 0.1), 1e-12))),
            "colour_matrix": M.T.tolist(),
        }
        aligned[name] = mapped
    scores["truth_dynamic_range_stops"] = float(np.log2(np.percentile(y_truth, 99.9)
                                                        / max(np.percentile(y_truth[y_truth > 0], 0.1), 1e-12)))
    return scores, truth, aligned
