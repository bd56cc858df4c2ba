"""``camarray calibrate DIR``: the array's calibration, closed loop, as on the hardware (CVPR04 §3.3, §3.4).

1. Targets: a checkerboard, a ColorChecker 24, a white card and a light box (the flat field) at the object
   plane, and the checkerboard nearer (plane + parallax), are rendered through the rig of DIR (or a new default
   rig) into ``DIR/targets/<name>/`` — unless they are there already. Each is sized and placed for the rig and
   its object distance (:mod:`camarray.apps.calibration.placement`: the targets scale with the distance, the
   near board stands where every camera sees it); the board's square size is read back from its capture.
   A rig binned below 320 px wide is calibrated at the sensor's native width (640×480 for 4:3): the same
   physical cameras unbinned, where the targets are big enough to find (:func:`calibration_resolution`);
   its homographies are then scaled to the run's pixels.
2. Calibration through the virtual host (:mod:`pipeline.calibration.calibrate`): checkerboard homographies and plane +
   parallax positions, gain/offset registers, LUTs and CCMs, white-card fits, flat fields
   (:mod:`pipeline.calibration.flatfield`).
3. Scoring (:mod:`evaluation.calibration`): each homography against the true one, positions against the rig.

A quick look at a block of the rig (``only_cameras`` of the capture or of ``base``: ``camarray interpolate
--block``) calibrates only that block: the targets are rendered through the intact rig for the block's cameras
only (each keeps its own drawn variation), and the other cameras are listed in ``calibration.json`` with the
status :data:`~pipeline.calibration.file.NOT_CALIBRATED` and nothing else; the block is recorded
(``only_cameras``), so that a run needing other cameras calibrates again (:func:`missing_cameras`). The
reference camera must be in the block.

Writes ``DIR/calibration.json`` (estimates only: what later captures reuse), ``DIR/calibration_eval.json``
(against the truth), ``DIR/calibration_colour.png`` (every camera's ColorChecker before and after colour
matching) and ``DIR/calibration_errors.png`` (per-camera errors).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys

import numpy as np

from camarray.apps.calibration.placement import reference_camera, target_scenes
from camarray.apps.calibration.report import write_report
from camarray.cameras.host import ArrayHost
from common.errors import ConfigError, SensorError
from common.jsonio import write_json
from common.progress import Stages
from evaluation.calibration import evaluate_calibration
from pipeline.calibration.calibrate import (
    CHECKERBOARD_SQUARE_M,
    colour_calibration,
    geometric_calibration,
)
from pipeline.calibration.file import CALIBRATION_KIND, NOT_CALIBRATED
from pipeline.calibration.flatfield import measure_flat_fields
from pipeline.geometric import scale_homography
from sensors.presets import DEFAULT_SENSOR
from simulator.capture import MANIFEST_KIND, render_capture
from simulator.config import CaptureConfig, RenderConfig, RigConfig, capture_config_from_dict
from simulator.constants import NATIVE_RESOLUTION

__all__ = ["calibrate", "check_calibration_dir", "ensure_targets", "target_captures", "calibration_resolution", "target_rig",
           "calibration_cameras", "check_calibration_cameras", "missing_cameras", "TARGETS", "MIN_CALIBRATION_WIDTH"]

TARGETS = ("checkerboard", "colorchecker", "white", "checkerboard-near", "flat")  #: placed by target_scenes
FITTING_STAGES = ("homographies", "colour registers", "flat fields", "scores and report")  #: the bar's stages
TARGET_SPP = 16  #: static targets: enough samples that render noise stays below sensor noise


#: narrowest run calibrated at its own resolution: at 320×240 both targets are found (tests/test_calibration.py,
#: the demo); at 192×144 the ColorChecker is not. Runs at 320 px and wider keep calibrating as they always did.
MIN_CALIBRATION_WIDTH = 320


def calibration_resolution(resolution) -> tuple[int, int]:
    """Where a rig rendered at ``resolution`` is calibrated: its own resolution from
    :data:`MIN_CALIBRATION_WIDTH` up, else the sensor's native width with the same binning on both axes
    (640×480 for 4:3) — when that is a whole number of rows; otherwise its own resolution."""
    w, h = (int(v) for v in resolution)
    native = NATIVE_RESOLUTION[0]
    if w >= MIN_CALIBRATION_WIDTH or (native * h) % w:
        return w, h
    return native, native * h // w


def target_rig(rig: RigConfig) -> RigConfig:
    """The rig the targets are rendered through: ``rig`` itself, or the same physical cameras at
    :func:`calibration_resolution`. The rig draws principal-point offsets in rendered pixels
    (``principal_point_sigma_px``), so that σ is scaled with the pixels: the same draws give every camera the
    same K up to the binning, ``K_run = diag(s, s, 1)·K`` (``tests/test_lowres.py``)."""
    res = calibration_resolution(rig.resolution)
    if res == tuple(rig.resolution):
        return rig
    scale = res[0] / rig.resolution[0]
    return dataclasses.replace(rig, resolution=res, principal_point_sigma_px=rig.principal_point_sigma_px * scale)


def calibration_cameras(base: CaptureConfig) -> tuple[int, ...]:
    """The cameras a calibration through the rig of ``base`` calibrates: its ``only_cameras`` (a block of the
    rig), sorted — or () for every camera, also when the block is all of them."""
    only = tuple(sorted(set(base.only_cameras)))
    return () if len(only) == base.rig.camera_count else only


def check_calibration_cameras(base: CaptureConfig) -> None:
    """Refuse, before anything is rendered, a block of cameras to calibrate that leaves out the reference
    camera: every camera is calibrated to it."""
    only = calibration_cameras(base)
    if only and (ref := reference_camera(base.rig)) not in only:
        raise ConfigError(f"--block: its {len(only)} cameras leave out the rig's reference camera {ref}, to which "
                          "every camera is calibrated; choose a block that contains it")


def missing_cameras(directory: str, base: CaptureConfig | None, calibration: dict) -> list[int]:
    """The cameras a calibration of the rig of ``directory`` (a capture) or of ``base`` must cover that
    ``calibration`` (a ``calibration.json``) did not calibrate: none when it is of the whole rig."""
    done = calibration.get("only_cameras")
    if done is None:
        return []
    cfg = _base_config(directory) or base or CaptureConfig()
    return sorted(set(calibration_cameras(cfg) or range(cfg.rig.camera_count)) - set(done))


def _target_lacks(path: str, need: set[int]) -> set[int] | None:
    """The cameras of ``need`` that the complete target capture in ``path`` did not render (a block's
    targets); None where there is no complete capture."""
    if not _complete(path):
        return None
    cfg = _base_config(path)
    return need - set(cfg.only_cameras) if cfg is not None and cfg.only_cameras else set()


def _base_config(directory: str) -> CaptureConfig | None:
    """The rig/timing/seed of the capture in ``directory``, if it is one."""
    try:
        with open(os.path.join(directory, "manifest.json")) as f:
            m = json.load(f)
    except (OSError, ValueError):
        return None
    if not isinstance(m, dict) or m.get("kind") != MANIFEST_KIND:
        return None
    return capture_config_from_dict(m["config"])


def check_calibration_dir(directory: str, new: bool) -> None:
    """Refuse, before any work, a ``camarray calibrate DIR`` that would calibrate nothing the user asked for:
    DIR must be a capture, or hold target captures already, or be a new (absent or empty) directory given
    with ``--new`` (the default rig); a typo'd path never starts minutes of rendering."""
    if os.path.exists(directory) and not os.path.isdir(directory):
        raise SensorError(f"{directory} is a file, not a directory; give a capture directory (camarray render --out)")
    if _base_config(directory) is not None or os.path.isdir(os.path.join(directory, "targets")):
        return
    if os.path.isdir(directory) and os.listdir(directory):
        raise SensorError(f"{directory} is neither a camarray capture nor empty; give a capture or a new directory")
    if not new:
        rig = CaptureConfig().rig
        state = "is empty" if os.path.isdir(directory) else "does not exist"
        raise SensorError(f"{directory} {state}: it is not a capture to calibrate; give the --out of a camarray "
                          f"render, or add --new to calibrate the default rig ({rig.preset}, "
                          f"{rig.resolution[0]}x{rig.resolution[1]}) into it")


def ensure_targets(directory: str, base: CaptureConfig | None, use_existing: bool,
                   progress: bool = True) -> dict[str, str]:
    """Paths of the target captures, rendering the missing ones — and those lacking a camera to calibrate —
    (one frame per camera, no GT)."""
    if os.path.exists(directory) and not os.path.isdir(directory):
        raise SensorError(f"{directory} is a file; give a capture directory or a new one")
    found = _base_config(directory)
    if found is None and os.path.isdir(directory) and os.listdir(directory) \
            and not os.path.isdir(os.path.join(directory, "targets")):
        raise SensorError(f"{directory} is neither a camarray capture nor empty; give a capture or a new directory")
    base = found or base or CaptureConfig()
    check_calibration_cameras(base)
    only = calibration_cameras(base)
    need = set(only or range(base.rig.camera_count))
    paths, configs = {}, None
    at, own = target_rig(base.rig).resolution, base.rig.resolution
    if tuple(at) != tuple(own):
        print(f"camarray calibrate: the targets are rendered and calibrated at {at[0]}x{at[1]} (the sensor's "
              f"native size: at {own[0]}x{own[1]} the ColorChecker is too small to find), and the result scaled "
              f"to {own[0]}x{own[1]}", file=sys.stderr)
    for name in TARGETS:
        path = os.path.join(directory, "targets", name)
        lacks = _target_lacks(path, need)
        if lacks is not None and not lacks:
            print(f"camarray calibrate: reusing the {name} target capture in {path}", file=sys.stderr)
        else:
            lacking = "" if lacks is None else f" (the one there lacks {len(lacks)} of the {len(need)} cameras to calibrate)"
            if use_existing:
                raise SensorError(f"no complete {name} target capture in {path}{lacking}; "
                                  "run camarray calibrate without --use-existing to render it")
            print(f"camarray calibrate: rendering the {name} target through the rig"
                  + (f" for {len(only)} of its cameras" if only else "") + lacking, file=sys.stderr)
            configs = configs or target_captures(base)
            render_capture(configs[name], path, progress=progress, ground_truth=False)
        paths[name] = path
    print("camarray calibrate: fitting homographies, plane + parallax, colour registers and flat fields",
          file=sys.stderr)
    return paths


def target_captures(base: CaptureConfig) -> dict[str, CaptureConfig]:
    """The capture of each of :data:`TARGETS` for the rig of ``base`` (one frame per camera, through
    :func:`target_rig`; only the cameras of :func:`calibration_cameras` when ``base`` is a block of the rig,
    the rig still whole), each sized and placed for the rig and its object distance
    (:func:`camarray.apps.calibration.placement.target_scenes`) before anything is rendered; its sizes are
    recorded in its capture's scene parameters: the targets the operator set up."""
    rig = target_rig(base.rig)
    configs = {}
    for name, (scene, params) in target_scenes(rig).items():
        configs[name] = CaptureConfig(scene=scene, scene_params=params, seed=base.seed, rig=rig, timing=base.timing,
                                      duration_s=1.0 / base.timing.fps, render=RenderConfig(spp=TARGET_SPP),
                                      only_cameras=calibration_cameras(base))
    return configs


def _square_m(path: str) -> float:
    """The squares of the board in the target capture ``path``, m: as the operator made it (its scene
    parameters), or the default board's where it records none (captures from before targets were scaled)."""
    cfg = _base_config(path)
    return float((cfg.scene_params if cfg else {}).get("square_m", CHECKERBOARD_SQUARE_M))


def _complete(path: str) -> bool:
    try:
        with open(os.path.join(path, "manifest.json")) as f:
            return bool(json.load(f).get("complete"))
    except (OSError, ValueError):
        return False


def calibrate(directory: str, preset: str = DEFAULT_SENSOR, sensor_seed: int = 0, use_existing: bool = False,
              progress: bool = True, base: CaptureConfig | None = None) -> dict:
    """Run the whole calibration for the rig of ``directory`` (or of ``base``); write calibration.json
    and pictures. Only the cameras of :func:`calibration_cameras` (a block, or all) are calibrated."""
    paths = ensure_targets(directory, base, use_existing, progress)
    cfg = _base_config(directory) or base or CaptureConfig()
    run_res, only = tuple(cfg.rig.resolution), calibration_cameras(cfg)

    def host(name: str) -> ArrayHost:  # the run's cameras (those calibrated), wherever the targets were rendered
        return ArrayHost(paths[name], preset, sensor_seed, cameras_at=run_res, cameras=only or None)

    with Stages("camarray calibrate", FITTING_STAGES, enabled=progress) as stages:
        stages.start("homographies")
        board = host("checkerboard")
        resolution, distance = board.resolution, board.object_distance_m
        geometry, parallax = geometric_calibration(board, host("checkerboard-near"), _square_m(paths["checkerboard"]))
        excluded = {k for k, g in geometry.items() if g["status"] != "ok"}
        homographies = {k: np.array(g["homography"]) for k, g in geometry.items() if g["status"] == "ok"}
        stages.start("colour registers")
        colour = colour_calibration(host("colorchecker"), host("white"), excluded, homographies)
        stages.start("flat fields")
        box = host("flat")  # the light box, with each camera's calibrated gains and offsets
        flats = measure_flat_fields(box, {k: box.registers(k).with_(gain=tuple(c["registers"]["gain"]),
                                                                     offset=tuple(c["registers"]["offset"]))
                                          for k, c in colour["cameras"].items()})
        scale = run_res[0] / resolution[0]  # 1 unless calibrated at the native resolution for a binned run
        cameras = {}
        for k in range(board.n_cameras):
            if k not in board.captured:  # outside the block: never captured, so nothing is known of it
                cameras[str(k)] = {"status": NOT_CALIBRATED}
                continue
            g, c = geometry[k], colour["cameras"][k]
            status = g["status"] if g["status"] != "ok" else c["status"]
            cameras[str(k)] = {**{key: v for key, v in g.items() if key != "status"},
                               **{key: v for key, v in c.items() if key != "status"},
                               "flat_field": flats[k].round(4).tolist(), "status": status}
            if "homography" in g and scale != 1:  # the run's pixels; what was measured is kept beside it
                cameras[str(k)]["homography_at_calibration"] = g["homography"]
                cameras[str(k)]["homography"] = scale_homography(np.array(g["homography"]), scale).tolist()
        if scale != 1:  # the plane's coordinates from the run's reference pixels
            parallax["plane_from_reference_px"] = (np.array(parallax["plane_from_reference_px"])
                                                   @ np.diag([1 / scale, 1 / scale, 1.0])).tolist()
        calibrated = {k: v for k, v in cameras.items() if v["status"] != NOT_CALIBRATED}
        ref_status = cameras[str(board.reference)]["status"]
        if ref_status != "ok":  # everything is matched to the reference: without it nothing is calibrated
            n_out = sum(v["status"] != "ok" for v in calibrated.values())
            raise SensorError(f"calibration failed: the reference camera {board.reference} is {ref_status} "
                              f"({n_out} of {len(calibrated)} cameras excluded); at {resolution[0]}x{resolution[1]} "
                              "the ColorChecker may be too small to find — use a higher --resolution (320x240 works)")
        result = {
            "kind": CALIBRATION_KIND, "sensor": preset, "sensor_seed": sensor_seed, "reference": board.reference,
            "resolution": list(run_res), "calibrated_at": list(resolution), "object_distance_m": distance,
            **({"only_cameras": list(only)} if only else {}),  # a block: the cameras calibrated (absent: every one)
            "targets": paths,
            "summary": {
                "cameras": board.n_cameras,
                "excluded": {k: v["status"] for k, v in calibrated.items() if v["status"] != "ok"},
                "reprojection_rms_px_median": float(np.median([g["reprojection_rms_px"] for g in geometry.values()
                                                               if g["status"] == "ok"])),
                "register_iterations_max": int(max(c["iterations"] for c in colour["cameras"].values())),
                "plane_parallax": parallax,
                "delta_e00": colour["delta_e00"],
            },
            "white_card": colour["white_card"],
            "cameras": cameras,
        }
        write_json(os.path.join(directory, "calibration.json"), result)
        stages.start("scores and report")
        scores = evaluate_calibration(result, paths["checkerboard"])
        write_json(os.path.join(directory, "calibration_eval.json"), scores)
        write_report(directory, result, scores, host("colorchecker"), colour["_cal"], colour["_config"])
    s, t = result["summary"], scores["summary"]
    de = s["delta_e00"]
    result["summary_line"] = (
        f"camarray: calibrated {f'{len(only)} of the ' if only else ''}{board.n_cameras} cameras "
        f"({len(s['excluded'])} excluded{'; the others outside the block' if only else ''}) → "
        f"{directory}/calibration.json; homography error vs truth {t['true_homography_error_rms_px_median']:.3f} px "
        f"median, {t['true_homography_error_rms_px_max']:.3f} max; ΔE00 mean/max before "
        f"{de['before']['mean']:.2f}/{de['before']['max']:.2f}, after step 1 {de['after_step1']['mean']:.2f}/"
        f"{de['after_step1']['max']:.2f}, after step 2 {de['after_step2']['mean']:.2f}/{de['after_step2']['max']:.2f}")
    return result
