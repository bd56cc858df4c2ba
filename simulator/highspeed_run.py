"""``camarray run SCENE``: the high-speed chain end to end, scored against ground truth (CVPR04 §3–4).

1. calibrate the rig (targets → homographies, registers, colour corrections) — reused when present;
2. capture the scene with evenly staggered triggers (``naive/``), cameras configured by the calibration;
3. retime: each camera's trigger phase register cancels its vertical alignment shift; capture again
   (``retimed/``);
4. reconstruct: naive interleave, retimed interleave, retimed + sliced (:mod:`pipeline.highspeed`);
5. evaluate against the ground truth of step 2 (:func:`evaluate_run`, also ``camarray evaluate RUN``):
   ``scores.json``, ``scores.md``, ``comparison.png`` and ``comparison.mp4`` (ground truth | naive |
   retimed | sliced), ``scores_per_frame.png``.

``run.json`` records what was captured (sensor preset and seed, stream, retiming phases, the capture
directories), so that ``camarray evaluate`` can redo step 4–5 from the files alone.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys

from simulator.capture import read_json, render_capture, write_json
from simulator.config import CaptureConfig, ConfigError, capture_config_from_dict
from simulator.sensor_capture import apply_sensors, read_streamed_frames
from simulator.timing import rendered_row_time_s

__all__ = ["run_highspeed", "evaluate_run", "METHODS"]

METHODS = ("naive", "retimed", "retimed_sliced")


def _log(msg: str) -> None:
    print(f"camarray run: {msg}", file=sys.stderr)


RUN_KIND = "camarray-run"


def _capture(cfg: CaptureConfig, out: str, cal, preset: str, seed: int, stream: str, phases=None,
             ground_truth: bool = True, progress: bool = True) -> str:
    """Render and pass through the sensors; return the sensor directory."""
    render_capture(cfg, out, progress=progress, ground_truth=ground_truth)
    regs = {str(k): {"gain": r["gain"], "offset": r["offset"], **({"phase_s": phases[k]} if phases else {})}
            for k, r in cal.registers.items()}
    return apply_sensors(out, preset, stream, seed=seed, registers=regs)["_dir"]


def run_highspeed(scene: str, out: str, base: CaptureConfig, preset: str = "ov8610", sensor_seed: int = 0,
                  stream: str = "mpeg2", progress: bool = True, overlap: int = 0) -> dict:
    """Run the chain for ``scene`` into ``out``; return the scores."""
    from pipeline.calibration_file import load_calibration  # noqa: PLC0415
    from pipeline.highspeed import retiming_phases  # noqa: PLC0415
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
    captures = {"naive": _capture(cfg, os.path.join(out, "naive"), cal, preset, sensor_seed, stream,
                                  progress=progress)}
    shifts = retiming_phases(cal.homographies, (w, h), rt)
    lead = max(0.0, -min(shifts.values()))  # phases ≥ 0: every camera is retimed relative to the latest
    phases = {k: round(shifts.get(k, 0.0) + lead, 9) for k in range(n)}
    _log("capturing again with retimed triggers")
    timing = dataclasses.replace(cfg.timing, phase_offsets_s=tuple(phases[k] for k in range(n)))
    captures["retimed"] = _capture(dataclasses.replace(cfg, timing=timing), os.path.join(out, "retimed"), cal,
                                   preset, sensor_seed, stream, phases, ground_truth=False, progress=progress)
    if overlap > 1:
        captures.update(_overlapped(out, cfg, cal, phases, overlap, sensor_seed, stream, progress))
    write_json(os.path.join(out, "run.json"), {
        "kind": RUN_KIND, "scene": scene, "sensor": preset, "sensor_seed": sensor_seed, "stream": stream,
        "overlap": overlap, "retiming_phases_s": {str(k): v for k, v in phases.items()},
        "captures": {name: os.path.relpath(d, out) for name, d in captures.items()}})
    return evaluate_run(out)


def _frames(out: str, run: dict, name: str) -> list:
    return read_streamed_frames(os.path.join(out, run["captures"][name]))


def evaluate_run(out: str) -> dict:
    """``camarray evaluate RUN``: rebuild every reconstruction from the run's streamed frames and
    calibration, score it against the ground truth; write ``scores.json``, ``scores.md`` and pictures."""
    from pipeline.calibration_file import load_calibration  # noqa: PLC0415
    from pipeline.highspeed import align, missing_frames  # noqa: PLC0415
    from simulator.highspeed_eval import score_methods, write_overlap_table  # noqa: PLC0415

    run = _load_run(out)
    cal = load_calibration(os.path.join(out, "calibration.json"))
    with open(os.path.join(out, "naive", "manifest.json")) as f:
        cfg = capture_config_from_dict(json.load(f)["config"])
    w, h = cfg.rig.resolution
    n = len(cal.registers)
    rt = rendered_row_time_s(cfg.timing, h)
    _log("reconstructing and scoring")
    frames = {name: _frames(out, run, name) for name in ("naive", "retimed")}
    args = (cal, cfg.timing.fps, n, rt, cfg.timing.exposure_s)
    volumes = {name: align(f, *args) for name, f in frames.items()}
    scores = score_methods(out, volumes, cal, (w, h), cfg)
    scores["retiming_phases_s"] = run["retiming_phases_s"]
    scores["missing_frames"] = {name: missing_frames(f, sorted(cal.homographies)) for name, f in frames.items()}
    scores["excluded_cameras"] = {str(k): v for k, v in cal.excluded.items()}
    for name, gaps in scores["missing_frames"].items():
        if gaps:
            _log(f"{name}: {len(gaps)} frames missing (camera, frame): {gaps[:8]}")
    if run["overlap"] > 1:
        scores["overlapped"] = _score_overlapped(out, run, cfg, cal)
        write_overlap_table(out, scores["overlapped"])
    scores["seed"] = cfg.seed
    scores["sensor_seed"] = run["sensor_seed"]
    write_json(os.path.join(out, "scores.json"), scores)
    return scores


def _load_run(out: str) -> dict:
    path = os.path.join(out, "run.json")
    run = read_json(path, ConfigError, f"{out} is not a camarray run (no readable run.json); make one with "
                    f"camarray run SCENE --out {out}")
    if run.get("kind") != RUN_KIND:
        raise ConfigError(f"{path} is not a camarray run file")
    if not os.path.exists(os.path.join(out, "calibration.json")):
        raise ConfigError(f"{out} has no calibration.json: the run cannot be aligned; run camarray run again")
    for name, d in run["captures"].items():
        if not os.path.exists(os.path.join(out, d, "manifest.json")):
            raise ConfigError(f"{out}: the {name} capture ({d}) is missing; run camarray run again")
    return run


LOW_LIGHT_PRESET = "ov8610-low-light"  #: the same cameras under 1/8 of the light
LOW_LIGHT_FACTOR = 1 / 8


def _low_light_exposures(hz: float, k: int) -> dict:
    """Exposures of 1 and ``k`` high-speed frame times, in 205 µs steps."""
    from simulator.config import EXPOSURE_STEP_S  # noqa: PLC0415

    return {f"k{frames}": max(1, round(frames / hz / EXPOSURE_STEP_S)) * EXPOSURE_STEP_S for frames in (1, k)}


def _overlapped(out, cfg, cal, phases, k, seed, stream, progress) -> dict:
    """CVPR04 §6: under low light, exposures of 1 and of ``k`` high-speed frame times, retimed."""
    n = len(cal.registers)
    captures = {}
    for name, exposure in _low_light_exposures(n * cfg.timing.fps, k).items():
        _log(f"low light, exposure {exposure * 1e6:.0f} µs ({exposure * n * cfg.timing.fps:.2f} frame times)")
        timing = dataclasses.replace(cfg.timing, exposure_s=exposure, phase_offsets_s=tuple(phases[c] for c in range(n)))
        captures[f"lowlight-{name}"] = _capture(dataclasses.replace(cfg, timing=timing),
                                                os.path.join(out, f"lowlight-{name}"), cal, LOW_LIGHT_PRESET, seed,
                                                stream, phases, ground_truth=False, progress=progress)
    return captures


def _score_overlapped(out: str, run: dict, cfg, cal) -> dict:
    """The low-light captures aligned and sliced; the long ones also deconvolved with their known boxes."""
    from pipeline.deconvolve import deconvolve_volume  # noqa: PLC0415
    from pipeline.highspeed import align  # noqa: PLC0415
    from simulator.highspeed_eval import score_overlap  # noqa: PLC0415

    w, h = cfg.rig.resolution
    n = len(cal.registers)
    hz = n * cfg.timing.fps
    rt = rendered_row_time_s(cfg.timing, h)
    exposures = _low_light_exposures(hz, run["overlap"])
    volumes = {name: align(_frames(out, run, f"lowlight-{name}"), cal, cfg.timing.fps, n, rt, exposure)
               for name, exposure in exposures.items()}
    long = f"k{run['overlap']}"
    volumes[f"{long}_deconvolved"] = deconvolve_volume(volumes[long], hz, exposures[long])
    exposures[f"{long}_deconvolved"] = exposures[long]
    return score_overlap(out, volumes, exposures, cal, (w, h), LOW_LIGHT_FACTOR)
