"""Scoring synthetic aperture pictures against the occluder-free truth (SIG05 §6.1).

The truth is the ground truth of a render of the same scene without its occluders (``foliage`` with
``leaves = false``), at the reference camera and the instant of the frame the pictures were made from,
through the ideal camera (the fitted colour map, saturating as every camera does). On the subject's pixels
(the truth's ids of the moving subjects): PSNR, SSIM over the subject's bounding box, and the **visible
fraction** — the share of the subject's pixels that any ray reached (weight > 0; for one camera, the pixels
where it sees the subject rather than a leaf).
"""

from __future__ import annotations

import numpy as np

from evaluation.metrics import ideal_camera_dn, psnr_db, ssim
from evaluation.truth import (
    camera_radiance,
    load_config,
    load_ground_truth,
    load_rig,
    reference_depth,
)

__all__ = ["score_apertures", "score_hybrid", "subject_disc_mask", "contrast_gain", "score_focal_stack", "score_matte",
           "stray_share", "alias_energy", "MIXED_BAND_PX", "STRAY_PX",
           "IN_FOCUS_PX"]

IN_FOCUS_PX = 1.0  #: a point is in a synthetic aperture's focus when no camera sees it farther than this from the reference, px


def score_apertures(truth_dir: str, instant_s: float, colour_map: np.ndarray, subject_ids: tuple[int, ...],
                    pictures: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[dict, np.ndarray, np.ndarray]:
    """``pictures``: name → (image (H, W, 3) float DN, visible (H, W) bool). Returns the scores, the ideal
    truth image and the subject mask."""
    gt = load_ground_truth(truth_dir)
    j = int(np.argmin(np.abs(gt.times_s - instant_s)))
    ideal = ideal_camera_dn(colour_map, gt.rgb[j])
    subject = np.isin(gt.ids[j], subject_ids)
    ys, xs = np.nonzero(subject)
    box = (slice(max(ys.min() - 4, 0), ys.max() + 5), slice(max(xs.min() - 4, 0), xs.max() + 5))
    scores = {"truth_time_s": float(gt.times_s[j]), "subject_pixels": int(subject.sum()), "methods": {}}
    for name, (image, visible) in pictures.items():
        shown = np.nan_to_num(image)  # where no ray reached: black, as the picture shows it
        scores["methods"][name] = {
            "psnr_subject_db": psnr_db(shown, ideal, subject),
            "ssim_subject": ssim(shown, ideal, box, subject[box]),
            "visible_fraction": float((visible & subject).sum() / subject.sum()),
        }
    return scores, ideal, subject


def contrast_gain(image: np.ndarray, ideal: np.ndarray, mask: np.ndarray) -> float:
    """How much of the truth's contrast ``image`` keeps over ``mask``: the least-squares slope of its values
    against the ideal image's, each less its mean there (1: all of it; an aperture whose rays reach the
    subject from K of N cameras and a still occluder from the rest keeps K/N, SIG05 §6.1)."""
    x = np.asarray(ideal, float)[mask].ravel()
    y = np.nan_to_num(np.asarray(image, float))[mask].ravel()
    x, y = x - x.mean(), y - y.mean()
    return float((x @ y) / (x @ x))


def subject_disc_mask(capture_dir: str, camera: int) -> np.ndarray:
    """(H, W) bool: where ``camera`` sees the disc the room scene's fan sweeps (:func:`scenes.room.fan_disc`)."""
    import cv2  # noqa: PLC0415

    import scenes  # noqa: PLC0415
    from scenes.room import fan_disc  # noqa: PLC0415

    cfg = load_config(capture_dir)
    if cfg.scene != "room":
        raise ValueError(f"{capture_dir} renders scene {cfg.scene!r}; the hybrid aperture is scored on 'room'")
    centre, radius = fan_disc(scenes.scene_config("room", cfg.rig.object_distance_m, **cfg.scene_params))
    a = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    rim = np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), np.full_like(a, centre[2])], 1)
    px = load_rig(capture_dir).cameras[camera].project(rim)
    w, h = cfg.rig.resolution
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round((px - 0.5) * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
    return mask.astype(bool)


def score_hybrid(take_dir: str, camera: int, colour_map: np.ndarray, exposure_ratio: float,
                 pictures: dict[str, np.ndarray]) -> tuple[dict, np.ndarray, np.ndarray]:
    """Hybrid-aperture pictures (SIG05 §6.2) against the truth: the light ``camera`` gathered in the take
    ``take_dir`` (the short exposure's instant, no sensor noise), through the ideal camera exposed
    ``exposure_ratio`` times longer than ``colour_map`` was fitted at; PSNR and SSIM on the fan's disc and on
    the rest (the background). Returns the scores, the ideal image and the fan's mask."""
    ideal = ideal_camera_dn(colour_map, camera_radiance(take_dir, camera), exposure_ratio)
    fan = subject_disc_mask(take_dir, camera)
    h, w = fan.shape
    ys, xs = np.nonzero(fan)
    box = (slice(max(ys.min() - 4, 0), ys.max() + 5), slice(max(xs.min() - 4, 0), xs.max() + 5))
    whole = (slice(0, h), slice(0, w))
    scores = {"fan_pixels": int(fan.sum()), "background_pixels": int((~fan).sum()), "methods": {}}
    for name, image in pictures.items():
        shown = np.nan_to_num(image)
        scores["methods"][name] = {"psnr_fan_db": psnr_db(shown, ideal, fan),
                                   "psnr_background_db": psnr_db(shown, ideal, ~fan),
                                   "ssim_fan": ssim(shown, ideal, box, fan[box]),
                                   "ssim_background": ssim(shown, ideal, whole, ~fan)}
    return scores, ideal, fan


def focus_spread_px(capture_dir: str, depth_m: np.ndarray, focus_m: float) -> np.ndarray:
    """(H, W) px: how far apart the array's cameras see each reference pixel's true point once the aperture is
    focused at ``focus_m`` — the reference camera's focal length times the widest camera offset across its
    optical axis times |1/Z − 1/Z_focus| (shift-and-add's parallax, SIG05 §6; the aperture's blur diameter)."""
    rig = load_rig(capture_dir)
    ref = rig.cameras[rig.reference]
    offsets = (rig.positions_m - ref.center_m) @ ref.R.T  # in the reference camera's axes
    aperture_m = float(np.max(np.hypot(offsets[:, 0], offsets[:, 1])))
    return ref.K[0, 0] * aperture_m * np.abs(1.0 / depth_m - 1.0 / focus_m)


def score_focal_stack(capture_dir: str, instant_s: float, colour_map: np.ndarray,
                      pictures: dict[float, np.ndarray]) -> dict:
    """A focal stack (``pictures``: focus depth m → (H, W, 3) float DN, NaN where no camera sees) against the
    reference camera's truth at ``instant_s`` through the ideal camera. Per depth: the share of the frame whose
    true points are in the aperture's focus there (spread ≤ :data:`IN_FOCUS_PX`), the PSNR on those pixels,
    and the PSNR on the very same pixels in the stack's other pictures, focused elsewhere — the focal stack's
    claim, each slice sharpest where the scene is at its depth, measured on matched content."""
    found = reference_depth(capture_dir, instant_s)
    if found is None:
        raise ValueError(f"{capture_dir} was rendered without ground truth: nothing to score a focal stack against")
    depth, t = found
    gt = load_ground_truth(capture_dir)
    ideal = ideal_camera_dn(colour_map, gt.rgb[int(np.argmin(np.abs(gt.times_s - t)))])
    shown = {z: np.nan_to_num(image) for z, image in pictures.items()}  # no ray: black, as the picture shows it
    sharp = {z: focus_spread_px(capture_dir, depth, z) <= IN_FOCUS_PX for z in pictures}
    methods = {}
    for z in pictures:
        others = [psnr_db(shown[o], ideal, sharp[z]) for o in pictures if o != z] if sharp[z].any() else []
        methods[f"{z:.2f} m"] = {
            "focus_m": float(z), "in_focus_fraction": float(sharp[z].mean()),
            "psnr_in_focus_db": psnr_db(shown[z], ideal, sharp[z]) if sharp[z].any() else None,  # nothing there
            "psnr_same_pixels_elsewhere_db": float(np.mean(others)) if others else None}
    return {"truth_time_s": t, "in_focus_px": IN_FOCUS_PX, "methods": methods}


MIXED_BAND_PX = 2  #: a matte is also scored without the pixels this close to the true silhouette's edge (the
#: unknown band of a trimap, as matting benchmarks leave it out): the truth's ids come from each pixel's centre
#: ray, while a camera's pixel mixes its whole footprint and demosaicing spreads an edge over its 3×3
#: neighbours, so an edge pixel that is part leaf, part moving subject varies and is counted a leaf. Measured
#: on the foliage through a 2×3 grid (frame 20): 63 % of the leaf pixels the whole-second matte took lie within
#: 1 px of the subject, 76 % within 2 px
STRAY_PX = 3  #: a matted picture's pixel farther than this from the subject's true silhouette shows no subject


def _edge_band(mask: np.ndarray, px: int) -> np.ndarray:
    import cv2  # noqa: PLC0415

    k = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    m = mask.astype(np.uint8)
    return (cv2.dilate(m, k) > 0) & ~(cv2.erode(m, k) > 0)


def score_matte(estimated: np.ndarray, true_matte: np.ndarray, ids: np.ndarray, occluder_id: int) -> dict:
    """A camera's matte (H, W bool) against its true matte (where it sees a subject, from the truth's ids at
    the same instant): precision and recall on every pixel and without the mixed band (:data:`MIXED_BAND_PX`),
    and its false positives by what the pixel shows: the occluder (its edges against the subject; trembling
    leaves) or the backdrop (where the subject was at other instants of the matte's window; its moving shadow)."""
    out = {}
    for name, care in (("all_pixels", np.ones_like(true_matte)), ("without_mixed_band", ~_edge_band(true_matte, MIXED_BAND_PX))):
        e, t = estimated & care, true_matte & care
        out[name] = {"precision": float((e & t).sum() / max(e.sum(), 1)), "recall": float((e & t).sum() / max(t.sum(), 1))}
    false = estimated & ~true_matte
    out["false_positive_share"] = {"occluder": float((false & (ids == occluder_id)).sum() / max(estimated.sum(), 1)),
                                   "backdrop_and_other": float((false & (ids != occluder_id)).sum() / max(estimated.sum(), 1))}
    return out


def stray_share(weight: np.ndarray, subject: np.ndarray) -> dict:
    """Of a matted picture's pixels that any matted ray reached (``weight`` > 0), the share farther than
    :data:`STRAY_PX` from the subject's true silhouette (``subject``, at the picture's instant): the halo
    and the confetti of leaves and backdrop that passed a matte — and that share of the whole picture."""
    import cv2  # noqa: PLC0415

    near = cv2.dilate(subject.astype(np.uint8), np.ones((2 * STRAY_PX + 1,) * 2, np.uint8)) > 0
    reached = weight > 0
    stray = reached & ~near
    return {"of_reached": float(stray.sum() / max(reached.sum(), 1)), "of_picture": float(stray.mean()),
            "upper_half_of_picture": float(stray[: stray.shape[0] // 2].mean())}


def alias_energy(difference: np.ndarray, mask: np.ndarray, sigma_px: float) -> float:
    """The high-frequency energy of an aperture difference such as I_t − I_w (SIG05 §6.2: two point samplings of
    one aperture alias differently off the focal plane; their difference keeps the aliases), DN² per pixel and
    channel over ``mask``: the mean square of ``difference`` less its Gaussian low-pass of σ = ``sigma_px`` (the
    alias matte's reconstruction filter, :data:`pipeline.aperture.hybrid.ALIAS_FILTER_SIGMA_PX`) — what the
    defocus blur, which cancels, leaves out. Sensor noise adds its own high-pass variance."""
    import cv2  # noqa: PLC0415

    d = np.nan_to_num(np.asarray(difference, np.float32))
    high = d - cv2.GaussianBlur(d, (0, 0), sigma_px)
    return float(np.mean(high[np.asarray(mask, bool)] ** 2))
