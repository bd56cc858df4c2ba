"""``camarray sap foliage --out DIR``: seeing through foliage, end to end (SIG05 §6.1, fig. 11).

1. Render, through the rig (default ``sig05-foliage-90``, synchronous triggers), ``--duration`` (1 s: 30
   frames) of the foliage scene (``DIR/capture``, no ground truth); and one frame each of the same scene
   with ground truth (``DIR/leaves``: the reference camera's true occluder matte, from its ids) and without
   its leaves (``DIR/truth``: the occluder-free view).
2. Calibrate the rig (``DIR/capture/targets``: homographies, plane + parallax, colour) and pass the capture
   through the sensors with the calibrated registers.
3. The pipeline, host-side data only: every camera's frames colour-corrected; per-camera mattes from the
   temporal variance (:mod:`pipeline.aperture.matting`); at frame ``--frame``: the reference camera alone, plain
   synthetic aperture (mean over every camera, :mod:`pipeline.aperture.refocus`) and matted synthetic aperture
   (Σ matted / Σ mattes), focused at ``--depth`` (default: the object plane, where the people stand).
4. Scores against the truth (:mod:`evaluation.aperture`) on the subject's pixels: PSNR, SSIM, visible
   fraction; the reference camera's matte against its true matte; ``DIR/foliage.png`` (single view | plain
   SAP | matted SAP | ground truth, and the mattes), ``DIR/scores.md``, ``DIR/scores.json``, and a focal-stack
   video of the matted aperture ``DIR/focal_stack.mp4``.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from camarray.apps.aperture.refocus import stack_depths
from camarray.apps.common import (
    ensure_calibration,
    ideal_colour_map,
    load_frames,
    logger,
    markdown_table,
    sense,
)
from camarray.apps.pictures import (
    UNMEASURED_RGB,
    contact_sheet,
    u8,
    write_mp4,
    write_png,
    write_scores,
)
from common.errors import ConfigError
from evaluation.aperture import (
    MIXED_BAND_PX,
    STRAY_PX,
    contrast_gain,
    score_apertures,
    score_matte,
    stray_share,
)
from evaluation.truth import load_ground_truth
from pipeline.aperture.matting import MIN_WINDOW_FRAMES, matted_refocus, temporal_mattes
from pipeline.aperture.refocus import FocalPlane, refocus
from scenes.foliage import LEAVES_ID, SUBJECT_IDS
from sensors.presets import DEFAULT_SENSOR
from simulator.capture import ensure_capture
from simulator.config import CaptureConfig

__all__ = ["run_foliage", "host_pictures"]

_log = logger("sap")


def run_foliage(out: str, base: CaptureConfig, depth_m: float | None = None, frame: int = 0,
                preset: str = DEFAULT_SENSOR, sensor_seed: int = 0, progress: bool = True,
                matte_window: int | None = None) -> dict:
    cfg = dataclasses.replace(base, scene="foliage")
    if frame < 0 or (frame + 1) / cfg.timing.fps > cfg.duration_s + 1e-9:
        raise ConfigError(f"--frame {frame}: {cfg.duration_s:g} s at {cfg.timing.fps:g} fps has frames 0.."
                          f"{int(cfg.duration_s * cfg.timing.fps + 1e-9) - 1}")
    # the truth's captures run up to the scored frame, so that its instant has ground truth of its own
    one = dataclasses.replace(cfg, duration_s=(frame + 1) / cfg.timing.fps)
    paths = {name: os.path.join(out, name) for name in ("capture", "leaves", "truth")}
    _log(f"rendering {cfg.duration_s:g} s of the foliage scene through {cfg.rig.camera_count} cameras")
    ensure_capture(cfg, paths["capture"], progress, ground_truth=False)
    _log(f"rendering {frame + 1} frame(s) with ground truth (up to the scored frame), with and without the leaves")
    ensure_capture(one, paths["leaves"], progress, ground_truth=True)
    ensure_capture(dataclasses.replace(one, scene_params={**one.scene_params, "leaves": False}), paths["truth"], progress,
            ground_truth=True)
    cal, calibration = ensure_calibration(paths["capture"], preset, sensor_seed, progress, log=_log)
    capture = os.path.relpath(sense(paths["capture"], cal, preset, sensor_seed, progress=progress), paths["capture"])
    host_side = host_pictures(paths["capture"], capture, frame, depth_m, matte_window)  # host-side data only
    host, views, mattes, n_frames = host_side["host"], host_side["views"], host_side["mattes"], host_side["frames"]
    cameras, depth, ref = sorted(views), host_side["depth_m"], cal.reference
    plane = FocalPlane(depth)
    (plain, plain_w), (matted, matted_w) = host_side["plain_sap"], host_side["matted_sap"]
    # scores
    colour_map = ideal_colour_map(paths["capture"], cal, calibration)
    instant = host.frame(ref, frame).mid_exposure_s(views[ref].shape[0] / 2)
    leaves_gt = load_ground_truth(paths["leaves"])
    j = int(np.argmin(np.abs(leaves_gt.times_s - instant)))
    true_matte = np.isin(leaves_gt.ids[j], SUBJECT_IDS)  # where the reference camera sees a subject
    pictures = {"single_camera": (views[ref], true_matte), "plain_sap": (plain, plain_w > 0),
                "matted_sap": (matted, matted_w > 0)}
    scores, ideal, subject = score_apertures(paths["truth"], instant, colour_map, SUBJECT_IDS, pictures)
    scores.update({"depth_m": depth, "frame": frame, "frames": n_frames, "cameras": len(cameras),
                   "matte_window_frames": matte_window,
                   "matte_vs_true_reference": score_matte(mattes[ref] > 0, true_matte, leaves_gt.ids[j], LEAVES_ID),
                   "matte_windows": _matte_windows(host_side["reference_series"], frame, true_matte,
                                                   leaves_gt.ids[j]),
                   "stray": stray_share(matted_w, subject),
                   "matted_fraction_mean": float(np.mean([m.mean() for m in mattes.values()])),
                   "seed": cfg.seed, "sensor_seed": sensor_seed})
    scores["snr"] = _noise_gains(paths["capture"], cal, preset, sensor_seed, frame, plane, mattes, subject)
    seen = subject & (matted_w > 0)
    scores["signal"] = {"pixels": int(seen.sum()),  # §6.1: plain keeps K/N of the subject's contrast, matted all
                        "plain": {"measured_gain": contrast_gain(plain, ideal, seen),
                                  "predicted_k_over_n": float(np.mean(matted_w[seen] / plain_w[seen]))},
                        "matted": {"measured_gain": contrast_gain(matted, ideal, seen), "predicted": 1.0}}
    _write(out, scores, pictures, ideal, mattes[ref], true_matte)
    stack = [u8(matted_refocus(views, mattes, cal, FocalPlane(float(z)))[0])
             for z in stack_depths(0.6 * depth, 1.6 * depth, 9)]
    write_mp4(os.path.join(out, "focal_stack.mp4"), stack, fps=3.0)
    return scores


def host_pictures(capture_dir: str, capture: str, frame: int = 0, depth_m: float | None = None,
                  matte_window: int | None = None) -> dict:
    """The pipeline's part of ``camarray sap``, from what the host has alone — ``capture_dir``'s
    ``calibration.json`` and its host-side capture ``capture`` (streamed frames): every camera's temporal
    matte over the capture (or over ±``matte_window`` frames around ``frame``), and frame ``frame``'s plain
    and matted synthetic apertures focused at ``depth_m`` (default: the calibration's object plane), each
    (picture, weight). Runs with every truth file deleted."""
    by_frame, cal, host = load_frames(capture_dir, None, capture)
    n_frames = len(by_frame)
    if not 0 <= frame < n_frames:
        raise ConfigError(f"--frame {frame}: the capture has frames 0..{n_frames - 1}")
    stacks = [by_frame[f] for f in range(n_frames)]
    series = {k: np.stack([s[k] for s in stacks]) for k in sorted(stacks[0])}
    mattes = temporal_mattes(series, at=frame, window=matte_window)
    depth = depth_m or float(cal.object_distance_m)
    views = stacks[frame]
    return {"host": host, "views": views, "mattes": mattes, "frames": n_frames, "depth_m": depth,
            "reference_series": series[cal.reference],
            "plain_sap": refocus(views, cal, FocalPlane(depth), "mean"),
            "matted_sap": matted_refocus(views, mattes, cal, FocalPlane(depth))}


MATTE_WINDOWS = (None, 10, 5, 2)  #: the reference camera's matte is scored over these windows, ±frames (None:
#: the whole capture, the paper's), whichever one the pictures use


def _matte_windows(series: np.ndarray, frame: int, true_matte: np.ndarray, ids: np.ndarray) -> dict:
    """The reference camera's matte at ``frame`` over each of :data:`MATTE_WINDOWS` that the capture's length
    allows, scored against its true matte: what a shorter window gains in precision and loses in recall."""
    out = {}
    for w in MATTE_WINDOWS:
        if w is None or MIN_WINDOW_FRAMES <= 2 * w + 1 <= len(series):
            m = temporal_mattes({0: series}, at=frame, window=w)[0] > 0
            out["whole" if w is None else f"±{w}"] = score_matte(m, true_matte, ids, LEAVES_ID)
    return out


def _noise_gains(capture_dir: str, cal, preset: str, sensor_seed: int, frame: int, plane: FocalPlane,
                 mattes: dict, subject: np.ndarray) -> dict:
    """SIG05 §6.1's noise claims, measured: the same rendered frame exposed twice by the same cameras (fresh
    temporal noise, as pressing the trigger again), each time made into the three pictures; a picture's noise
    is the spread of the difference of its two versions / √2 over the subject. Averaging N views lowers the
    noise by √N (plain) and K matted views by √K (matted), N and K the pictures' weights at each pixel; the
    measured ratios to the single camera's noise sit beside those predictions (mean over the subject)."""
    from camarray.cameras.host import ArrayHost  # noqa: PLC0415

    host = ArrayHost(capture_dir, preset, sensor_seed)
    for k, r in cal.registers.items():
        host.set_registers(k, host.registers(k).with_(gain=tuple(r["gain"]), offset=tuple(r["offset"])))
    takes = []
    for _ in range(2):
        views = {k: cal.correct(k, v) for k, v in host.capture_rgb(frame=frame).items()
                 if k in cal.homographies}
        plain, n = refocus(views, cal, plane, "mean")
        matted, kk = matted_refocus(views, mattes, cal, plane)
        takes.append({"single_camera": views[cal.reference], "plain_sap": plain, "matted_sap": matted})
    ok = subject & (kk > 0) & np.isfinite(takes[0]["matted_sap"]).all(-1)
    sigma = {name: float(np.std((takes[0][name] - takes[1][name])[ok]) / np.sqrt(2)) for name in takes[0]}
    return {"noise_dn": sigma, "pixels": int(ok.sum()),
            "plain": {"measured_gain": sigma["single_camera"] / sigma["plain_sap"],
                      "predicted_gain_sqrt_n": float(np.mean(np.sqrt(n[ok])))},
            "matted": {"measured_gain": sigma["single_camera"] / sigma["matted_sap"],
                       "predicted_gain_sqrt_k": float(np.mean(np.sqrt(kk[ok]))),
                       "k_mean": float(np.mean(kk[ok])), "n": int(n.max())}}


def _write(out: str, scores: dict, pictures: dict, ideal: np.ndarray, matte: np.ndarray, true_matte: np.ndarray):
    shown = {name: u8(np.nan_to_num(p[0])) for name, p in pictures.items()}
    shown["matted_sap"][~np.isfinite(pictures["matted_sap"][0]).all(-1)] = UNMEASURED_RGB  # unreached, not dark
    grey = [np.repeat((m * 255).astype(np.uint8)[..., None], 3, -1) for m in (matte, true_matte)]
    tiles = [shown["single_camera"], shown["plain_sap"], shown["matted_sap"], u8(ideal), *grey]
    labels = ["one camera (the reference)", "plain synthetic aperture",
              "matted synthetic aperture (magenta: no matted ray)", "truth: the scene without its leaves",
              "reference camera's matte (white: moving)", "its true matte (white: a subject)"]
    write_png(os.path.join(out, "foliage.png"), contact_sheet(tiles, labels, cols=3))
    lines = markdown_table(["method", "PSNR subject dB", "SSIM subject", "visible fraction"],
                           [[name, f"{s['psnr_subject_db']:.2f}", f"{s['ssim_subject']:.3f}", f"{s['visible_fraction']:.3f}"]
                            for name, s in scores["methods"].items()])
    m, st = scores["matte_vs_true_reference"], scores["stray"]
    window = scores["matte_window_frames"]
    lines += ["", f"Focused at {scores['depth_m']:g} m, frame {scores['frame']} of {scores['frames']}, "
              f"{scores['cameras']} cameras; mattes from the temporal variance over "
              + ("every frame (SIG05 §6.1: each second)" if window is None else f"±{window} frames around frame {scores['frame']}")
              + f". Reference camera's matte against its true matte: precision {m['all_pixels']['precision']:.3f}, "
              f"recall {m['all_pixels']['recall']:.3f}; mean matted fraction {scores['matted_fraction_mean']:.3f}. "
              f"Of the matted picture's reached pixels, {st['of_reached']:.3f} lie more than {STRAY_PX} px from the "
              f"subject (halo and leaf confetti: {st['of_picture']:.3f} of the picture, {st['upper_half_of_picture']:.3f} "
              "of its upper half).",
              "", "The reference camera's matte over shorter windows (SIG05 §6.1 takes each second), against its "
              f"true matte at frame {scores['frame']}; without the mixed band: the pixels within {MIXED_BAND_PX} px of "
              "the true silhouette's edge left out (the truth's ids are each pixel's centre ray); false positives, "
              "as a share of the matte, by what the pixel shows at that instant:", "",
              *markdown_table(["window", "precision", "recall", "precision without mixed band", "recall without mixed band",
                               "false: a leaf", "false: backdrop"],
                              [[name, f"{r['all_pixels']['precision']:.3f}", f"{r['all_pixels']['recall']:.3f}",
                                f"{r['without_mixed_band']['precision']:.3f}", f"{r['without_mixed_band']['recall']:.3f}",
                                f"{r['false_positive_share']['occluder']:.3f}",
                                f"{r['false_positive_share']['backdrop_and_other']:.3f}"]
                               for name, r in scores["matte_windows"].items()]),
              "", f"Noise (SIG05 §6.1), measured by exposing frame {scores['frame']} twice: single camera "
              f"{scores['snr']['noise_dn']['single_camera']:.2f} DN; plain SAP {scores['snr']['noise_dn']['plain_sap']:.2f} DN "
              f"(gain {scores['snr']['plain']['measured_gain']:.1f}, √N predicts {scores['snr']['plain']['predicted_gain_sqrt_n']:.1f}); "
              f"matted {scores['snr']['noise_dn']['matted_sap']:.2f} DN (gain {scores['snr']['matted']['measured_gain']:.1f}, "
              f"√K predicts {scores['snr']['matted']['predicted_gain_sqrt_k']:.1f}, mean K {scores['snr']['matted']['k_mean']:.1f} "
              f"of N = {scores['snr']['matted']['n']}).",
              "", f"Signal (SIG05 §6.1): the share of the truth's contrast on the subject each aperture keeps — plain "
              f"{scores['signal']['plain']['measured_gain']:.2f} (K/N predicts {scores['signal']['plain']['predicted_k_over_n']:.2f}), "
              f"matted {scores['signal']['matted']['measured_gain']:.2f} (predicted 1).",
              "", "foliage.png: single camera | plain SAP | matted SAP (magenta where no matted ray reached); "
              "below, the truth without the leaves | the reference camera's matte from temporal variance | its "
              "true matte (subject ids)."]
    write_scores(out, lines, scores, {"render_dir": os.path.join(out, "capture"), "files": ["foliage.png"],
                                      "command": "camarray sap"})
