"""``camarray calibrate DIR``: the array's calibration, closed loop, as on the hardware (CVPR04 §3.3, §5).

1. Targets: a checkerboard, a ColorChecker 24 and a white card at the object plane are rendered through
   the rig of DIR (or a new default rig) into ``DIR/targets/<name>/`` — unless they are there already.
2. Geometry: every camera photographs the checkerboard through its sensor; corners → homography to the
   reference camera (:mod:`pipeline.geometric`).
3. Colour: the host adjusts gain/offset registers on ColorChecker captures until the greys fit the
   20…220 line, then fits per-camera LUTs and CCMs (:mod:`pipeline.radiometric`); the white card gives the
   SIG05 §4.1 response fits.
4. Evaluation (this module is the one place that also reads ``rig.json``): each homography against the
   true one on the object plane, positions from the homographies against the rig.

Writes ``DIR/calibration.json``, ``DIR/calibration_colour.png`` (every camera's ColorChecker before and
after colour matching) and ``DIR/calibration_errors.png`` (per-camera errors).
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np

from sensors.presets import SensorError
from simulator.capture import MANIFEST_KIND, render_capture, write_json
from simulator.config import CaptureConfig, RenderConfig
from simulator.host import ArrayHost

__all__ = ["calibrate", "ensure_targets", "geometric_calibration", "colour_calibration", "evaluate_geometry",
           "TARGETS", "CHECKERBOARD_CORNERS"]

TARGETS = ("checkerboard", "colorchecker", "white")
CHECKERBOARD_CORNERS = (11, 8)  #: inner corners of the 12×9-square board (scenes.targets default)
TARGET_SPP = 16  #: static targets: enough samples that render noise stays below sensor noise


def _base_config(directory: str) -> CaptureConfig | None:
    """The rig/timing/seed of the capture in ``directory``, if it is one."""
    try:
        with open(os.path.join(directory, "manifest.json")) as f:
            m = json.load(f)
    except (OSError, ValueError):
        return None
    if m.get("kind") != MANIFEST_KIND:
        return None
    from simulator.config import RigConfig, TimingConfig  # noqa: PLC0415

    c = m["config"]
    rig = RigConfig(**{**c["rig"], "resolution": tuple(c["rig"]["resolution"])})
    timing = TimingConfig(**{**c["timing"], "phase_offsets_s": tuple(c["timing"]["phase_offsets_s"])})
    return CaptureConfig(seed=c["seed"], rig=rig, timing=timing)


def ensure_targets(directory: str, base: CaptureConfig | None, use_existing: bool,
                   progress: bool = True) -> dict[str, str]:
    """Paths of the three target captures, rendering the missing ones (one frame per camera, no GT)."""
    if os.path.exists(directory) and not os.path.isdir(directory):
        raise SensorError(f"{directory} is a file; give a capture directory or a new one")
    found = _base_config(directory)
    if found is None and os.path.isdir(directory) and os.listdir(directory) \
            and not os.path.isdir(os.path.join(directory, "targets")):
        raise SensorError(f"{directory} is neither a camarray capture nor empty; give a capture or a new directory")
    base = found or base or CaptureConfig()
    paths = {}
    for name in TARGETS:
        path = os.path.join(directory, "targets", name)
        if not _complete(path):
            if use_existing:
                raise SensorError(f"no complete {name} target capture in {path}; "
                                  "run camarray calibrate without --use-existing to render it")
            print(f"camarray calibrate: rendering the {name} target through the rig", file=sys.stderr)
            cfg = CaptureConfig(scene=name, seed=base.seed, rig=base.rig, timing=base.timing,
                                duration_s=1.0 / base.timing.fps, render=RenderConfig(spp=TARGET_SPP))
            render_capture(cfg, path, progress=progress, ground_truth=False)
        paths[name] = path
    return paths


def _complete(path: str) -> bool:
    try:
        with open(os.path.join(path, "manifest.json")) as f:
            return bool(json.load(f).get("complete"))
    except (OSError, ValueError):
        return False


def geometric_calibration(host: ArrayHost) -> dict:
    """Homographies to the reference from one checkerboard capture (reads only the cameras' frames)."""
    from pipeline.geometric import detect_corners, fit_homography, reprojection_rms  # noqa: PLC0415

    frames = host.capture_rgb()
    corners = {k: detect_corners(img, CHECKERBOARD_CORNERS) for k, img in frames.items()}
    ref = host.reference
    if corners[ref] is None:
        raise SensorError(f"the reference camera {ref} does not see the whole checkerboard; "
                          "move the target or choose another reference")
    out = {}
    for k, c in corners.items():
        if c is None:
            out[k] = {"status": "excluded: checkerboard not found (occluded, out of view or too dark)"}
            continue
        H, inliers = fit_homography(c, corners[ref])
        out[k] = {"status": "ok", "homography": H.tolist(), "corners": int(len(c)),
                  "inliers": int(inliers.sum()), "reprojection_rms_px": reprojection_rms(H, c, corners[ref])}
    return out


def evaluate_geometry(geometry: dict, directory: str, resolution: tuple[int, int], reference: int,
                      distance_m: float) -> dict:
    """Evaluation side: errors against the rig's true homographies and positions (reads rig.json)."""
    from pipeline.evaluation import central_grid, homography_error_px  # noqa: PLC0415
    from pipeline.geometric import relative_positions  # noqa: PLC0415
    from simulator.rig import Camera  # noqa: PLC0415

    with open(os.path.join(directory, "rig.json")) as f:
        rig = json.load(f)
    cams = [Camera(c["index"], tuple(c["hole"]), np.array(c["center_m"]), np.array(c["R"]), np.array(c["K"]))
            for c in rig["cameras"]]
    ref = cams[reference]
    grid = central_grid(resolution)
    ok = {k: np.array(g["homography"]) for k, g in geometry.items() if g["status"] == "ok"}
    nominal_f = np.mean([c.K[0, 0] for c in cams])  # the lens's nominal focal length in pixels
    positions = relative_positions(ok, (resolution[0] / 2, resolution[1] / 2), nominal_f, distance_m)
    out = {}
    for k, H in ok.items():
        true_H = ref.plane_matrix(distance_m) @ np.linalg.inv(cams[k].plane_matrix(distance_m))
        err = homography_error_px(H, true_H / true_H[2, 2], grid)
        true_pos = (cams[k].center_m - ref.center_m)[:2]
        out[k] = {"true_homography_error_rms_px": err["rms_px"], "true_homography_error_max_px": err["max_px"],
                  "position_from_homography_m": positions[k].tolist(), "true_position_m": true_pos.tolist(),
                  "position_error_m": float(np.linalg.norm(positions[k] - true_pos))}
    return out


def locate_chart(raws: dict, homographies: dict[int, np.ndarray], reference: int, cfa: str) -> dict:
    """Find the ColorChecker once — in the reference camera, else the first camera where it is found —
    and map it into every calibrated camera through the homographies (it lies on the object plane)."""
    from pipeline.colorchecker import find_colorchecker, map_location  # noqa: PLC0415
    from sensors.cfa import demosaic  # noqa: PLC0415

    order = [reference] + [k for k in sorted(homographies) if k != reference]
    for j in order:
        if j not in homographies:
            continue
        found = find_colorchecker(np.clip(demosaic(raws[j], cfa, "bilinear"), 0, 255).astype(np.uint8))
        if found is not None:
            to_ref = homographies[j]
            return {k: map_location(found, np.linalg.inv(H) @ to_ref, raws[k].shape) for k, H in homographies.items()}
    return {}


def colour_calibration(host: ArrayHost, white: ArrayHost, excluded: set[int],
                       homographies: dict[int, np.ndarray]) -> dict:
    """The paper's two steps on ColorChecker captures, then the SIG05 §4.1 white-card fits."""
    from pipeline.colorchecker import measure_patches_raw  # noqa: PLC0415
    from pipeline.colorcorrect import calibrate_colour, delta_e_table  # noqa: PLC0415
    from pipeline.radiometric import configure_sensors  # noqa: PLC0415

    n = host.n_cameras
    factory = {k: host.registers(k) for k in range(n)}

    def capture(registers):
        for k, r in registers.items():
            host.set_registers(k, r)
        return host.capture(cameras=sorted(registers))

    first = host.capture()  # with the factory registers: "before"
    config = configure_sensors(capture, n, factory, cfa=host.cfa,
                               locations=locate_chart(first, homographies, host.reference, host.cfa))
    locations = {k: c.location for k, c in config.cameras.items()}
    ok = np.array([config.cameras[k].status == "ok" and k not in excluded for k in range(n)])
    if not ok.any():
        raise SensorError(f"calibration failed: the ColorChecker was found in none of the {n} cameras; it may be "
                          "too small to find at this resolution — use a higher --resolution (320x240 works)")

    def patches(raws):
        return np.stack([measure_patches_raw(raws[k], locations[k], host.cfa) if locations[k] is not None
                         else np.full((24, 3), np.nan) for k in range(n)])

    before = patches(first)
    for k, r in config.registers.items():
        host.set_registers(k, r)
    step1 = patches(host.capture())
    cal = calibrate_colour(step1, mask=ok)
    fresh = patches(host.capture())  # step 2 is judged on a new capture, not the one it was fitted on
    step2 = np.stack([cal.apply(k, fresh[k]) if ok[k] else fresh[k] for k in range(n)])
    mask = cal.included
    tables = {"before": delta_e_table(before, mask), "after_step1": delta_e_table(step1, mask),
              "after_step2": delta_e_table(step2, mask)}
    cameras = {}
    for k in range(n):
        c = config.cameras[k]
        status = c.status if k not in excluded else "excluded: no checkerboard"
        if k in cal.flagged:
            status = f"excluded: {cal.flagged[k]}"
        cameras[k] = {"status": status, "registers": c.registers.to_json(), "iterations": c.iterations,
                      "converged": bool(c.converged), "grey_fit_residual_dn": c.residual_dn,
                      "lut": np.asarray(cal.luts[k]).round(3).tolist(), "ccm": np.asarray(cal.ccms[k]).tolist(),
                      **{f"delta_e00_{name}_mean": float(t["per_camera_mean"][k]) for name, t in tables.items()},
                      **{f"delta_e00_{name}_max": float(t["per_camera_max"][k]) for name, t in tables.items()}}
    return {"cameras": cameras, "delta_e00": {name: {"mean": float(t["mean"]), "max": float(t["max"])}
                                              for name, t in tables.items()},
            "white_card": white_card_fits(white, config.registers), "_cal": cal, "_config": config}


def white_card_fits(white: ArrayHost, registers: dict, steps=(1, 2, 3, 4, 6, 8)) -> dict:
    """SIG05 §4.1: several exposures of a white card → per camera, per channel slope and offset."""
    from pipeline.whitecard import match_response, white_card_response  # noqa: PLC0415
    from sensors.camera import cfa_channels  # noqa: PLC0415 — the CFA layout is the sensor's public spec

    n = white.n_cameras
    h, w = white.capture(cameras=[0])[0].shape
    centre = (slice(h // 3, 2 * h // 3), slice(w // 3, 2 * w // 3))
    ch = cfa_channels(white.cfa, h, w)[centre]
    values = np.zeros((n, len(steps), 3))
    for i, s in enumerate(steps):
        for k in range(n):
            white.set_registers(k, registers[k].with_(exposure=s))
        raws = white.capture()
        for k in range(n):
            crop = raws[k][centre].astype(float)
            values[k, i] = [crop[ch == c].mean() for c in range(3)]
    exposure = np.array(steps) * 205e-6
    slopes, offsets = white_card_response(exposure, values)
    match = match_response(slopes, offsets, exposure)
    return {"exposures_s": exposure.tolist(), "slopes_dn_per_s": slopes.tolist(), "offsets_dn": offsets.tolist(),
            "gain_factor": np.asarray(match.gain_factor).tolist(), "offset_correction_dn": np.asarray(match.offset_dn).tolist()}


def calibrate(directory: str, preset: str = "ov8610", sensor_seed: int = 0, use_existing: bool = False,
              progress: bool = True, base: CaptureConfig | None = None) -> dict:
    """Run the whole calibration for the rig of ``directory`` (or of ``base``); write calibration.json
    and pictures."""
    paths = ensure_targets(directory, base, use_existing, progress)
    board = ArrayHost(paths["checkerboard"], preset, sensor_seed)
    with open(os.path.join(paths["checkerboard"], "manifest.json")) as f:
        rig_cfg = json.load(f)["config"]["rig"]
    resolution, distance = tuple(rig_cfg["resolution"]), rig_cfg["object_distance_m"]
    geometry = geometric_calibration(board)
    truth = evaluate_geometry(geometry, paths["checkerboard"], resolution, board.reference, distance)
    excluded = {k for k, g in geometry.items() if g["status"] != "ok"}
    homographies = {k: np.array(g["homography"]) for k, g in geometry.items() if g["status"] == "ok"}
    colour = colour_calibration(ArrayHost(paths["colorchecker"], preset, sensor_seed),
                                ArrayHost(paths["white"], preset, sensor_seed), excluded, homographies)
    cameras = {}
    for k in range(board.n_cameras):
        g, c = geometry[k], colour["cameras"][k]
        status = g["status"] if g["status"] != "ok" else c["status"]
        cameras[str(k)] = {**{key: v for key, v in g.items() if key != "status"}, **truth.get(k, {}),
                           **{key: v for key, v in c.items() if key != "status"}, "status": status}
    ref_status = cameras[str(board.reference)]["status"]
    if ref_status != "ok":  # everything is matched to the reference: without it nothing is calibrated
        n_out = sum(v["status"] != "ok" for v in cameras.values())
        raise SensorError(f"calibration failed: the reference camera {board.reference} is {ref_status} "
                          f"({n_out} of {board.n_cameras} cameras excluded); at {resolution[0]}x{resolution[1]} "
                          "the ColorChecker may be too small to find — use a higher --resolution (320x240 works)")
    errors = [v["true_homography_error_rms_px"] for v in truth.values()]
    result = {
        "kind": "camarray-calibration", "sensor": preset, "sensor_seed": sensor_seed, "reference": board.reference,
        "resolution": list(resolution), "object_distance_m": distance, "targets": paths,
        "summary": {
            "cameras": board.n_cameras,
            "excluded": {k: v["status"] for k, v in cameras.items() if v["status"] != "ok"},
            "true_homography_error_rms_px_median": float(np.median(errors)),
            "true_homography_error_rms_px_max": float(np.max(errors)),
            "reprojection_rms_px_median": float(np.median([g["reprojection_rms_px"] for g in geometry.values()
                                                           if g["status"] == "ok"])),
            "register_iterations_max": int(max(c["iterations"] for c in colour["cameras"].values())),
            "delta_e00": colour["delta_e00"],
        },
        "white_card": colour["white_card"],
        "cameras": cameras,
    }
    write_json(os.path.join(directory, "calibration.json"), result)
    from simulator.calibration_report import write_report  # noqa: PLC0415

    write_report(directory, result, ArrayHost(paths["colorchecker"], preset, sensor_seed), colour["_cal"],
                 colour["_config"])
    s = result["summary"]
    de = s["delta_e00"]
    result["summary_line"] = (
        f"camarray: calibrated {board.n_cameras} cameras ({len(s['excluded'])} excluded) → "
        f"{directory}/calibration.json; homography error vs truth {s['true_homography_error_rms_px_median']:.3f} px "
        f"median, {s['true_homography_error_rms_px_max']:.3f} max; ΔE00 mean/max before "
        f"{de['before']['mean']:.2f}/{de['before']['max']:.2f}, after step 1 {de['after_step1']['mean']:.2f}/"
        f"{de['after_step1']['max']:.2f}, after step 2 {de['after_step2']['mean']:.2f}/{de['after_step2']['max']:.2f}")
    return result
