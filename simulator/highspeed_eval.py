"""Scoring the high-speed reconstructions against ground truth (the evaluation side: reads GT and rig.json).

Like with like: ground truth (the reference view, global shutter, every 1/h, exposure 1/h) is passed through
the *ideal calibrated camera* — the calibrated target response: a 3×4 affine colour map (the calibrated
cameras share the mean camera's colour space, not sRGB) fitted from the light that reached the reference
camera from the ColorChecker target (its rendered radiance) to what that camera delivers of it after
calibration (registers, LUT, CCM), over the centre third where the chart is, both smoothed against noise.
Linear in radiance, no noise, no mosaic, no vignetting; the same map serves every method.

Interleaved sequences (naive, retimed) are compared frame by frame with the ground truth at the instant
each frame stands for (:func:`pipeline.highspeed.frame_times_s`: its slot, evenly staggered, plus the
sequence's median delay to the exposure of the reference centre), on the same slots for both (so that
they differ only by the triggers); sliced frames at their own instants.
Timing error, in sensor row times (51.25 µs: the paper's unit, "at 1560fps, the frames are twelve row times
apart"; a 320×240 row bins two sensor rows and lasts two row times), from the geometry: for each camera and each point of the centre third, how far the time
a reconstruction assumes is from the true exposure time of that point — naive: the camera's vertical shift
less the median shift (the constant part is a time origin); retimed: the shift left after cancelling it at
the image centre with the calibrated homography; sliced: the shift left after the per-pixel correction with
the calibrated homography.
"""

from __future__ import annotations

import json
import os

import numpy as np

from pipeline.evaluation import (
    apply_affine_colour,
    central_grid,
    fit_affine_colour,
    iou,
    psnr_db,
    ssim,
)
from pipeline.highspeed import frame_times_s, interleave, slice_volume, vertical_shift_rows
from simulator.timing import rendered_row_time_s

__all__ = ["score_methods"]

MOTION_THRESHOLD_DN = 30.0  #: differs from the static background by more than this: a moving object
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


def timing_errors(cal, true_H: dict, resolution, row_times_per_row: float = 1.0) -> dict:
    """(median, max) timing error per method over the centre third, in sensor row times: image rows times
    ``row_times_per_row`` (2 at 320×240, whose rows bin two sensor rows read in two row times)."""
    pts = central_grid(resolution)
    centre = np.array([[resolution[0] / 2, resolution[1] / 2]])
    errs = {"naive": [], "retimed": [], "retimed_sliced": []}
    origin = np.median([vertical_shift_rows(H, centre)[0] for H in cal.homographies.values()])
    for k, H in cal.homographies.items():
        true = vertical_shift_rows(true_H[k], pts)
        errs["naive"].append(np.abs(true - origin))
        errs["retimed"].append(np.abs(true - vertical_shift_rows(H, centre)[0]))
        errs["retimed_sliced"].append(np.abs(true - vertical_shift_rows(H, pts)))
    return {m: (float(np.median(np.concatenate(v))) * row_times_per_row, float(np.max(np.concatenate(v))) * row_times_per_row)
            for m, v in errs.items()}


def ideal_camera(out: str, cal, region) -> np.ndarray:
    """The calibrated target response (3×4), from the ColorChecker target seen by the reference camera."""
    from sensors.stream import board_rgb  # noqa: PLC0415
    from simulator.exr import read_exr  # noqa: PLC0415
    from simulator.host import ArrayHost  # noqa: PLC0415

    with open(os.path.join(out, "calibration.json")) as f:
        meta = json.load(f)
    target = os.path.join(out, "targets", "colorchecker")
    host = ArrayHost(target, meta["sensor"], meta["sensor_seed"])
    ref = cal.reference
    r = cal.registers[ref]
    host.set_registers(ref, host.registers(ref).with_(gain=tuple(r["gain"]), offset=tuple(r["offset"])))
    delivered = np.mean([cal.correct_colour(ref, board_rgb(host.capture(cameras=[ref])[ref], host.cfa))
                         for _ in range(4)], axis=0)  # four triggers: less sensor noise in the fit
    entry = next(f for f in host.manifest["frames"] if f["camera"] == ref)
    light = read_exr(os.path.join(target, entry["path"]))[0]
    mask = np.zeros(light.shape[:2], bool)
    mask[region] = True
    return fit_affine_colour(light[None], delivered[None], mask[None])


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def _first_cleared(seq: np.ndarray, roi: np.ndarray) -> np.ndarray | None:
    """(y, x) centroid of the balloon pixels (inside ``roi``) that disappear first: by the frame when the
    first tenth of them has gone (and stays gone for three frames)."""
    from scipy.ndimage import gaussian_filter  # noqa: PLC0415

    smooth = gaussian_filter(np.nan_to_num(seq), (0, 1.5, 1.5, 0))  # against noise flicker
    background = np.median(smooth[-8:], axis=0)  # after the burst the background shows
    present = (np.linalg.norm(smooth - background, axis=-1) > MOTION_THRESHOLD_DN) & roi
    from scipy.ndimage import binary_erosion  # noqa: PLC0415

    initial = binary_erosion(present[:4].all(axis=0), iterations=2)  # not the anti-aliased rim
    if initial.sum() < 20:
        return None
    absent = ~present
    stays = absent[:-2] & absent[1:-1] & absent[2:]  # gone for good, not a flicker (highlights, noise)
    gone = np.where(stays.any(axis=0), np.argmax(stays, axis=0), len(seq))
    # the frame by which the first tenth of the balloon has gone: robust to single early pixels
    first = np.sort(gone[initial])[max(0, int(0.1 * initial.sum()) - 1)]
    ys, xs = np.nonzero(initial & (gone <= first))
    return np.array([ys.mean(), xs.mean()])


def rupture_origins(out: str, sequences: dict, ideal: np.ndarray, ids: np.ndarray, manifest: dict,
                    reference: int) -> dict:
    """Where the burst first shows, per method and in ground truth, against where the tack struck (CVPR04
    figures 9–10: unsliced, the balloon seems to pop from the bottom; sliced, from the puncture)."""
    import dataclasses  # noqa: PLC0415

    from scenes.balloon import BalloonConfig, puncture_point  # noqa: PLC0415

    with open(os.path.join(out, "naive", "rig.json")) as f:
        ref = json.load(f)["cameras"][reference]
    fields = {f.name for f in dataclasses.fields(BalloonConfig)}
    cfg = BalloonConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in manifest["scene_config"].items()
                           if k in fields})
    p = np.array(ref["R"]) @ (puncture_point(cfg) - np.array(ref["center_m"]))
    uv = np.array(ref["K"]) @ p
    tack = np.array([uv[1] / uv[2], uv[0] / uv[2]])  # (row, column)
    from scipy.ndimage import binary_dilation  # noqa: PLC0415

    roi = binary_dilation(ids[0] == MOVING_ID, iterations=3)  # evaluation side: where the balloon was
    found = {"ground_truth": _first_cleared(ideal, roi)}
    found.update({name: _first_cleared(seq, roi) for name, (seq, _) in sequences.items()})
    result = {"tack_row_col_px": tack.tolist()}
    for name, yx in found.items():
        if yx is None:
            result[name] = {"status": "burst not seen"}
            continue
        result[name] = {"first_cleared_row_col_px": yx.tolist(), "distance_to_tack_px": float(np.linalg.norm(yx - tack)),
                        "rows_below_tack": float(yx[0] - tack[0])}
    return result


def _moving(seq: np.ndarray) -> np.ndarray:
    background = np.nanmedian(seq, axis=0)
    return np.linalg.norm(np.nan_to_num(seq - background), axis=-1) > MOTION_THRESHOLD_DN


def score_methods(out: str, volumes: dict, cal, resolution, cfg) -> dict:
    """scores.json content, plus ``scores.md``, ``comparison.png`` and ``comparison.mp4`` in ``out``."""
    w, h = resolution
    gt, ids, gt_times, manifest = _ground_truth(os.path.join(out, "naive"))
    hz = manifest["high_speed_hz"]
    centre = (slice(h // 3, 2 * h // 3), slice(w // 3, 2 * w // 3))
    common = np.all(np.concatenate([v.valid for v in volumes.values()]), axis=0)
    rows = np.nonzero(common.any(axis=1))[0]
    cols = np.nonzero(common.any(axis=0))[0]
    full = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))

    def gt_index(t):
        return int(np.clip(np.round((t - gt_times[0]) * hz), 0, len(gt_times) - 1))

    interleaved = ("naive", "retimed")
    times = {name: dict(zip(np.round(volumes[name].slots_s, 9), frame_times_s(volumes[name]), strict=True))
             for name in interleaved}
    slots = sorted(set.intersection(*[{s for s, t in times[name].items() if gt_times[0] <= t <= gt_times[-1]}
                                      for name in interleaved]))  # the same frames for both
    sequences = {}
    for name in interleaved:
        index = {s: i for i, s in enumerate(np.round(volumes[name].slots_s, 9))}
        sequences[name] = (interleave(volumes[name])[[index[s] for s in slots]],
                           [gt_index(times[name][s]) for s in slots])
    tmin = np.nanmax(np.min(volumes["retimed"].times_s, axis=0)[centre])
    tmax = np.nanmin(np.max(volumes["retimed"].times_s, axis=0)[centre])
    sliced_idx = [j for j, t in enumerate(gt_times) if tmin <= t <= tmax]
    sequences["retimed_sliced"] = (slice_volume(volumes["retimed"], gt_times[sliced_idx]), sliced_idx)

    colour_map = ideal_camera(out, cal, centre)
    ideal = apply_affine_colour(colour_map, gt)
    truth_moving = _moving(ideal)
    timing = timing_errors(cal, _true_homographies(os.path.join(out, "naive"), cfg.rig.object_distance_m,
                                                   cal.reference), resolution,
                           rendered_row_time_s(cfg.timing, h) / cfg.timing.row_time_s)
    scores = {"ideal_camera": {"affine_3x4": colour_map.tolist(),
                               "fit": "3×4 affine colour map: ColorChecker radiance → calibrated reference camera, centre third"},
              "methods": {}}
    per_frame = {}
    for name, (seq, idx) in sequences.items():
        mask_full = common & np.isfinite(seq).all(-1).all(0)
        est_moving = _moving(seq)
        psnr_center = [psnr_db(seq[i][centre], ideal[j][centre], mask_full[centre]) for i, j in enumerate(idx)]
        iou_center = [iou(est_moving[i][centre], truth_moving[j][centre]) for i, j in enumerate(idx)]
        per_frame[name] = (gt_times[idx], psnr_center, iou_center)
        scores["methods"][name] = {
            "frames": len(idx),
            "psnr_db": float(np.mean([psnr_db(seq[i], ideal[j], mask_full) for i, j in enumerate(idx)])),
            "psnr_center_db": float(np.mean(psnr_center)),
            "ssim": float(np.mean([ssim(np.nan_to_num(seq[i]), ideal[j], full) for i, j in enumerate(idx)])),
            "ssim_center": float(np.mean([ssim(np.nan_to_num(seq[i]), ideal[j], centre) for i, j in enumerate(idx)])),
            "moving_iou_center": float(np.mean(iou_center)),
            "psnr_moving_db": _mean([psnr_db(seq[i], ideal[j], mask_full & (ids[j] == MOVING_ID))
                                     for i, j in enumerate(idx) if (mask_full & (ids[j] == MOVING_ID)).any()]),
            "timing_error_rows_median": timing[name][0],
            "timing_error_rows_max": timing[name][1],
            "ground_truth_time_s_per_frame": gt_times[idx].tolist(),
            "psnr_center_db_per_frame": psnr_center,
            "moving_iou_center_per_frame": iou_center,
        }
    if cfg.scene == "balloon":
        scores["rupture"] = rupture_origins(out, sequences, ideal, ids, manifest, cal.reference)
    _write_table(out, scores)
    _write_pictures(out, sequences, ideal)
    _plot_per_frame(out, per_frame)
    return scores


def _plot_per_frame(out: str, per_frame: dict) -> None:
    """``scores_per_frame.png``: PSNR and moving-object IoU in the centre third, frame by frame."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, (a, b) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for name, (t, psnr, iou_) in per_frame.items():
        a.plot(np.asarray(t) * 1e3, psnr, ".-", lw=0.8, ms=3, label=name)
        b.plot(np.asarray(t) * 1e3, iou_, ".-", lw=0.8, ms=3, label=name)
    a.set_ylabel("PSNR centre third, dB")
    b.set_ylabel("moving-object IoU, centre third")
    b.set_xlabel("ground-truth instant, ms")
    a.legend(fontsize=8)
    a.set_title("each reconstruction against the ground truth through the ideal camera")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "scores_per_frame.png"), dpi=100)
    plt.close(fig)


def _write_table(out: str, scores: dict) -> None:
    lines = ["| method | frames | PSNR dB | PSNR centre dB | PSNR subject dB | SSIM | SSIM centre | "
             "moving IoU centre | timing error, row times (median / max) |", "|---|---|---|---|---|---|---|---|---|"]
    for name, s in scores["methods"].items():
        lines.append(f"| {name} | {s['frames']} | {s['psnr_db']:.2f} | {s['psnr_center_db']:.2f} | "
                     f"{s['psnr_moving_db']:.2f} | {s['ssim']:.3f} | "
                     f"{s['ssim_center']:.3f} | {s['moving_iou_center']:.3f} | "
                     f"{s['timing_error_rows_median']:.2f} / {s['timing_error_rows_max']:.2f} |")
    if "rupture" in scores:
        r = scores["rupture"]
        lines += ["", f"Rupture: the tack struck at row {r['tack_row_col_px'][0]:.0f}, column {r['tack_row_col_px'][1]:.0f}.",
                  "", "| sequence | burst first seen at (row, col) | distance to the tack px | rows below the tack |",
                  "|---|---|---|---|"]
        for name, v in r.items():
            if name == "tack_row_col_px":
                continue
            if "status" in v:
                lines.append(f"| {name} | {v['status']} | | |")
            else:
                y, x = v["first_cleared_row_col_px"]
                lines.append(f"| {name} | ({y:.0f}, {x:.0f}) | {v['distance_to_tack_px']:.1f} | {v['rows_below_tack']:.1f} |")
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
    for name, (seq, _) in sequences.items():  # every output frame as an 8-bit PNG
        d = os.path.join(out, "frames", name)
        os.makedirs(d, exist_ok=True)
        for i, f in enumerate(seq):
            write_png(os.path.join(d, f"frame_{i:04d}.png"), u8(f))


def _edge_contrast(frames: np.ndarray, ideal: np.ndarray, region) -> float:
    """How much of the ideal's edge contrast a reconstruction keeps inside ``region``: the projection of its
    spatial gradients on the ideal's, Σ ∇x·∇x̂ / Σ |∇x̂|² — 1 when as sharp, < 1 when blurred; noise,
    uncorrelated with the ideal's edges, adds nothing on average (a gradient magnitude would count it as
    sharpness)."""
    def grad(x):
        g = np.nan_to_num(x[(slice(None),) + region].mean(axis=-1))
        return np.diff(g, axis=1)[:, :, :-1], np.diff(g, axis=2)[:, :-1, :]

    (ey, ex), (iy, ix) = grad(frames), grad(ideal)
    return float(np.sum(ey * iy + ex * ix) / max(np.sum(iy * iy + ix * ix), 1e-9))


def score_overlap(out: str, volumes: dict, exposures: dict, cal, resolution, light: float) -> dict:
    """Sliced reconstructions of the low-light captures against ground truth through the ideal camera, its
    colour map scaled by the light and by each exposure (the calibrated response is linear in charge)."""
    w, h = resolution
    gt, ids, gt_times, _ = _ground_truth(os.path.join(out, "naive"))
    centre = (slice(h // 3, 2 * h // 3), slice(w // 3, 2 * w // 3))
    base = ideal_camera(out, cal, centre)
    calibrated_exposure = 3 * 205e-6  # the calibration's exposure register (3 steps)
    reference_exposure = min(exposures.values())
    result = {"light_factor": light, "compared_in": "DN rescaled to the shortest exposure (same light units)"}
    for name, vol in volumes.items():
        tmin = np.nanmax(np.min(vol.times_s, axis=0)[centre])
        tmax = np.nanmin(np.max(vol.times_s, axis=0)[centre])
        idx = [j for j, t in enumerate(gt_times) if tmin <= t <= tmax]
        seq = slice_volume(vol, gt_times[idx])
        M = base.copy()
        M[:, :3] *= light * exposures[name] / calibrated_exposure
        ideal = apply_affine_colour(M, gt[idx])
        scale = reference_exposure / exposures[name]  # compare signals in the same units
        seq = (seq - M[:, 3]) * scale + M[:, 3]
        ideal = (ideal - M[:, 3]) * scale + M[:, 3]
        subject = [(ids[j] == MOVING_ID) for j in idx]
        ys, xs = np.nonzero(np.any([ids[j] == MOVING_ID for j in idx], axis=0))  # where the subject moves
        box = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
        result[name] = {
            "exposure_s": exposures[name], "frames": len(idx),
            "psnr_center_db": _mean([psnr_db(seq[i][centre], ideal[i][centre], np.isfinite(seq[i][centre]).all(-1))
                                     for i in range(len(idx))]),
            "psnr_subject_db": _mean([psnr_db(seq[i], ideal[i], subject[i] & np.isfinite(seq[i]).all(-1))
                                      for i in range(len(idx)) if subject[i].any()]),
            "edge_contrast_center": _edge_contrast(seq, ideal, centre),
            "edge_contrast_subject": _edge_contrast(seq, ideal, box),
        }
    return result


def write_overlap_table(out: str, r: dict) -> None:
    lines = ["", f"Overlapped exposures under {r['light_factor']:.3g} of the light (retimed + sliced):", "",
             "| capture | exposure µs | frames | PSNR centre dB | PSNR subject dB | edge contrast vs ideal, centre | "
             "edge contrast vs ideal, subject |", "|---|---|---|---|---|---|---|"]
    for name, v in r.items():
        if not isinstance(v, dict):
            continue
        lines.append(f"| {name} | {v['exposure_s'] * 1e6:.0f} | {v['frames']} | {v['psnr_center_db']:.2f} | "
                     f"{v['psnr_subject_db']:.2f} | {v['edge_contrast_center']:.3f} | {v['edge_contrast_subject']:.3f} |")
    with open(os.path.join(out, "scores.md"), "a") as f:
        f.write("\n".join(lines) + "\n")
