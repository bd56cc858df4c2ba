"""Scoring HDR mosaics against the truth (SIG05 §4.1): a render of a virtual wide camera with the mosaic's
field of view and resolution.

* **Alignment.** The bundle adjustment leaves the world's orientation free; the pipeline fixes it on the
  mount's design, which the built rig misses by its cameras' orientation errors. The rotation Q that best maps
  the true rotations onto the estimated ones (R̂_k ≈ R_k·Q) says where the mosaic looks: the mosaic is
  resampled into the truth camera by K·Qᵀ·K⁻¹.
* **Colour.** The mosaic's relative irradiance is in the cameras' own RGB and in units of the light box
  ("our final mosaics can be converted to another color space with one last transformation", SIG05 §4.1):
  one 3×3 matrix per method, least squares against the truth over the pixels it measured.
* **HDR-FLIP** (``flip-evaluator``, NVIDIA's perceptual difference of HDR images, over a range of exposures),
  with **one fixed exposure range for every method** — FLIP's own choice for the truth, computed once — so
  the methods are judged alike; unmeasured pixels count as black.
* **Scores** on luminance (Rec. 709 weights): the RMS log₂ error in stops over the measured pixels; the
  share of the mosaic's pixels with no usable measurement (every camera there clipped or underexposed); the
  dynamic range measured: the stops between the 0.1st and 99.9th percentiles of the truth's radiance over the
  pixels the mosaic got right (within :data:`GOOD_STOPS`); and each camera's registration error, the angle
  between its estimated and its true pixel rays (after the alignment) in mosaic pixels
  (:func:`registration_errors_px`: no parallax in it).
* **Effective resolution** (:func:`score_resolution`): the ISO 12233 slanted-edge SFR (:mod:`pipeline.mosaic.sfr`) of
  the vista's chart — a black square tilted 5° on a grey board — in the truth, in every mosaic and in one
  camera of the rig (the one that sees it nearest its centre): MTF50 and the effective pixels (MTF10 limit;
  SIG05 §4.1: one camera resolves "about 400 pixels horizontally, not 640").
* **Lens calibration** (:func:`score_lens_calibration`): what the lens chart measured of every camera's glare,
  blur and distortion against the rig's truth.
"""

from __future__ import annotations

import numpy as np

from evaluation.truth import camera_radiance, load_config, load_rig

__all__ = ["align_to_truth", "registration_errors_px", "score_registration", "inset_regions", "score_insets", "INSETS", "score_mosaics", "in_truth_pixels", "score_resolution", "score_lens_calibration",
           "brightness_drift_stops", "LUMA"]

LUMA = np.array([0.2126, 0.7152, 0.0722])  #: Rec. 709 luminance weights of linear sRGB
GOOD_STOPS = 0.5  #: a pixel within this of the truth counts as measured right, for the dynamic range
RAY_GRID = 5  #: rays are compared over a RAY_GRID × RAY_GRID grid of each camera's pixels, corners included


def align_to_truth(capture_dir: str, rotations: dict[int, np.ndarray], intrinsics: dict[int, np.ndarray]) -> np.ndarray:
    """Q (3×3) turning the registration's world into the truth's: the rotation that best maps every camera's
    estimated pixel rays (:func:`_pixel_rays`, its K and rotation) onto its true ones, t ≈ Q·e (Kabsch). On
    rays, not rotations: a registration that puts the principal point at the centre turns each camera to
    look the same way, which matching rotations would count as a common turn of the mosaic."""
    rig = load_rig(capture_dir)
    true, est = zip(*[(_pixel_rays(rig, rig.cameras[k].K, rig.cameras[k].R),
                       _pixel_rays(rig, intrinsics[k], R)) for k, R in rotations.items()], strict=True)
    m = np.concatenate(true).T @ np.concatenate(est)
    u, _, vt = np.linalg.svd(m)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def _pixel_rays(rig, K: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(RAY_GRID², 3) unit world rays of a :data:`RAY_GRID` × :data:`RAY_GRID` grid of a camera's pixels, centre,
    edges and corners (R world → camera: d_world = Rᵀ·K⁻¹·x)."""
    w, h = rig.config.resolution
    u, v = np.meshgrid(np.linspace(0, w, RAY_GRID), np.linspace(0, h, RAY_GRID))
    d = np.c_[u.ravel(), v.ravel(), np.ones(u.size)] @ np.linalg.inv(K).T @ R
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def registration_errors_px(capture_dir: str, rotations: dict[int, np.ndarray], intrinsics: dict[int, np.ndarray],
                           Q: np.ndarray, mosaic_focal_px: float) -> np.ndarray:
    """Per camera, the ray error: the RMS angle — in mosaic pixels — between where a :data:`RAY_GRID` ×
    :data:`RAY_GRID` grid of its pixels (centre, edges and corners) truly look and the rays the registration
    assigns them (its estimated K and rotation, turned into the truth's orientation by ``Q``,
    :func:`align_to_truth`). Both rays leave the camera's own centre, so no parallax enters it."""
    rig = load_rig(capture_dir)
    out = []
    for k, R in rotations.items():
        true = _pixel_rays(rig, rig.cameras[k].K, rig.cameras[k].R)
        est = _pixel_rays(rig, intrinsics[k], R) @ Q.T
        out.append(float(np.sqrt(np.mean(np.arccos(np.clip(np.sum(true * est, 1), -1, 1)) ** 2))) * mosaic_focal_px)
    return np.array(out)


def score_registration(capture_dir: str, rotations: dict[int, np.ndarray], intrinsics: dict[int, np.ndarray],
                       mosaic_focal_px: float, adjusted: list[int] | None = None) -> dict:
    """Every camera's ray error (:func:`registration_errors_px`, after :func:`align_to_truth`), median and max:
    over all cameras, over those the features placed (``adjusted``) and over those left at their design."""
    Q = align_to_truth(capture_dir, rotations, intrinsics)
    px = registration_errors_px(capture_dir, rotations, intrinsics, Q, mosaic_focal_px)
    placed = np.isin(list(rotations), adjusted if adjusted is not None else list(rotations))
    out = {"per_camera": {str(k): round(float(e), 4) for k, e in zip(rotations, px, strict=True)}}
    for name, sel in (("all", np.ones_like(placed)), ("registered", placed), ("design_only", ~placed)):
        if sel.any():
            out[name] = {"cameras": int(sel.sum()), "median": float(np.median(px[sel])), "max": float(px[sel].max())}
    return out


def _add_flip(scores: dict, truth: np.ndarray, aligned: dict, regions: dict[str, np.ndarray]) -> None:
    """Mean HDR-FLIP of every method against the truth, over the exposure range FLIP picks for the truth; and
    its mean over each of ``regions`` (truth-pixel masks)."""
    import flip_evaluator  # noqa: PLC0415

    reference = np.ascontiguousarray(np.maximum(truth, 0), np.float32)
    _, _, params = flip_evaluator.evaluate(reference, reference, "HDR", applyMagma=False)
    fixed = {k: params[k] for k in ("startExposure", "stopExposure", "numExposures") if k in params}
    scores["flip_exposures"] = {k: float(v) for k, v in fixed.items()}
    for name, image in aligned.items():
        test = np.ascontiguousarray(np.maximum(np.nan_to_num(image), 0), np.float32)
        error, mean, _ = flip_evaluator.evaluate(reference, test, "HDR", applyMagma=False, parameters=dict(fixed))
        scores["methods"][name]["hdr_flip"] = float(mean)
        for region, mask in regions.items():
            scores["methods"][name]["regions"][region]["hdr_flip"] = float(np.asarray(error)[mask].mean())


def _method_scores(mapped: np.ndarray, measured: np.ndarray, covered: np.ndarray, y_truth: np.ndarray,
                   within: np.ndarray) -> dict:
    """One mosaic's scores over the truth pixels ``within``: log₂ errors on the measured ones, the share of the
    covered ones left unmeasured, the dynamic range measured right."""
    measured, covered = measured & within, covered & within
    y = mapped[measured] @ LUMA
    ok = y > 0
    err = np.log2(y[ok] / y_truth[measured][ok])
    yt = y_truth[measured][ok][np.abs(err) < GOOD_STOPS]  # the radiances the mosaic got right
    if not len(yt):
        return {"pixels": int(within.sum()), "unmeasured_fraction": 1.0}
    return {"pixels": int(within.sum()),
            "log2_error_rms_stops": float(np.sqrt(np.mean(err**2))),
            "log2_error_median_abs_stops": float(np.median(np.abs(err))),
            "unmeasured_fraction": float((covered & ~measured).sum() / max(covered.sum(), 1)),
            "within_0.1_stop_fraction": float(np.mean(np.abs(err) < 0.1)),
            "dynamic_range_stops": float(np.log2(np.percentile(yt, 99.9) / max(np.percentile(yt, 0.1), 1e-12)))}


def score_mosaics(truth_dir: str, capture_dir: str, rotations: dict[int, np.ndarray], intrinsics: dict[int, np.ndarray],
                  K: np.ndarray, mosaics: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                  adjusted: list[int] | None = None,
                  regions: dict[str, np.ndarray] | None = None, frame: int = 0) -> tuple[dict, np.ndarray, dict]:
    """``mosaics``: name → (irradiance (H, W, 3), weight (H, W), coverage (H, W)), of the capture's ``frame``.
    Returns the scores — over the whole truth and over each of ``regions`` (name → (H, W) bool mask in the
    truth camera's pixels) — the truth (H, W, 3) linear radiance and each mosaic aligned and colour-mapped into
    it (NaN where unmeasured)."""
    import cv2  # noqa: PLC0415

    truth = camera_radiance(truth_dir, 0, frame)
    h, w = truth.shape[:2]
    Q = align_to_truth(capture_dir, rotations, intrinsics)
    warp = K @ Q.T @ np.linalg.inv(K)  # truth pixel → mosaic pixel
    y_truth = truth @ LUMA
    scores = {"alignment_deg": float(np.degrees(np.arccos(np.clip((np.trace(Q) - 1) / 2, -1, 1)))),
              "truth_size": [w, h], "methods": {},
              "registration_error_px": score_registration(capture_dir, rotations, intrinsics, K[0, 0], adjusted)}
    aligned = {}
    everywhere = np.ones((h, w), bool)
    for name, (E, weight, cover) in mosaics.items():
        E_t = cv2.warpPerspective(np.nan_to_num(E), warp, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        w_t = cv2.warpPerspective(weight, warp, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        c_t = cv2.warpPerspective(cover.astype(np.float32), warp, (w, h),
                                  flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP)
        measured = (w_t > 1e-3) & (y_truth > 0)
        covered = c_t > 0
        M, *_ = np.linalg.lstsq(E_t[measured].astype(np.float64), truth[measured].astype(np.float64), rcond=None)
        mapped = np.where(measured[..., None], E_t @ M, np.nan).astype(np.float32)
        whole = _method_scores(mapped, measured, covered, y_truth, everywhere)
        del whole["pixels"]  # all of them
        scores["methods"][name] = {**whole,
                                   "colour_matrix": M.T.tolist(),
                                   "regions": {r: _method_scores(mapped, measured, covered, y_truth, mask)
                                               for r, mask in (regions or {}).items()}}
        aligned[name] = mapped
    _add_flip(scores, truth, aligned, regions or {})
    scores["truth_dynamic_range_stops"] = float(np.log2(np.percentile(y_truth, 99.9)
                                                        / max(np.percentile(y_truth[y_truth > 0], 0.1), 1e-12)))
    return scores, truth, aligned


def brightness_drift_stops(lumas: list[np.ndarray]) -> list[float]:
    """A video mosaic's flicker: for each frame, the median over the pixels measured in it and in frame 0 of
    log₂(its luminance / frame 0's), stops — in the mosaic's own units, before any colour fit to the truth
    (which would take a global change out). The median ignores what moves (a car covers a few per cent)."""
    first = lumas[0]
    out = []
    for y in lumas:
        both = np.isfinite(y) & np.isfinite(first) & (y > 0) & (first > 0)
        out.append(float(np.median(np.log2(y[both] / first[both]))) if both.any() else float("nan"))
    return out


def in_truth_pixels(capture_dir: str, rotations: dict[int, np.ndarray], intrinsics: dict[int, np.ndarray],
                    K: np.ndarray, layer: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A (H, W) layer in mosaic pixels (e.g. :func:`pipeline.mosaic.stitch.clipped_share`) resampled into the
    truth camera's pixels, ``size`` = (W, H), as :func:`score_mosaics` aligns the mosaics (nearest; NaN outside)."""
    import cv2  # noqa: PLC0415

    warp = K @ align_to_truth(capture_dir, rotations, intrinsics).T @ np.linalg.inv(K)
    return cv2.warpPerspective(np.asarray(layer, np.float32), warp, size, flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                               borderValue=float("nan"))


INSETS = ("walkway", "radar dish")  #: figs. 6–7's insets: the covered walkway's inside and the radar dish


def inset_regions(truth_dir: str, capture_dir: str) -> dict[str, np.ndarray]:
    """Each inset's region in the truth camera's pixels, (4, 2), from the vista's design
    (:func:`scenes.vista.walkway_opening_corners`, :func:`scenes.vista.radar_dish_corners`)."""
    from scenes import scene_config  # noqa: PLC0415
    from scenes.vista import radar_dish_corners, walkway_opening_corners  # noqa: PLC0415

    cfg = load_config(capture_dir)
    vista = scene_config(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params)
    wide = load_rig(truth_dir).cameras[0]
    return {"walkway": wide.project(walkway_opening_corners(vista)), "radar dish": wide.project(radar_dish_corners(vista))}


def score_insets(truth_dir: str, capture_dir: str, truth: np.ndarray, aligned: dict[str, np.ndarray]) -> dict:
    """Per inset (:data:`INSETS`) and method: the median |log₂ error| (stops) over the region's pixels that the
    mosaic measured, and the share it measured; the region's pixels (inside the frame) and its bounding box."""
    import cv2  # noqa: PLC0415

    h, w = truth.shape[:2]
    y_truth = np.maximum(truth @ LUMA, 1e-12)
    out = {}
    for name, polygon in inset_regions(truth_dir, capture_dir).items():
        mask = np.zeros((h, w), np.uint8)
        cv2.fillPoly(mask, [np.round(polygon).astype(np.int32)], 1)
        inside = mask.astype(bool)
        row = {"pixels": int(inside.sum()), "box_xyxy": [int(v) for v in (*np.clip(polygon.min(0), 0, [w, h]),
                                                                           *np.clip(polygon.max(0), 0, [w, h]))]}
        for method, image in aligned.items():
            y = image[inside] @ LUMA
            seen = np.isfinite(y) & (y > 0)
            err = np.abs(np.log2(y[seen] / y_truth[inside][seen]))
            row[method] = {"median_abs_stops": float(np.median(err)) if seen.any() else None,
                           "measured_share": float(seen.mean()) if inside.any() else 0.0}
        out[name] = row
    return out


SINGLE_CAMERA_MARGIN_PX = 20  #: the single camera scored is one that sees the chart's square this far inside


def score_resolution(truth_dir: str, capture_dir: str, truth: np.ndarray, aligned: dict[str, np.ndarray],
                     cameras: dict[int, np.ndarray]) -> dict:
    """Effective resolution by the slanted-edge SFR (:mod:`pipeline.mosaic.sfr`) of the vista's chart: the truth, each
    aligned mosaic (in the truth camera's pixels) and one camera of the rig (``cameras``: camera → its (H, W, 3)
    relative irradiance; the one seeing the chart nearest its centre). Per image: MTF50 (cycles/px), the
    effective pixels across its width (MTF10) and the SFR curve."""
    from pipeline.mosaic.sfr import SFR_FREQUENCIES, effective_pixels, mtf_frequency, square_sfr  # noqa: PLC0415
    from scenes import scene_config  # noqa: PLC0415
    from scenes.vista import chart_square_corners  # noqa: PLC0415

    cfg = load_config(capture_dir)
    corners = chart_square_corners(scene_config(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params))
    wide = load_rig(truth_dir).cameras[0]
    rig = load_rig(capture_dir)

    def score(image, at, width):
        try:
            sfr = square_sfr(image @ LUMA, at)
        except ValueError:
            return None
        return {"mtf50_cy_per_px": mtf_frequency(SFR_FREQUENCIES, sfr, 0.5),
                "effective_px": effective_pixels(SFR_FREQUENCIES, sfr, width), "width_px": width,
                "sfr": np.round(sfr, 4).tolist()}

    out = {"frequencies_cy_per_px": SFR_FREQUENCIES.tolist(), "truth": score(truth, wide.project(corners),
                                                                               truth.shape[1])}
    out["methods"] = {m: score(a, wide.project(corners), a.shape[1])
                      for m, a in aligned.items()}
    inside = {}
    for k, E in cameras.items():
        px = rig.cameras[k].project(corners)
        h, w = E.shape[:2]
        if (px.min(0) > SINGLE_CAMERA_MARGIN_PX).all() and (px.max(0) < [w - SINGLE_CAMERA_MARGIN_PX,
                                                                          h - SINGLE_CAMERA_MARGIN_PX]).all():
            inside[k] = np.linalg.norm(px.mean(0) - [w / 2, h / 2])
    if inside:
        k = min(inside, key=inside.get)
        out["single_camera"] = {"camera": k, **(score(cameras[k], rig.cameras[k].project(corners),
                                                      cameras[k].shape[1]) or {})}
    return out


def score_lens_calibration(capture_dir: str, lenses: dict) -> dict:
    """How well the chart measured each camera's lens (``lenses``: camera → :class:`pipeline.mosaic.lens.LensMeasurement`)
    against the rig's truth: the glare share's and core radius's relative errors (median, max), how the
    measured blur (the whole chain's σ: lens, pixel, demosaic) follows the lens's true σ (correlation), and
    the radial distortion's k1 (true, measured, error)."""
    rig = load_rig(capture_dir)
    true = [rig.cameras[k].optics for k in lenses]
    got = list(lenses.values())
    g_err = np.array([m.glare_fraction / t.glare_fraction - 1 for m, t in zip(got, true, strict=True)])
    s_err = np.array([m.glare_scale_px / t.glare_scale_px - 1 for m, t in zip(got, true, strict=True)])
    sigma_true = np.array([t.blur_sigma_px for t in true])
    sigma_got = np.array([m.blur_sigma_px for m in got])
    return {"cameras": len(got),
            "glare_fraction_rel_error": {"median_abs": float(np.median(np.abs(g_err))), "max_abs": float(np.abs(g_err).max())},
            "glare_scale_rel_error": {"median_abs": float(np.median(np.abs(s_err))), "max_abs": float(np.abs(s_err).max())},
            "blur_sigma_px": {"true_lens_median": float(np.median(sigma_true)),
                              "measured_chain_median": float(np.median(sigma_got)),
                              "correlation": float(np.corrcoef(sigma_true, sigma_got)[0, 1])},
            "radial_k1": {"true_median": float(np.median([t.radial_k1 for t in true])),
                          "measured_median": float(np.median([m.radial_k1 for m in got])),
                          "abs_error_median": float(np.median([abs(m.radial_k1 - t.radial_k1)
                                                               for m, t in zip(got, true, strict=True)]))},
            "effective_px_median": float(np.median([m.effective_px for m in got])),
            "width_px": int(rig.config.resolution[0])}
