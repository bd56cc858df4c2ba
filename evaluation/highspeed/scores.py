"""Scoring the high-speed reconstructions against ground truth (CVPR04 §3–4).

Like with like: ground truth (the reference view, global shutter, every 1/h, exposure 1/h) is passed through
the *ideal calibrated camera* — the calibrated target response: a 3×4 affine colour map (the calibrated
cameras share the mean camera's colour space, not sRGB) fitted from the light that reached the reference
camera from the ColorChecker target (its rendered radiance) to what that camera delivers of it after
calibration (registers, LUT, CCM), over the centre third where the chart is, both smoothed against noise.
Linear in radiance, no noise, no mosaic, no vignetting; the same map serves every method.

Interleaved sequences (naive, retimed) are compared frame by frame with the ground truth at the instant
each frame stands for (:func:`pipeline.highspeed.volume.frame_times_s`: its slot, evenly staggered, plus the
sequence's median delay to the exposure of the reference centre), on the same slots for both (so that
they differ only by the triggers); sliced frames at their own instants; all three over the same span of time
(:func:`matched`).

Regions: the whole image both sequences cover; the centre third (CVPR04 §4); the subject (object id 1); and
the **alignment depth of field** — the pixels whose true depth lies within the depth range that the
homographies align to within one pixel across the array's widest baseline (:func:`pipeline.highspeed.planning.
alignment_depth_of_field`, CVPR04 §3.3; ``camarray dof``). Outside it, parallax, not timing, sets the error:
the backdrop 1.5 m behind the plane dominates the whole-image PSNR.

Timing error, in sensor row times (51.25 µs: the paper's unit, "at 1560fps, the frames are twelve row times
apart"; a 320×240 row bins two sensor rows and lasts two row times), from the geometry: for each camera and
each point of the centre third, how far the time a reconstruction assumes is from the true exposure time of
that point — naive: the camera's vertical shift less the median shift (the constant part is a time origin);
retimed: the shift left after cancelling it at the image centre with the calibrated homography; sliced: the
shift left after the per-pixel correction with the calibrated homography.

Sliding colour errors (CVPR04 §5: "once we slice the images, the color offsets of the images also create a
sliding pattern in the video"): :func:`colour_error_scroll` follows each row's mean colour error over the
static background from frame to frame and reports the shift, rows per frame, at which consecutive changes
correlate best. Unsliced, each camera's colour offset fills one whole frame; nothing slides. Sliced, each frame
is a stack of bands from different cameras, and the bands move down by (1/h) / row time per frame.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable

import numpy as np

from common.errors import ConfigError
from evaluation.highspeed.methods import match_method
from evaluation.highspeed.rupture import (
    MOTION_THRESHOLD_DN,
    MOVING_ID,
    burst_frames,
    rupture_origins,
)
from evaluation.metrics import fit_affine_colour, ideal_camera_dn, iou, psnr_db, ssim
from evaluation.truth import GroundTruth
from pipeline.highspeed.planning import alignment_depth_of_field
from pipeline.highspeed.reconstruct import Reconstruction, Sequence
from pipeline.highspeed.volume import vertical_shift_rows
from pipeline.regions import central_grid, centre_third
from pipeline.robust import nanmedian0
from simulator.config import CaptureConfig
from simulator.rig import Rig
from simulator.timing import rendered_row_time_s

__all__ = ["score_methods", "ideal_camera", "timing_errors", "dof_limits_m", "matched", "colour_error_scroll",
           "DOF_TOLERANCE_PX"]

DOF_TOLERANCE_PX = 1.0  #: alignment error allowed inside the depth of field, px (CVPR04 §3.3: "one pixel")
SCROLL_MAX_ROWS = 16  #: largest scroll searched by :func:`colour_error_scroll`, rows per frame
SCROLL_SMOOTHING_ROWS = 5  #: box over rows against each row's noise and Bayer-row structure, rows
SCROLL_MIN_CORRELATION = 0.3  #: below this best correlation, nothing is said to slide


def ideal_camera(light: np.ndarray, delivered: np.ndarray, region) -> np.ndarray:
    """The calibrated target response (3×4): ``light`` the ColorChecker radiance that reached the reference
    camera, ``delivered`` (H, W, 3) what the calibrated camera made of it, fitted over ``region``."""
    mask = np.zeros(light.shape[:2], bool)
    mask[region] = True
    return fit_affine_colour(light[None], delivered[None], mask[None])


def timing_errors(homographies: dict, true_H: dict, resolution, row_times_per_row: float = 1.0) -> dict:
    """(median, max) timing error per method over the centre third, in sensor row times: image rows times
    ``row_times_per_row`` (2 at 320×240, whose rows bin two sensor rows read in two row times)."""
    pts = central_grid(resolution)
    centre = np.array([[resolution[0] / 2, resolution[1] / 2]])
    errs = {"naive": [], "retimed": [], "retimed_sliced": []}
    origin = np.median([vertical_shift_rows(H, centre)[0] for H in homographies.values()])
    for k, H in homographies.items():
        true = vertical_shift_rows(true_H[k], pts)
        errs["naive"].append(np.abs(true - origin))
        errs["retimed"].append(np.abs(true - vertical_shift_rows(H, centre)[0]))
        errs["retimed_sliced"].append(np.abs(true - vertical_shift_rows(H, pts)))
    return {m: (float(np.median(np.concatenate(v))) * row_times_per_row,
                float(np.max(np.concatenate(v))) * row_times_per_row) for m, v in errs.items()}


def dof_limits_m(rig: Rig) -> dict:
    """The alignment depth of field of the rig at its resolution: the widest camera separation, the lens's
    focal length and the rendered pixel pitch, ±:data:`DOF_TOLERANCE_PX` (as ``camarray dof``)."""
    p = rig.positions_m
    baseline = float(np.max(np.linalg.norm(p[:, None] - p[None], axis=-1))) if len(p) > 1 else 0.0
    if baseline == 0.0:
        return {"near_m": 0.0, "far_m": float("inf"), "baseline_m": 0.0}
    cfg = rig.config
    dof = alignment_depth_of_field(cfg.object_distance_m, baseline, cfg.focal_length_m,
                                   cfg.pixel_pitch_at_resolution_m, DOF_TOLERANCE_PX)
    return {**dof, "baseline_m": baseline}


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def _moving(seq: np.ndarray) -> np.ndarray:
    background = nanmedian0(seq)  # pixels no camera saw have no background: NaN, then not moving
    return np.linalg.norm(np.nan_to_num(seq - background), axis=-1) > MOTION_THRESHOLD_DN


def colour_error_scroll(seq: np.ndarray, ideal: np.ndarray, static: np.ndarray) -> dict:
    """How the colour errors of the static background move between frames: ``seq`` and ``ideal`` (F, H, W, 3),
    ``static`` (H, W) the pixels whose object never changes. Colour error: each channel's error less the
    pixel's mean error (brightness), R and B. Per frame, its mean over each row's static pixels. Then the
    change from one frame to the next, smoothed over :data:`SCROLL_SMOOTHING_ROWS` rows. Then the shift s
    (rows per frame) that maximises the mean correlation of change f with change f + 1 shifted by s; NaN when
    that correlation is below :data:`SCROLL_MIN_CORRELATION` (nothing slides)."""
    err = seq - ideal
    chroma = (err - err.mean(axis=-1, keepdims=True))[..., [0, 2]]
    ok = static & np.isfinite(chroma).all(axis=(0, -1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        profile = np.nanmean(np.where(ok[None, ..., None], chroma, np.nan), axis=2)  # (F, H, 2)
    profile = profile[:, np.isfinite(profile).all(axis=(0, 2))]
    change = np.diff(profile, axis=0)
    n_rows = change.shape[1]
    if len(change) < 2 or n_rows <= 2 * SCROLL_MAX_ROWS:  # (before the smoothing, which refuses empty axes)
        return {"rows_per_frame": float("nan"), "correlation": float("nan"), "correlation_unshifted": float("nan")}
    kernel = np.ones(SCROLL_SMOOTHING_ROWS) / SCROLL_SMOOTHING_ROWS
    change = np.apply_along_axis(np.convolve, 1, change, kernel, mode="same")
    lags = np.arange(-SCROLL_MAX_ROWS, SCROLL_MAX_ROWS + 1)
    corr = np.zeros(len(lags))
    for a, b in zip(change[:-1], change[1:], strict=True):
        for i, s in enumerate(lags):
            x, y = (a[:n_rows - s], b[s:]) if s >= 0 else (a[-s:], b[:n_rows + s])
            x, y = (x - x.mean(axis=0)).ravel(), (y - y.mean(axis=0)).ravel()
            corr[i] += float(x @ y / max(np.sqrt((x @ x) * (y @ y)), 1e-12))
    corr /= len(change) - 1
    best = int(np.argmax(corr))
    slides = corr[best] >= SCROLL_MIN_CORRELATION
    return {"rows_per_frame": float(lags[best]) if slides else float("nan"), "correlation": float(corr[best]),
            "correlation_unshifted": float(corr[SCROLL_MAX_ROWS])}


def matched(recon: Reconstruction, gt_times: np.ndarray, hz: float) -> dict:
    """Per method, (frames, ground-truth indices) of the frames that are scored: every method over the **same
    span of time** — the instants all three cover inside the ground truth's span — the interleaved ones on the
    slots both sequences share, the sliced ones at their own instants.

    A common span matters when the scene changes: the sliced sequence starts later (every pixel of the centre
    third must be bracketed), and scored over its own span the balloon had fewer frames before the burst, where
    the moving-object IoU means something, than the interleaved ones — its IoU fell with slicing for that
    reason alone."""
    def gt_index(t):
        return int(np.clip(np.round((t - gt_times[0]) * hz), 0, len(gt_times) - 1))

    interleaved = ("naive", "retimed")
    times = {n: dict(zip(np.round(recon.coverage[n].slots_s, 9), recon.sequences[n].times_s, strict=True))
             for n in interleaved}
    slots = sorted(set.intersection(*[{s for s, t in times[n].items() if gt_times[0] <= t <= gt_times[-1]}
                                      for n in interleaved]))  # the same frames for both
    sliced = recon.sequences["retimed_sliced"]
    keep = [i for i, t in enumerate(sliced.times_s) if np.min(np.abs(gt_times - t)) < 1e-9]
    if slots and keep:  # the span all three cover (with none, there is nothing to narrow)
        spans = [(min(times[n][s] for s in slots), max(times[n][s] for s in slots)) for n in interleaved]
        spans.append((sliced.times_s[keep[0]], sliced.times_s[keep[-1]]))
        t_lo, t_hi = max(a for a, _ in spans), min(b for _, b in spans)
        slots = [s for s in slots if all(t_lo <= times[n][s] <= t_hi for n in interleaved)]
        keep = [i for i in keep if t_lo <= sliced.times_s[i] <= t_hi]
    out = {}
    for n in interleaved:
        index = {s: i for i, s in enumerate(np.round(recon.coverage[n].slots_s, 9))}
        out[n] = (recon.sequences[n].frames[[index[s] for s in slots]], [gt_index(times[n][s]) for s in slots])
    out["retimed_sliced"] = (sliced.frames[keep], [int(np.argmin(np.abs(gt_times - sliced.times_s[i]))) for i in keep])
    return out


def _burst_frames(scores: dict, sequences: dict, gt: GroundTruth) -> dict:
    """The frames of the retimed + sliced sequence during the burst (:func:`burst_frames`): their ground-truth
    instants and every method's PSNR in the centre third there (each method's frame nearest in time)."""
    sliced_idx = sequences["retimed_sliced"][1]
    shown = burst_frames(gt.ids, sliced_idx)
    psnr = {}
    for name, (_, idx) in sequences.items():
        per = scores["methods"][name]["psnr_center_db_per_frame"]
        psnr[name] = [per[int(np.argmin(np.abs(np.asarray(idx) - sliced_idx[i])))] for i in shown]
    box = []
    if shown:  # where the balloon is, grown by half its size on every side (burst.png's close-ups)
        ys, xs = np.nonzero(gt.ids[sliced_idx[shown[0]]] == MOVING_ID)
        h, w = gt.ids.shape[1:]
        if len(ys):
            gy, gx = (ys.max() - ys.min() + 1) // 2, (xs.max() - xs.min() + 1) // 2
            box = [int(max(ys.min() - gy, 0)), int(min(ys.max() + gy + 1, h)),
                   int(max(xs.min() - gx, 0)), int(min(xs.max() + gx + 1, w))]
    return {"sliced_frame": shown, "ground_truth_time_s": [float(gt.times_s[sliced_idx[i]]) for i in shown],
            "psnr_center_db": psnr, "balloon_box_rows_cols_px": box}


def score_methods(recon: Reconstruction, gt: GroundTruth, colour_map: np.ndarray, homographies: dict,
                  rig: Rig, cfg: CaptureConfig, user: dict[str, Sequence] | None = None, known: dict | None = None,
                  each: Callable[[Iterable], Iterable] = lambda methods: methods) -> tuple[dict, dict, np.ndarray]:
    """``scores.json`` content, the scored sequences ({method: (frames, ground-truth indices)}) and the
    ground truth through the ideal camera.

    ``known``: methods already scored on these very inputs ({name: its ``scores.json`` entry}), taken as they
    are instead of being scored again. ``each`` wraps the loop over the methods scored (a progress bar).

    ``user``: a user's methods ({name: frames (T, H, W, 3) float32 DN and their instants, checked by
    :func:`evaluation.highspeed.methods.check_method`}), scored with the same metrics beside the built-in ones, on the
    ground-truth frames the naive interleave is scored against (:func:`evaluation.highspeed.methods.match_method`);
    their timing error is not known (None) and their entry says how many frames were given."""
    w, h = cfg.rig.resolution
    hz = gt.manifest["high_speed_hz"]
    centre = centre_third((w, h))
    common = recon.coverage["naive"].valid_all & recon.coverage["retimed"].valid_all
    rows, cols = np.nonzero(common.any(axis=1))[0], np.nonzero(common.any(axis=0))[0]
    full = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    sequences = matched(recon, gt.times_s, hz)
    for name, seq in (user or {}).items():
        frames, idx = match_method(seq.times_s, gt.times_s, hz, sequences["naive"][1])
        if not frames:
            lo, hi = gt.times_s[sequences["naive"][1]][[0, -1]] if sequences["naive"][1] else (np.nan, np.nan)
            raise ConfigError(f"method {name}: none of its {len(seq.times_s)} instants ({seq.times_s[0]:.6f}–"
                              f"{seq.times_s[-1]:.6f} s) is within half a frame time ({0.5e3 / hz:.3f} ms) of the "
                              f"ground-truth instants scored ({lo:.6f}–{hi:.6f} s); times are seconds on the "
                              "capture's clock")
        sequences[name] = (seq.frames[frames], idx)

    ideal = ideal_camera_dn(colour_map, gt.rgb)
    truth_moving = _moving(ideal)
    dof = dof_limits_m(rig)
    in_dof = (gt.depth_m >= dof["near_m"]) & (gt.depth_m <= dof["far_m"])
    true_H = {c.index: rig.homography_to_reference(c.index) for c in rig.cameras}
    timing = timing_errors(homographies, true_H, (w, h), rendered_row_time_s(cfg.timing, h) / cfg.timing.row_time_s)
    scores = {"ideal_camera": {"affine_3x4": colour_map.tolist(),
                               "fit": "3×4 affine colour map: ColorChecker radiance → calibrated reference camera, "
                                      "centre third"},
              "depth_of_field_m": dof, "methods": {}}
    known = known or {}
    scores["methods"].update({name: known[name] for name in sequences if name in known})
    for name, (seq, idx) in each([item for item in sequences.items() if item[0] not in known]):
        mask_full = common & np.isfinite(seq).all(-1).all(0)
        static = np.all(gt.ids[idx] == gt.ids[idx][:1], axis=0) & np.all(gt.ids[idx] != MOVING_ID, axis=0)
        est_moving = _moving(seq)
        psnr_center = [psnr_db(seq[i][centre], ideal[j][centre], mask_full[centre]) for i, j in enumerate(idx)]
        iou_center = [iou(est_moving[i][centre], truth_moving[j][centre]) for i, j in enumerate(idx)]
        subject = [mask_full & (gt.ids[j] == MOVING_ID) for j in idx]
        focused = [mask_full & in_dof[j] for j in idx]
        off_plane = [mask_full & ~in_dof[j] & np.isfinite(gt.depth_m[j]) for j in idx]
        scores["methods"][name] = {
            "frames": len(idx),
            "psnr_db": float(np.mean([psnr_db(seq[i], ideal[j], mask_full) for i, j in enumerate(idx)])),
            "psnr_center_db": float(np.mean(psnr_center)),
            "psnr_dof_db": _mean([psnr_db(seq[i], ideal[j], focused[i]) for i, j in enumerate(idx) if focused[i].any()]),
            "ssim": float(np.mean([ssim(np.nan_to_num(seq[i]), ideal[j], full) for i, j in enumerate(idx)])),
            "ssim_center": float(np.mean([ssim(np.nan_to_num(seq[i]), ideal[j], centre) for i, j in enumerate(idx)])),
            "psnr_off_plane_db": _mean([psnr_db(seq[i], ideal[j], off_plane[i]) for i, j in enumerate(idx)
                                        if off_plane[i].any()]),
            "ssim_dof": _mean([ssim(np.nan_to_num(seq[i]), ideal[j], full, focused[i][full])
                               for i, j in enumerate(idx) if focused[i].any()]),
            "moving_iou_center": float(np.mean(iou_center)),
            "psnr_moving_db": _mean([psnr_db(seq[i], ideal[j], subject[i]) for i, j in enumerate(idx)
                                     if subject[i].any()]),
            "colour_error_scroll": colour_error_scroll(seq, ideal[idx], static & mask_full),
            "timing_error_rows_median": timing.get(name, (None, None))[0],  # (a user's: not known)
            "timing_error_rows_max": timing.get(name, (None, None))[1],
            "ground_truth_time_s_per_frame": gt.times_s[idx].tolist(),
            "psnr_center_db_per_frame": psnr_center,
            "moving_iou_center_per_frame": iou_center,
        }
        if name in (user or {}):
            scores["methods"][name]["user_method"] = {"frames_given": len(user[name].times_s)}
    scores["methods"] = {name: scores["methods"][name] for name in sequences}  # in the methods' order
    if cfg.scene == "balloon":
        scores["rupture"] = rupture_origins(sequences, ideal, gt.ids, gt.manifest["scene_config"], rig)
        scores["burst_frames"] = _burst_frames(scores, sequences, gt)
    return scores, sequences, ideal
