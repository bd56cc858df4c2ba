"""``camarray hybrid --out DIR``: hybrid synchronous/asynchronous aperture photography, end to end (SIG05 §6.2,
fig. 12).

1. Calibrate the rig (default ``sig05-tight``, synchronous triggers) at the short exposure
   (``DIR/calibration``: homographies, plane + parallax positions, colour).
2. Split the cameras by their calibrated positions (:func:`pipeline.aperture.hybrid.checkerboard_roles`): the reference
   alone (``s``), and a checkerboard of short (``t``) and long (``w``) exposures. Each camera's exposure and
   trigger phase registers are set so that every short exposure sits in the middle of the long ones.
3. Render one synchronous frame of the ``room`` scene through the rig with those registers (``DIR/capture``),
   and a second take of the reference camera alone with the short exposure (``DIR/take``: the narrow
   aperture in space and time of fig. 12f, and — the light it gathered, before any sensor — the truth).
4. Both through the sensors with the calibrated gains and offsets; the pipeline (host data only) makes
   I_s, I_t, I_w, the alias matte, I_s + I_t − I_w and its matted version (:mod:`pipeline.aperture.hybrid`).
5. Scores against the truth (:func:`evaluation.aperture.score_hybrid`) on the fan and on the background, all
   at the long exposure's brightness; ``DIR/hybrid.png``, ``DIR/scores.md``, ``DIR/scores.json``.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from camarray.apps.common import (
    ensure_calibration,
    ideal_colour_map,
    load_frames,
    logger,
    markdown_table,
    sense,
)
from camarray.apps.pictures import contact_sheet, u8, write_png, write_scores
from camarray.apps.presets import APP_PRESETS
from common.errors import ConfigError
from common.jsonio import read_json
from evaluation.aperture import alias_energy, score_hybrid
from pipeline.aperture.hybrid import (
    ALIAS_FILTER_SIGMA_PX,
    checkerboard_roles,
    hybrid_aperture,
    normalise_exposure,
)
from pipeline.aperture.refocus import FocalPlane
from pipeline.calibration.file import load_calibration
from sensors.presets import DEFAULT_SENSOR
from simulator.capture import ensure_capture
from simulator.config import CaptureConfig
from simulator.constants import EXPOSURE_STEP_S

__all__ = ["run_hybrid", "host_pictures", "SHORT_EXPOSURE_S", "LONG_EXPOSURE_S"]

#: the apertures' exposures, short and long, s: the preset table's (camarray.apps.presets, where they are argued)
SHORT_EXPOSURE_S, LONG_EXPOSURE_S = APP_PRESETS["hybrid"].exposures_s
TAKE_SPP_FACTOR = 4  #: the take is the truth too: rendered with this many times the capture's samples
LABELS = {"single": "Is: one camera, long", "short_sap": "It: SAP, short", "long_sap": "Iw: SAP, long",
          "hybrid": "Is + It - Iw", "hybrid_matted": "matted hybrid", "single_short": "one camera, short"}


_log = logger("hybrid")


def _timing(base: CaptureConfig, roles: dict[int, str], short_s: float, long_s: float):
    """Per camera index: exposure and trigger phase; the short exposures centred in the long ones (a camera
    the calibration excluded has no role and is exposed long, unused)."""
    n = base.rig.camera_count
    lead = (long_s - short_s) / 2
    return dataclasses.replace(base.timing, exposures_s=tuple(short_s if roles.get(k) == "t" else long_s for k in range(n)),
                               phase_offsets_s=tuple(lead if roles.get(k) == "t" else 0.0 for k in range(n)))


def run_hybrid(out: str, base: CaptureConfig, depth_m: float | None = None, preset: str = DEFAULT_SENSOR,
               sensor_seed: int = 0, short_s: float = SHORT_EXPOSURE_S, long_s: float = LONG_EXPOSURE_S,
               progress: bool = True) -> dict:
    if not short_s < long_s:
        raise ConfigError(f"the short exposure {short_s:g} s must be shorter than the long one {long_s:g} s")
    cfg = dataclasses.replace(base, duration_s=1.0 / base.timing.fps,
                              timing=dataclasses.replace(base.timing.with_exposure(short_s), phase_offsets_s=()))
    paths = {name: os.path.join(out, name) for name in ("calibration", "capture", "take")}
    cal_path = os.path.join(paths["calibration"], "calibration.json")
    cal, calibration = ensure_calibration(paths["calibration"], preset, sensor_seed, progress, cfg, _log,
                                          f"the {cfg.rig.camera_count} cameras at the short exposure")
    spacing = float(calibration["summary"]["plane_parallax"]["spacing_m"])
    roles = checkerboard_roles(cal.positions_m, cal.reference, spacing)
    ref = cal.reference
    capture_cfg = dataclasses.replace(cfg, timing=_timing(cfg, roles, short_s, long_s))
    lead = (long_s - short_s) / 2
    n = cfg.rig.camera_count
    take_cfg = dataclasses.replace(cfg, only_cameras=(ref,), timing=dataclasses.replace(
        cfg.timing, phase_offsets_s=(lead,) * n), render=dataclasses.replace(
        cfg.render, spp=TAKE_SPP_FACTOR * cfg.render.spp))
    _log(f"rendering one frame: camera {ref} alone long, {sum(r == 't' for r in roles.values())} short, "
         f"{sum(r == 'w' for r in roles.values())} long ({short_s * 1e3:.3g} / {long_s * 1e3:.3g} ms)")
    ensure_capture(capture_cfg, paths["capture"], progress, ground_truth=False)
    _log(f"rendering camera {ref} again, alone, with the short exposure (the take; its light is the truth)")
    ensure_capture(take_cfg, paths["take"], progress, ground_truth=False)
    sensed = {name: os.path.relpath(sense(paths[name], cal, preset, sensor_seed, progress=progress), paths[name])
              for name in ("capture", "take")}
    host_side = host_pictures((paths["capture"], sensed["capture"]), (paths["take"], sensed["take"]), cal_path,
                              depth_m)  # the pipeline: host-side frames, registers and calibration only
    result, exposures, depth = host_side["pictures"], host_side["exposures_s"], host_side["depth_m"]
    # scores: at the long exposure's brightness
    calibrated_s = int(cal.registers[ref]["exposure"]) * EXPOSURE_STEP_S
    colour_map = ideal_colour_map(paths["calibration"], cal, calibration)
    shown = {k: result[k] for k in LABELS}
    scores, ideal, fan = score_hybrid(paths["take"], ref, colour_map, exposures["capture"][ref] / calibrated_s, shown)
    scores.update({"depth_m": depth, "reference": ref, "short_exposure_s": short_s, "long_exposure_s": long_s,
                   "cameras": {role: sorted(k for k, r in roles.items() if r == role) for role in "stw"},
                   "matte_in_focus_fraction": float(result["matte"].mean()),
                   "matte_in_focus_fraction_on_fan": float(result["matte"][fan].mean()),
                   "alias_energy_background_dn2": _alias_energies(result, fan),
                   "seed": cfg.seed, "sensor_seed": sensor_seed})
    _write(out, scores, shown, ideal, result["matte"])
    return scores


def host_pictures(capture: tuple[str, str], take: tuple[str, str], cal_path: str,
                  depth_m: float | None = None) -> dict:
    """The pipeline's part of ``camarray hybrid``, from what the host has alone: its calibration
    (``cal_path``: homographies, positions, colour) and two host-side captures, each (directory, its sensor
    capture) — the one-frame capture of the three roles and the reference camera's short take. The cameras'
    roles (checkerboard of short and long around the reference), their exposures as commanded, and the
    pictures of :func:`pipeline.aperture.hybrid.hybrid_aperture` focused at ``depth_m`` (default: the
    calibration's object plane) plus the single short take. Runs with every truth file deleted."""
    calibration = read_json(cal_path, ConfigError, f"{cal_path} is unreadable")
    cal = load_calibration(cal_path)
    roles = checkerboard_roles(cal.positions_m, cal.reference,
                               float(calibration["summary"]["plane_parallax"]["spacing_m"]))
    frames, exposures = {}, {}
    for name, (directory, sensor) in (("capture", capture), ("take", take)):
        by_frame, _, host = load_frames(directory, {0}, sensor, cal_path)
        frames[name] = by_frame[0]
        exposures[name] = {k: t.exposure_s for k, t in host.camera_timing.items()}
    depth = depth_m or float(cal.object_distance_m)
    pictures = hybrid_aperture(frames["capture"], exposures["capture"], roles, cal, FocalPlane(depth))
    ref = cal.reference
    pictures["single_short"] = normalise_exposure(cal, ref, frames["take"][ref],
                                                  exposures["capture"][ref] / exposures["take"][ref])
    return {"pictures": pictures, "exposures_s": exposures, "roles": roles, "depth_m": depth}


def _alias_energies(result: dict, fan: np.ndarray) -> dict:
    """SIG05 §6.2's aliases, measured: the high-frequency energy (:func:`evaluation.aperture.alias_energy`) on the
    background (off the fan's disc, the focal plane) of what each hybrid adds to I_s — I_t − I_w, and the
    matted m·(I_t − I_w) — and, for scale, of I_s's own detail there."""
    d = result["short_sap"] - result["long_sap"]
    single = result["single"]
    return {"unmatted": alias_energy(d, ~fan, ALIAS_FILTER_SIGMA_PX),
            "matted": alias_energy(result["matte"][..., None] * d, ~fan, ALIAS_FILTER_SIGMA_PX),
            "single_detail": alias_energy(single, ~fan, ALIAS_FILTER_SIGMA_PX)}


def _write(out: str, scores: dict, pictures: dict, ideal: np.ndarray, matte: np.ndarray) -> None:
    grey = np.repeat((matte * 255).astype(np.uint8)[..., None], 3, -1)
    tiles = [u8(pictures[k]) for k in ("single", "short_sap", "long_sap")] + [grey]
    tiles += [u8(pictures[k]) for k in ("hybrid", "hybrid_matted", "single_short")] + [u8(ideal)]
    labels = [LABELS[k] for k in ("single", "short_sap", "long_sap")] + ["alias matte (white: kept, the views agree)"]
    labels += [LABELS[k] for k in ("hybrid", "hybrid_matted", "single_short")] + ["truth"]
    write_png(os.path.join(out, "hybrid.png"), contact_sheet(tiles, labels, cols=4))
    lines = markdown_table(["method", "PSNR fan dB", "PSNR background dB", "SSIM fan", "SSIM background"],
                           [[LABELS[name], f"{s['psnr_fan_db']:.2f}", f"{s['psnr_background_db']:.2f}",
                             f"{s['ssim_fan']:.3f}", f"{s['ssim_background']:.3f}"] for name, s in scores["methods"].items()])
    c = scores["cameras"]
    lines += ["", f"Focused at {scores['depth_m']:g} m on the fan; camera {scores['reference']} alone (I_s) and "
              f"{len(c['w'])} cameras (I_w) exposed {scores['long_exposure_s'] * 1e3:.3g} ms, {len(c['t'])} cameras "
              f"(I_t) {scores['short_exposure_s'] * 1e3:.3g} ms in the middle of it; every picture at the long "
              "exposure's brightness. Truth: the light the reference camera gathered in the short exposure, "
              "through the ideal camera.",
              "", f"Alias matte: white (kept) on {scores['matte_in_focus_fraction']:.3f} of the picture, where the "
              "aperture's views agree — in focus, or too smooth for parallax to show (the blurred wall) — and on "
              f"{scores['matte_in_focus_fraction_on_fan']:.3f} of the fan's disc.",
              "", "Aliases off the focal plane (SIG05 §6.2), measured on the background (all but the fan's disc): the "
              "high-frequency energy (less a Gaussian low-pass of σ = "
              f"{ALIAS_FILTER_SIGMA_PX:g} px) of what the hybrid adds to I_s — I_t − I_w "
              f"{scores['alias_energy_background_dn2']['unmatted']:.2f} DN², matted m·(I_t − I_w) "
              f"{scores['alias_energy_background_dn2']['matted']:.2f} DN² — against I_s's own detail there, "
              f"{scores['alias_energy_background_dn2']['single_detail']:.2f} DN² (sensor noise counts in each). "
              "Background PSNR, matted hybrid less the single long camera: "
              f"{scores['methods']['hybrid_matted']['psnr_background_db'] - scores['methods']['single']['psnr_background_db']:+.2f} dB "
              "(the paper's claim, defocus cancelling: 0).",
              "", "hybrid.png: I_s | I_t | I_w | the alias matte; I_s + I_t − I_w | matted | one camera with the "
              "short exposure | truth."]
    write_scores(out, lines, scores, {"render_dir": os.path.join(out, "capture"), "files": ["hybrid.png"],
                                      "command": "camarray hybrid"})
