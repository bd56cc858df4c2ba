"""``camarray mosaic --video N --out DIR``: an HDR video mosaic of the vista with a car driving through it,
N frames at 30 fps (SIG05's title — the array records *video* — and §4.1's mosaics, frame by frame).

1. Renders: the light box, the lens chart and the registration wall as the stills' (``DIR/lightbox``,
   ``DIR/chart``, ``DIR/wall``, shared with ``camarray mosaic --out DIR``), and N frames of the vista with the
   car (``DIR/video/capture``), every camera triggered at once (synchronous, as a video mosaic needs).
2. Calibration and registration as the stills' (:func:`camarray.apps.mosaic.run.calibrate_mount`,
   :func:`~camarray.apps.mosaic.run.register_mount`): the mount is rigid, so it is registered **once**, on
   the wall, and that registration serves every frame.
3. Two meterings (:data:`VIDEO_METHODS`): *metered*, each camera's exposure metered before recording on the
   first frame with the car parked (``DIR/video/metering``), then locked; and *four-exposure*, the designed
   tiling. A moving scene's light depends on how long each row exposes, so each is rendered at its exposures
   (``DIR/video/metered``, ``DIR/video/four-exposure``). Per frame, what a following auto-exposure would ask
   to change (:func:`pipeline.mosaic.stitch.follow_exposures`: one metering step per frame, with a
   deadband); each frame composited as the stills are.
4. The truth: the virtual wide camera, a global shutter at the instant the cameras' middle rows are exposed,
   one frame per frame (``DIR/video/truth``). Scores per frame (:func:`evaluation.mosaic.score_mosaics`):
   HDR-FLIP, RMS log₂ error and the unmeasured share, whole and inside the four-exposure tiling; the drift of
   each mosaic's brightness from frame 0 (:func:`evaluation.mosaic.brightness_drift_stops`: flicker).

Writes ``DIR/video/video.mp4`` (metered | four-exposure | truth | four-exposure's error, one tone map for all
frames), ``per_frame.png``, ``scores.md`` and ``scores.json``.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from camarray.apps.common import logger, markdown_table
from camarray.apps.mosaic.run import (
    ERROR_SCALE_STOPS,
    FOUR_REGION,
    PICTURE_STEP,
    calibrate_mount,
    clipped_in_truth,
    composite_mosaic,
    error_grey,
    error_tile,
    mount_holes,
    register_mount,
    render_targets,
    tiling_regions,
    truth_config,
)
from camarray.apps.pictures import (
    UNMEASURED_RGB,
    colour_bar,
    contact_sheet,
    hdr_pictures,
    write_mp4,
    write_scores,
)
from camarray.cameras.host import ArrayHost
from evaluation.mosaic import LUMA, brightness_drift_stops, score_mosaics
from pipeline.mosaic.stitch import (
    follow_exposures,
    meter,
    mosaic_camera,
)
from scenes import scene_config
from sensors.presets import DEFAULT_SENSOR
from sensors.registers import EXPOSURE_STEP_S
from simulator.capture import ensure_capture
from simulator.config import CaptureConfig
from simulator.constants import NATIVE_RESOLUTION, NATIVE_ROW_TIME_S

__all__ = ["run_mosaic_video", "VIDEO_METHODS", "MIN_VIDEO_FRAMES"]

VIDEO_METHODS = ("metered", "four-exposure")  #: the meterings the video records (uniform is the stills' baseline)
MIN_VIDEO_FRAMES = 2
#: the truth's instant in each frame: the cameras' middle rows' start of exposure (a rolling shutter reads the
#: rows out over 24.6 ms, so a mosaic frame is no one instant; the car's rows are near the middle of theirs)
TRUTH_PHASE_S = NATIVE_ROW_TIME_S * NATIVE_RESOLUTION[1] / 2

_log = logger("mosaic --video")


def video_config(base: CaptureConfig, frames: int) -> CaptureConfig:
    """The vista with the car (at the scene's default 20 m/s, :class:`scenes.vista.VistaConfig`, unless the user
    set a speed), ``frames`` frames, every camera at once."""
    params = {"vehicle": True, **dict(base.scene_params)}
    return dataclasses.replace(base, duration_s=frames / base.timing.fps, scene_params=params,
                               timing=dataclasses.replace(base.timing, trigger="synchronous"))


def run_mosaic_video(out: str, base: CaptureConfig, frames: int, preset: str = DEFAULT_SENSOR,
                     sensor_seed: int = 0, progress: bool = True) -> dict:
    """The whole chain (module docstring); returns the scores written to ``DIR/video/scores.json``."""
    t0 = time.perf_counter()
    cfg = video_config(base, frames)
    video = os.path.join(out, "video")
    paths = {name: os.path.join(out, name) for name in ("lightbox", "chart", "wall")}
    paths |= {name: os.path.join(video, name) for name in ("metering", *VIDEO_METHODS, "truth")}
    render_targets(base, paths, preset, sensor_seed, progress)  # as the stills' (reused from them)
    cal = calibrate_mount(paths, preset, sensor_seed)
    reg = register_mount(paths, cal, preset, sensor_seed)
    clock = {"calibration_and_registration_s": time.perf_counter() - t0}
    t = time.perf_counter()
    steps = _meter(cfg, paths["metering"], preset, sensor_seed, progress)
    clock["metering_s"], t = time.perf_counter() - t, time.perf_counter()
    hosts = {}
    for m in VIDEO_METHODS:
        _log(f"{m}: rendering {frames} frames of the {cfg.scene} with the car through {cfg.rig.camera_count} "
             f"cameras at their exposures ({min(steps[m].values())}–{max(steps[m].values())} steps)")
        ensure_capture(_at_exposures(cfg, steps[m]), paths[m], progress, ground_truth=False)
        hosts[m] = ArrayHost(paths[m], preset, sensor_seed)
    K, size = mosaic_camera(reg, hosts["metered"].resolution)
    _log(f"the truth: {frames} frames of a virtual wide camera, {size[0]}x{size[1]}")
    ensure_capture(_video_truth_config(cfg, K, size), paths["truth"], progress, ground_truth=False)
    clock["render_s"], t = time.perf_counter() - t, time.perf_counter()
    regions, _ = tiling_regions(paths["four-exposure"], steps["four-exposure"], reg, K, size,
                                hosts["four-exposure"].resolution)
    per_frame, pictures = [], []
    for f in range(frames):
        _log(f"frame {f + 1} of {frames}: capturing, compositing and scoring")
        row, picture = _frame(f, hosts, steps, cal, reg, K, size, paths, regions)
        per_frame.append(row)
        pictures.append(picture)
    clock["frames_s"] = time.perf_counter() - t
    scores = _video_scores(cfg, frames, per_frame, pictures, steps, size, clock, t0, sensor_seed)
    _write(video, scores, pictures)
    return scores


def _meter(cfg: CaptureConfig, path: str, preset: str, sensor_seed: int, progress: bool) -> dict:
    """Each metering's exposures (205 µs steps), settled before recording on the first frame with the car
    parked where it starts (a still: the host may change a static scene's exposure, not a moving one's)."""
    parked = dataclasses.replace(cfg, duration_s=1.0 / cfg.timing.fps,
                                 scene_params={**cfg.scene_params, "vehicle_speed_m_s": 0.0})
    _log("metering on the first frame, the car parked")
    ensure_capture(parked, path, progress, ground_truth=False)
    host = ArrayHost(path, preset, sensor_seed)
    holes = mount_holes(host)
    return {m: meter(host, m, holes) for m in VIDEO_METHODS}


def _at_exposures(cfg: CaptureConfig, steps: dict[int, int]) -> CaptureConfig:
    """The video capture rendered at each camera's metered exposure: a moving scene's light depends on how
    long each row exposes, so the exposures are the render's, locked for the recording."""
    exposures = tuple(steps[k] * EXPOSURE_STEP_S for k in range(len(steps)))
    return dataclasses.replace(cfg, timing=dataclasses.replace(cfg.timing, exposures_s=exposures))


def _video_truth_config(cfg: CaptureConfig, K: np.ndarray, size: tuple[int, int]) -> CaptureConfig:
    """The stills' wide truth camera (:func:`camarray.apps.mosaic.run.truth_config`), a global shutter at
    :data:`TRUTH_PHASE_S` after each trigger, exact triggers, pixels nothing moving reaches rendered once."""
    truth = truth_config(cfg, K, size)
    timing = dataclasses.replace(truth.timing, shutter="global", phase_offsets_s=(TRUTH_PHASE_S,),
                                 board_skew_max_s=0.0, trigger_jitter_s=0.0)
    return dataclasses.replace(truth, timing=timing, render=dataclasses.replace(truth.render, static_reuse=True))


def _frame(f: int, hosts: dict, steps: dict, cal, reg, K: np.ndarray, size: tuple[int, int], paths: dict,
           regions: dict) -> tuple[dict, dict]:
    """Frame ``f`` of each metering's capture, composited and scored: its scores (with the exposure changes a
    following auto-exposure would ask for after it, :func:`pipeline.mosaic.stitch.follow_exposures`) and its
    pictures' inputs (every :data:`PICTURE_STEP`-th pixel: each mosaic aligned to the truth, its clipped
    share, the truth; each mosaic's luminance in its own units, for the brightness drift)."""
    mosaics, clipped, luma, asked = {}, {}, {}, {}
    s = slice(None, None, PICTURE_STEP)
    for m in VIDEO_METHODS:
        frames = hosts[m].capture_rgb(f)
        hosts[m].release(f)
        following = follow_exposures(m, steps[m], frames)
        asked[m] = sum(following[k] != steps[m][k] for k in steps[m])
        mosaic = composite_mosaic(*cal.irradiance(frames, steps[m]), cal, reg, K, size)
        mosaics[m] = (mosaic.irradiance, mosaic.weight, mosaic.coverage)
        clipped[m] = clipped_in_truth(paths[m], frames, reg, cal, K, size)[s, s]
        luma[m] = np.where(mosaic.weight > 1e-3, np.nan_to_num(mosaic.irradiance) @ LUMA, np.nan)[s, s]
    scores, truth, aligned = score_mosaics(paths["truth"], paths["metered"], reg.rotations, reg.intrinsics, K,
                                           mosaics, reg.adjusted, regions, frame=f)
    row = {"frame": f, "methods": {m: {**{k: v for k, v in scores["methods"][m].items() if k != "colour_matrix"},
                                       "exposure_changes_asked": int(asked[m])} for m in VIDEO_METHODS}}
    return row, {"aligned": {m: aligned[m][s, s] for m in VIDEO_METHODS}, "clipped": clipped,
                 "truth": truth[s, s], "luma": luma}


def _video_scores(cfg: CaptureConfig, frames: int, per_frame: list, pictures: list, steps: dict,
                  size: tuple[int, int], clock: dict, t0: float, sensor_seed: int) -> dict:
    """The video's scores: per frame with its time and brightness drift; the summary over the frames."""
    drift = {m: brightness_drift_stops([p["luma"][m] for p in pictures]) for m in VIDEO_METHODS}
    for f, row in enumerate(per_frame):
        row["time_s"] = f / cfg.timing.fps
        for m in VIDEO_METHODS:
            row["methods"][m]["brightness_drift_stops"] = drift[m][f]
    flips = {m: [r["methods"][m]["hdr_flip"] for r in per_frame] for m in VIDEO_METHODS}
    summary = {m: {"hdr_flip_mean": float(np.mean(flips[m])), "hdr_flip_spread": float(np.ptp(flips[m])),
                   "brightness_drift_max_stops": float(np.nanmax(np.abs(drift[m]))),
                   "exposure_changes_asked": int(sum(r["methods"][m]["exposure_changes_asked"] for r in per_frame)),
                   "four_region_hdr_flip_mean": float(np.mean([r["methods"][m]["regions"][FOUR_REGION]["hdr_flip"]
                                                               for r in per_frame]))}
               for m in VIDEO_METHODS}
    params = scene_config(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params)
    return {"frames": frames, "fps": cfg.timing.fps, "cameras": cfg.rig.camera_count, "mosaic_size": list(size),
            "vehicle_speed_m_s": params.vehicle_speed_m_s, "summary": summary, "per_frame": per_frame,
            "exposure_steps": {m: {str(k): s for k, s in steps[m].items()} for m in VIDEO_METHODS},
            "seconds": {**clock, "total_s": time.perf_counter() - t0}, "seed": cfg.seed, "sensor_seed": sensor_seed}


PLAYBACK_FPS = 4.0  #: video.mp4 plays the 30 fps frames this slowly: eight frames last two seconds


def _write(video: str, scores: dict, pictures: list) -> None:
    """video.mp4 (one tone map over every frame, so that brightness compares through time), per_frame.png,
    scores.md and scores.json."""
    images = [p["aligned"][m] for p in pictures for m in VIDEO_METHODS] + [p["truth"] for p in pictures]
    masks = [p["clipped"][m] for p in pictures for m in VIDEO_METHODS] + [None] * len(pictures)
    tiles = hdr_pictures(images, masks)
    n = len(VIDEO_METHODS)
    sheets = []
    for f, p in enumerate(pictures):
        t_ms = 1e3 * scores["per_frame"][f]["time_s"]
        row = scores["per_frame"][f]["methods"]
        labels = [f"{m}: HDR-FLIP {row[m]['hdr_flip']:.3f}" for m in VIDEO_METHODS]
        sheet = contact_sheet([*tiles[f * n:(f + 1) * n], tiles[len(pictures) * n + f],
                               error_tile(p["aligned"]["four-exposure"], p["truth"])],
                              [*labels, f"truth, frame {f}, {t_ms:.1f} ms", "four-exposure: |log2 error|"], cols=2)
        bar = colour_bar(sheet.shape[1], 0.0, ERROR_SCALE_STOPS, "|log2 error| against the truth, stops (white: "
                         f"{ERROR_SCALE_STOPS:g} or more)", error_grey, swatches=((UNMEASURED_RGB, "unmeasured"),))
        sheets.append(np.concatenate([sheet, bar], 0))
    write_mp4(os.path.join(video, "video.mp4"), sheets, PLAYBACK_FPS)
    _plot(video, scores)
    write_scores(video, _lines(scores), scores, {"render_dir": os.path.join(video, "metered"),
                                                 "files": ["video.mp4", "per_frame.png"],
                                                 "command": "camarray mosaic --video"})


def _plot(video: str, scores: dict) -> None:
    """per_frame.png: each metering's HDR-FLIP (whole, and inside the four-exposure tiling) and its brightness
    drift from frame 0, frame by frame."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    t = [1e3 * r["time_s"] for r in scores["per_frame"]]
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, layout="constrained")
    for m, colour in zip(VIDEO_METHODS, ("tab:blue", "tab:orange"), strict=True):
        rows = [r["methods"][m] for r in scores["per_frame"]]
        a.plot(t, [r["hdr_flip"] for r in rows], ".-", color=colour, label=f"{m}: whole mosaic")
        a.plot(t, [r["regions"][FOUR_REGION]["hdr_flip"] for r in rows], ".--", color=colour,
               label=f"{m}: {FOUR_REGION}")
        b.plot(t, [r["brightness_drift_stops"] for r in rows], ".-", color=colour,
               label=f"{m}: exposures locked; a following AE would change "
                     f"{sum(r['exposure_changes_asked'] for r in rows)}")
    a.set_ylabel("HDR-FLIP against the truth")
    a.set_title(f"HDR video mosaic, {scores['cameras']} cameras, {scores['frames']} frames at {scores['fps']:g} fps; "
                f"a car at {scores['vehicle_speed_m_s']:g} m/s", fontsize=9)
    b.set_ylabel("median brightness change\nfrom frame 0, stops")
    b.set_xlabel("frame time, ms")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, handlelength=4)  # long enough to show the dashes
    fig.savefig(os.path.join(video, "per_frame.png"), dpi=110)
    plt.close(fig)


def _lines(scores: dict) -> list[str]:
    rows = [[str(r["frame"]), f"{1e3 * r['time_s']:.1f}", m, f"{s['hdr_flip']:.4f}",
             f"{s['regions'][FOUR_REGION]['hdr_flip']:.4f}", f"{s['log2_error_rms_stops']:.3f}",
             f"{s['unmeasured_fraction']:.4f}", f"{s['brightness_drift_stops']:+.3f}", str(s["exposure_changes_asked"])]
            for r in scores["per_frame"] for m, s in r["methods"].items()]
    header = ["frame", "t (ms)", "metering", "HDR-FLIP", "HDR-FLIP inside the four-exposure tiling",
              "RMS log₂ error (stops)", "unmeasured", "brightness vs frame 0 (stops)", "exposures a following AE would change"]
    sm = scores["summary"]
    w, h = scores["mosaic_size"]
    c = scores["seconds"]
    return [f"HDR video mosaic: {scores['frames']} frames at {scores['fps']:g} fps of the vista with a car at "
            f"{scores['vehicle_speed_m_s']:g} m/s, {scores['cameras']} cameras, {w}×{h} px; registered once, on the "
            "wall (the mount is rigid: SIG05 §4.1); every camera triggered at once.", "",
            *markdown_table(header, rows), "",
            *[f"- {m}: HDR-FLIP {sm[m]['hdr_flip_mean']:.4f} mean over the frames (spread {sm[m]['hdr_flip_spread']:.4f}), "
              f"{sm[m]['four_region_hdr_flip_mean']:.4f} inside the four-exposure tiling; brightness within "
              f"{sm[m]['brightness_drift_max_stops']:.3f} stops of frame 0 (the median over the pixels measured "
              f"in both); a following auto-exposure would have changed {sm[m]['exposure_changes_asked']} camera "
              "exposures over the frames." for m in VIDEO_METHODS],
            "", "Metered: each camera's exposure metered before recording, on the first frame with the car parked, "
            "then locked: a moving scene's light depends on each row's exposure, so the capture is rendered at "
            "the metered exposures. Beside it, what a following auto-exposure (one metering step per frame, taken "
            "only when it brings the mean a third of a stop closer to the target) would have asked for after each "
            "frame. "
            "Four-exposure: the designed 1/3/7/15-step tiling. The truth: a global shutter at the instant "
            "the cameras' middle rows start their exposure; the cameras' rolling shutters put the car's rows up to "
            f"half a readout ({1e3 * TRUTH_PHASE_S:.1f} ms, {scores['vehicle_speed_m_s'] * TRUTH_PHASE_S:.2f} m of the "
            "car's travel) from it, which the scores count as error.",
            f"Time (s): calibration and registration {c['calibration_and_registration_s']:.0f} (their renders "
            f"included, reused when present), metering on the parked frame {c['metering_s']:.0f} (its render "
            f"included), the video's renders {c['render_s']:.0f}, frames {c['frames_s']:.0f}; "
            f"total {c['total_s']:.0f}.",
            "", f"video.mp4 (played at {PLAYBACK_FPS:g} fps): metered | four-exposure / truth | four-exposure's "
            "|log₂ error| (one Reinhard tone map "
            "over every frame, ¼ size; white where a camera saturated, black where too dark for every one, hatched "
            "where none saw); per_frame.png: HDR-FLIP and the brightness drift, frame by frame."]
