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
from evaluation.truth import camera_radiance, load_config, load_ground_truth, load_rig

__all__ = ["score_apertures", "score_hybrid", "subject_disc_mask", "contrast_gain"]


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
