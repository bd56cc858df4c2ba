"""``camarray run SCENE``: the high-speed chain end to end, scored against ground truth (CVPR04 §3–4).

1. calibrate the rig (targets → homographies, registers, colour corrections) — reused when present;
2. capture the scene with evenly staggered triggers (``naive/``), cameras configured by the calibration;
3. retime: each camera's trigger phase register cancels its vertical alignment shift; capture again
   (``retimed/``);
4. reconstruct: naive interleave, retimed interleave, retimed + sliced (:mod:`pipeline.highspeed`);
5. evaluate against the ground truth of step 2 (:mod:`pipeline.evaluation`): ``scores.json``,
   ``scores.md``, ``comparison.png`` and ``comparison.mp4`` (ground truth | naive | retimed | sliced).
"""

from __future__ import annotations

import dataclasses
import os
import sys

from simulator.capture import render_capture, write_json
from simulator.config import CaptureConfig
from simulator.sensor_capture import apply_sensors, read_streamed_frames
from simulator.timing import rendered_row_time_s

__all__ = ["run_highspeed", "METHODS"]

METHODS = ("naive", "retimed", "retimed_sliced")


def _log(msg: str) -> None:
    print(f"camarray run: {msg}", file=sys.stderr)


def _capture(cfg: CaptureConfig, out: str, cal, preset: str, seed: int, stream: str, phases=None,
             ground_truth: bool = True, progress: bool = True) -> list:
    render_capture(cfg, out, progress=progress, ground_truth=ground_truth)
    regs = {str(k): {"gain": r["gain"], "offset": r["offset"], **({"phase_s": phases[k]} if phases else {})}
            for k, r in cal.registers.items()}
    m = apply_sensors(out, preset, stream, seed=seed, registers=regs)
    return read_streamed_frames(m["_dir"])


def run_highspeed(scene: str, out: str, base: CaptureConfig, preset: str = "ov8610", sensor_seed: int = 0,
                  stream: str = "mpeg2", progress: bool = True, overlap: int = 0) -> dict:
    """Run the chain for ``scene`` into ``out``; return the scores."""
    from pipeline.calibration_file import load_calibration  # noqa: PLC0415
    from pipeline.highspeed import align, missing_frames, retiming_phases  # noqa: PLC0415
    from simulator.calibration_run import calibrate  # noqa: PLC0415

    os.makedirs(out, exist_ok=True)
    if not os.path.exists(os.path.join(out, "calibration.json")):
        _log("calibrating the rig")
        calibrate(out, preset, sensor_seed, progress=progress, base=base)
    cal = load_calibration(os.path.join(out, "calibration.json"))
    cfg = dataclasses.replace(base, scene=scene)
    w, h = cfg.rig.resolution
    n = len(cal.registers)
    rt = rendered_row_time_s(cfg.timing, h)
    _log(f"capturing {scene} with evenly staggered triggers")
    naive_frames = _capture(cfg, os.path.join(out, "naive"), cal, preset, sensor_seed, stream, progress=progress)
    shifts = retiming_phases(cal.homographies, (w, h), rt)
    lead = max(0.0, -min(shifts.values()))  # phases ≥ 0: every camera is retimed relative to the latest
    phases = {k: round(shifts.get(k, 0.0) + lead, 9) for k in range(n)}
    _log("capturing again with retimed triggers")
    timing = dataclasses.replace(cfg.timing, phase_offsets_s=tuple(phases[k] for k in range(n)))
    retimed_frames = _capture(dataclasses.replace(cfg, timing=timing), os.path.join(out, "retimed"), cal, preset,
                              sensor_seed, stream, phases, ground_truth=False, progress=progress)
    _log("reconstructing and scoring")
    args = (cal, cfg.timing.fps, n, rt, cfg.timing.exposure_s)
    volumes = {"naive": align(naive_frames, *args), "retimed": align(retimed_frames, *args)}
    from simulator.highspeed_eval import score_methods  # noqa: PLC0415

    scores = score_methods(out, volumes, cal, (w, h), cfg)
    scores["retiming_phases_s"] = {str(k): v for k, v in phases.items()}
    scores["missing_frames"] = {name: missing_frames(f, sorted(cal.homographies))
                                for name, f in (("naive", naive_frames), ("retimed", retimed_frames))}
    scores["excluded_cameras"] = {str(k): v for k, v in cal.excluded.items()}
    for name, gaps in scores["missing_frames"].items():
        if gaps:
            _log(f"{name}: {len(gaps)} frames missing (camera, frame): {gaps[:8]}")
    if overlap > 1:
        scores["overlapped"] = _overlapped(out, cfg, cal, phases, cfg.duration_s, overlap, sensor_seed, stream,
                                           progress)
        from simulator.highspeed_eval import write_overlap_table  # noqa: PLC0415

        write_overlap_table(out, scores["overlapped"])
    write_json(os.path.join(out, "scores.json"), scores)
    return scores


LOW_LIGHT_PRESET = "ov8610-low-light"  #: the same cameras under 1/8 of the light
LOW_LIGHT_FACTOR = 1 / 8


def _overlapped(out, cfg, cal, phases, duration, k, seed, stream, progress) -> dict:
    """CVPR04 §6: under low light, exposures of 1 and of ``k`` high-speed frame times (in 205 µs steps),
    retimed; the long ones deconvolved with their known boxes."""
    from pipeline.deconvolve import deconvolve_volume  # noqa: PLC0415
    from pipeline.highspeed import align  # noqa: PLC0415
    from simulator.config import EXPOSURE_STEP_S  # noqa: PLC0415
    from simulator.highspeed_eval import score_overlap  # noqa: PLC0415

    w, h = cfg.rig.resolution
    n = len(cal.registers)
    hz = n * cfg.timing.fps
    rt = rendered_row_time_s(cfg.timing, h)
    volumes, exposures = {}, {}
    for name, frames_long in (("k1", 1), (f"k{k}", k)):
        steps = max(1, round(frames_long / hz / EXPOSURE_STEP_S))
        exposure = steps * EXPOSURE_STEP_S
        _log(f"low light, exposure {exposure * 1e6:.0f} µs ({exposure * hz:.2f} frame times)")
        timing = dataclasses.replace(cfg.timing, exposure_s=exposure, phase_offsets_s=tuple(phases[c] for c in range(n)))
        frames = _capture(dataclasses.replace(cfg, timing=timing, duration_s=duration),
                          os.path.join(out, f"lowlight-{name}"), cal, LOW_LIGHT_PRESET, seed, stream, phases,
                          ground_truth=False, progress=progress)
        volumes[name] = align(frames, cal, cfg.timing.fps, n, rt, exposure)
        exposures[name] = exposure
    long = f"k{k}"
    volumes[f"{long}_deconvolved"] = deconvolve_volume(volumes[long], hz, exposures[long])
    exposures[f"{long}_deconvolved"] = exposures[long]
    return score_overlap(out, volumes, exposures, cal, (w, h), LOW_LIGHT_FACTOR)
