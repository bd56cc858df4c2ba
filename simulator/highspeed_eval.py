"""Scoring the high-speed reconstructions against ground truth (the evaluation side: reads GT and rig.json).

Like with like: ground truth (the reference view, global shutter, every 1/h, exposure 1/h) is passed through
the *ideal calibrated camera* — a per-channel gain and offset fitted, once, from ground-truth radiance to the
naive reconstruction on pixels that show only static background (object id of the backdrop, where timing
cannot matter); no noise, no mosaic, no vignetting. The same map serves every method.

Interleaved sequences (naive, retimed) are compared frame by frame with the ground truth at each frame's
centre-row instant (trigger + H/2 row times + half the exposure); sliced frames at their own instants.
Timing error (rows), from the geometry: for each camera and each point of the centre third, how far the time
a reconstruction assumes is from the true exposure time of that point — naive: the whole vertical shift;
retimed: the shift left after cancelling it at the image centre with the calibrated homography; sliced: the
shift left after the per-pixel correction with the calibrated homography.
"""

from __future__ import annotations

import json
import os

import numpy as np

from pipeline.evaluation import central_grid, fit_affine_colour, iou, psnr_db, ssim
from pipeline.highspeed import interleave, slice_volume, vertical_shift_rows

__all__ = ["score_methods"]

MOTION_THRESHOLD_DN = 30.0  #: differs from the static background by more than this: a moving object
BACKDROP_ID = 2  #: scenes' backdrop object id
MOVING_ID = 1  #: the fan, the balloon: the scene's subject


def _ground_truth(capture_dir: str):
    from simulator.exr import read_exr  # noqa: PLC0415

    with open(os.path.join(capture_dir, "manifest.json")) as f:
        m = json.load(f)
    gts = [read_exr(os.path.join(capture_dir, g["path"])) for g in m["ground_truth"]]
    times = np.array([g["time_s"] + g["exposure_s"] / 2 for g in m["ground_truth"]])
    return np.stack([g[0] for g in gts]), np.stack([g[1]["id"] for g in gts]), times, m


def _true_homographies(capture_dir: str, distance: float, reference: int) -> dict:
    from simulator.rig import Camera  # noqa: PLC0415

    with open(os.path.join(capture_dir, "rig.json")) as f:
        rig = json.load(f)
    cams = [Camera(c["index"], tuple(c["hole"]), np.array(c["center_m"]), np.array(c["R"]), np.array(c["K"]))
            for c in rig["cameras"]]
    ref = cams[reference].plane_matrix(distance)
    return {c.index: ref @ np.linalg.inv(c.plane_matrix(distance)) for c in cams}


def timing_errors(cal, true_H: dict, resolution) -> dict:
    pts = central_grid(resolution)
    centre = np.array([[resolution[0] / 2, resolution[1] / 2]])
    errs = {"naive": [], "retimed": [], "retimed_sliced": []}
    for k, H in cal.homographies.items():
        true = vertical_shift_rows(true_H[k], pts)
        errs["naive"].append(np.abs(true))
        errs["retimed"].append(np.abs(true - vertical_shift_rows(H, centre)[0]))
        errs["retimed_sliced"].append(np.abs(true - vertical_shift_rows(H, pts)))
    return {m: (float(np.median(np.concatenate(v))), float(np.max(np.concatenate(v)))) for m, v in errs.items()}


def _moving(seq: np.ndarray) -> np.ndarray:
    background = np.nanmedian(seq, axis=0)
    return np.linalg.norm(np.nan_to_num(seq - background), axis=-1) > MOTION_THRESHOLD_DN


def score_methods(out: str, volumes: dict, cal, resolution, row_time_s: float, cfg) -> dict:
    """scores.json content, plus ``scores.md``, ``comparison.png`` and ``comparison.mp4`` in ``out``."""
    w, h = resolution
    gt, ids, gt_times, manifest = _ground_truth(os.path.join(out, "naive"))
    hz = manifest["high_speed_hz"]
    centre = (slice(h // 3, 2 * h // 3), slice(w // 3, 2 * w // 3))
    common = np.all(np.concatenate([v.valid for v in volumes.values()]), axis=0)
    rows = np.nonzero(common.any(axis=1))[0]
    cols = np.nonzero(common.any(axis=0))[0]
    full = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))

    def centre_time(trigger):
        return trigger + (h / 2) * row_time_s + cfg.timing.exposure_s / 2

    def gt_index(t):
        return int(np.clip(np.round((t - gt_times[0]) * hz), 0, len(gt_times) - 1))

    sequences = {}
    for name in ("naive", "retimed"):
        v = volumes[name]
        pairs = [(i, gt_index(centre_time(t))) for i, t in enumerate(v.triggers_s)
                 if gt_times[0] <= centre_time(t) <= gt_times[-1]]
        sequences[name] = (interleave(v)[[i for i, _ in pairs]], [j for _, j in pairs])
    tmin = np.nanmax(np.min(volumes["retimed"].times_s, axis=0)[centre])
    tmax = np.nanmin(np.max(volumes["retimed"].times_s, axis=0)[centre])
    sliced_idx = [j for j, t in enumerate(gt_times) if tmin <= t <= tmax]
    sequences["retimed_sliced"] = (slice_volume(volumes["retimed"], gt_times[sliced_idx]), sliced_idx)

    recon0, j0 = sequences["naive"]
    from scipy.ndimage import binary_erosion  # noqa: PLC0415

    backdrop = np.stack([binary_erosion(i == BACKDROP_ID, iterations=3) for i in ids[j0]])
    static = backdrop & common[None] & np.isfinite(recon0).all(-1)
    gain, offset = fit_affine_colour(gt[j0], recon0, static)
    ideal = gt * gain + offset
    truth_moving = _moving(ideal)
    timing = timing_errors(cal, _true_homographies(os.path.join(out, "naive"), cfg.rig.object_distance_m,
                                                   cal.reference), resolution)
    scores = {"ideal_camera": {"gain": gain.tolist(), "offset_dn": offset.tolist(),
                               "fit": "per-channel affine, GT radiance → naive reconstruction, static backdrop"},
              "methods": {}}
    for name, (seq, idx) in sequences.items():
        mask_full = common & np.isfinite(seq).all(-1).all(0)
        est_moving = _moving(seq)
        scores["methods"][name] = {
            "frames": len(idx),
            "psnr_db": float(np.mean([psnr_db(seq[i], ideal[j], mask_full) for i, j in enumerate(idx)])),
            "psnr_center_db": float(np.mean([psnr_db(seq[i][centre], ideal[j][centre],
                                                     mask_full[centre]) for i, j in enumerate(idx)])),
            "ssim": float(np.mean([ssim(np.nan_to_num(seq[i]), ideal[j], full) for i, j in enumerate(idx)])),
            "ssim_center": float(np.mean([ssim(np.nan_to_num(seq[i]), ideal[j], centre) for i, j in enumerate(idx)])),
            "moving_iou_center": float(np.mean([iou(est_moving[i][centre], truth_moving[j][centre])
                                                for i, j in enumerate(idx)])),
            "psnr_moving_db": float(np.mean([psnr_db(seq[i], ideal[j], mask_full & (ids[j] == MOVING_ID))
                                             for i, j in enumerate(idx)])),
            "timing_error_rows_median": timing[name][0],
            "timing_error_rows_max": timing[name][1],
        }
    _write_table(out, scores)
    _write_pictures(out, sequences, ideal)
    return scores


def _write_table(out: str, scores: dict) -> None:
    lines = ["| method | frames | PSNR dB | PSNR centre dB | PSNR subject dB | SSIM | SSIM centre | "
             "moving IoU centre | timing error rows (median / max) |", "|---|---|---|---|---|---|---|---|---|"]
    for name, s in scores["methods"].items():
        lines.append(f"| {name} | {s['frames']} | {s['psnr_db']:.2f} | {s['psnr_center_db']:.2f} | "
                     f"{s['psnr_moving_db']:.2f} | {s['ssim']:.3f} | "
                     f"{s['ssim_center']:.3f} | {s['moving_iou_center']:.3f} | "
                     f"{s['timing_error_rows_median']:.2f} / {s['timing_error_rows_max']:.2f} |")
    with open(os.path.join(out, "scores.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


def _write_pictures(out: str, sequences: dict, ideal: np.ndarray) -> None:
    from simulator.preview import contact_sheet, write_mp4, write_png  # noqa: PLC0415

    def u8(x):
        return np.clip(np.nan_to_num(x), 0, 255).astype(np.uint8)

    sliced, idx = sequences["retimed_sliced"]
    rows, frames = [], []
    for i, j in enumerate(idx):
        tiles = [u8(ideal[j])]
        for name in ("naive", "retimed"):
            seq, sidx = sequences[name]
            near = int(np.argmin(np.abs(np.array(sidx) - j)))
            tiles.append(u8(seq[near]))
        tiles.append(u8(sliced[i]))
        frames.append(np.concatenate(tiles, axis=1))
        if i % max(1, len(idx) // 4) == 0 and len(rows) < 16:
            rows += tiles
    labels = ["ground truth (ideal camera)", "naive interleave", "retimed", "retimed + sliced"] * (len(rows) // 4)
    write_png(os.path.join(out, "comparison.png"), contact_sheet(rows, labels, cols=4))
    write_mp4(os.path.join(out, "comparison.mp4"), frames, fps=15)
