"""The array's calibration procedure, closed loop through a host (CVPR04 §3.3, §3.4; SIG05 §4.1).

Every function here drives the cameras through a *host*: any object with ``n_cameras``, ``captured`` (the
indices of the cameras it drives: every camera of the rig, or a block of them), ``reference``, ``cfa``,
``resolution``, ``nominal_focal_length_px``, ``object_distance_m``, ``registers(k)``, ``set_registers(k, r)``,
``capture(frame=0, cameras=None)`` (raw Bayer; default: its ``captured``) and ``capture_rgb(…)`` (the boards'
demosaiced frames) — :class:`camarray.cameras.host.ArrayHost` on the virtual array, a real array's host otherwise.
Only the host's ``captured`` cameras are calibrated; per-camera arrays stay indexed by camera (0 … ``n_cameras`` − 1),
a camera not driven being one not measured (NaN). Nothing here reads a file.

1. :func:`geometric_calibration`: checkerboard corners → homography to the reference (:mod:`pipeline.geometric`)
   and, from a second board nearer than the plane, plane + parallax positions;
2. :func:`colour_calibration`: gain/offset registers until the greys fit the 20…220 line, then per-camera LUTs
   and CCMs (:mod:`pipeline.calibration.radiometric`, :mod:`pipeline.calibration.colorcorrect`), and the white-card fits
   (:func:`white_card_fits`, :mod:`pipeline.calibration.whitecard`).
"""

from __future__ import annotations

import numpy as np

from common.errors import SensorError
from pipeline.calibration.colorchecker import find_colorchecker, map_location, measure_patches_raw
from pipeline.calibration.colorcorrect import calibrate_colour, delta_e_table
from pipeline.calibration.radiometric import configure_sensors
from pipeline.calibration.whitecard import match_response, white_card_response
from pipeline.geometric import (
    board_grid,
    detect_corners,
    fit_homography,
    parallax_positions,
    relative_positions,
    reprojection_rms,
)
from pipeline.regions import centre_third
from sensors.cfa import cfa_channels, demosaic
from sensors.registers import EXPOSURE_STEP_S

__all__ = ["geometric_calibration", "locate_chart", "colour_calibration", "white_card_fits", "CHECKERBOARD_CORNERS",
           "CHECKERBOARD_SQUARE_M"]

CHECKERBOARD_CORNERS = (11, 8)  #: inner corners of the 12×9-square board (scenes.targets default)
#: its squares' side at the 3 m plane, m (scenes.targets default): the board of a capture that records no other
#: (the targets are made to the scale of the object distance: camarray.apps.calibration.placement)
CHECKERBOARD_SQUARE_M = 0.07


def _corners(host) -> dict:
    return {k: detect_corners(img, CHECKERBOARD_CORNERS) for k, img in host.capture_rgb().items()}


def geometric_calibration(host, near=None, square_m: float = CHECKERBOARD_SQUARE_M) -> tuple[dict, dict | None]:
    """Homographies to the reference from one checkerboard capture (reads only the cameras' frames), and each
    camera's position relative to the reference: by plane + parallax from a second capture ``near`` of the
    board nearer than the plane (:func:`pipeline.geometric.parallax_positions`, scaled by the mount's
    nominal spacing) — the fit's quality is returned beside — and, for comparison, from each homography's
    translation with the lens's nominal focal length (:func:`pipeline.geometric.relative_positions`).
    ``square_m``: the board's squares, m, as the operator made it — the unit of the reference plane's
    coordinates (``square_m`` in the returned plane + parallax)."""
    ref = host.reference
    w, h = host.resolution
    if ref not in host.captured:
        raise SensorError(f"the reference camera {ref} is not among the {len(host.captured)} cameras calibrated; "
                          "every camera is calibrated to it: include it")
    corners = _corners(host)
    if corners[ref] is None:
        raise SensorError(f"the reference camera {ref} does not find the whole checkerboard at the object plane "
                          f"at {w}x{h}; use a higher --resolution, or a rig file whose reference (reference = N) "
                          "is a camera nearer the rig's centre")
    out = {}
    for k, c in corners.items():
        if c is None:
            out[k] = {"status": "excluded: checkerboard not found (occluded, out of view or too dark)"}
            continue
        H, inliers = fit_homography(c, corners[ref])
        out[k] = {"status": "ok", "homography": H.tolist(), "corners": int(len(c)),
                  "inliers": int(inliers.sum()), "reprojection_rms_px": reprojection_rms(H, c, corners[ref])}
    ok = {k: np.array(g["homography"]) for k, g in out.items() if g["status"] == "ok"}
    positions = relative_positions(ok, (w / 2, h / 2), host.nominal_focal_length_px, host.object_distance_m)
    for k, p in positions.items():
        out[k]["position_from_homography_m"] = p.tolist()
    if near is None:
        return out, None
    near_corners = _corners(near)
    if near_corners[ref] is None:
        raise SensorError(f"the reference camera {ref} does not find the whole near checkerboard (plane + "
                          f"parallax) at {w}x{h}; use a higher --resolution, or a rig file whose reference "
                          "(reference = N) is a camera nearer the rig's centre")
    to_plane, _ = fit_homography(corners[ref], board_grid(CHECKERBOARD_CORNERS))  # the plane's own coordinates
    parallax, quality = parallax_positions(ok, near_corners, ref, host.nominal_spacing_m, to_plane)
    for k, p in parallax.items():
        out[k]["position_m"] = p.tolist()
    return out, {**quality, "spacing_m": host.nominal_spacing_m,
                 "missing": sorted(k for k in ok if k not in parallax),
                 "plane_from_reference_px": to_plane.tolist(), "square_m": square_m}


def locate_chart(raws: dict, homographies: dict[int, np.ndarray], reference: int, cfa: str) -> dict:
    """Find the ColorChecker once — in the reference camera, else the first camera where it is found —
    and map it into every calibrated camera through the homographies (it lies on the object plane)."""
    order = [reference] + [k for k in sorted(homographies) if k != reference]
    for j in order:
        if j not in homographies:
            continue
        found = find_colorchecker(np.clip(demosaic(raws[j], cfa, "bilinear"), 0, 255).astype(np.uint8))
        if found is not None:
            to_ref = homographies[j]
            return {k: map_location(found, np.linalg.inv(H) @ to_ref, raws[k].shape) for k, H in homographies.items()}
    return {}


def colour_calibration(host, white, excluded: set[int],
                       homographies: dict[int, np.ndarray]) -> dict:
    """The paper's two steps on ColorChecker captures, then the SIG05 §4.1 white-card fits."""
    n, cams = host.n_cameras, host.captured
    factory = {k: host.registers(k) for k in cams}

    def capture(registers):
        for k, r in registers.items():
            host.set_registers(k, r)
        return host.capture(cameras=sorted(registers))

    first = host.capture()  # with the factory registers: "before"
    config = configure_sensors(capture, cams, factory, cfa=host.cfa,
                               locations=locate_chart(first, homographies, host.reference, host.cfa))
    locations = {k: c.location for k, c in config.cameras.items()}
    ok = np.array([k in config.cameras and config.cameras[k].status == "ok" and k not in excluded for k in range(n)])
    if not ok.any():
        raise SensorError(f"calibration failed: the ColorChecker was found in none of the {len(cams)} cameras; it may be "
                          "too small to find at this resolution — use a higher --resolution (320x240 works)")

    def patches(raws):
        return np.stack([measure_patches_raw(raws[k], locations[k], host.cfa) if locations.get(k) is not None
                         else np.full((24, 3), np.nan) for k in range(n)])  # not driven: not measured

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
    for k in cams:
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


def exposure_sweep(target, registers: dict, steps) -> np.ndarray:
    """(n_cam, n_steps, 3): each camera's mean raw DN per channel over its centre third, photographing a
    static target at each exposure of ``steps`` (205 µs units) with ``registers`` otherwise; one row per
    camera of ``registers`` (camera → Registers), in its order."""
    cams = list(registers)
    h, w = target.capture(cameras=cams[:1])[cams[0]].shape
    centre = centre_third((w, h))
    ch = cfa_channels(target.cfa, h, w)[centre]
    values = np.zeros((len(cams), len(steps), 3))
    for i, s in enumerate(steps):
        for k in cams:
            target.set_registers(k, registers[k].with_(exposure=s))
        raws = target.capture(cameras=cams)
        for row, k in enumerate(cams):
            crop = raws[k][centre].astype(float)
            values[row, i] = [crop[ch == c].mean() for c in range(3)]
    return values


def white_card_fits(white, registers: dict, steps=(1, 2, 3, 4, 6, 8)) -> dict:
    """SIG05 §4.1: several exposures of a white card → per camera of ``registers`` (in its order), per
    channel slope and offset."""
    values = exposure_sweep(white, registers, steps)
    exposure = np.array(steps) * EXPOSURE_STEP_S
    slopes, offsets = white_card_response(exposure, values)
    match = match_response(slopes, offsets, exposure)
    return {"exposures_s": exposure.tolist(), "slopes_dn_per_s": slopes.tolist(), "offsets_dn": offsets.tolist(),
            "gain_factor": np.asarray(match.gain_factor).tolist(), "offset_correction_dn": np.asarray(match.offset_dn).tolist()}
