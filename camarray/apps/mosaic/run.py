"""``camarray mosaic --out DIR``: a high-resolution, high-dynamic-range mosaic of the vista, end to end (SIG05
§4.1, figs. 6–7).

1. Render the static ``vista`` through the splayed telephoto rig (default ``sig05-mosaic``): one frame per
   camera (``DIR/capture``); the light box (``DIR/lightbox``), the lens chart (``DIR/chart``) and the
   registration wall (``DIR/wall``: fractal paint at the vista's depth, :func:`scenes.targets.make_registration_wall`)
   through the same cameras. Every camera's lens blurs, veils and distorts its light (:mod:`simulator.optics`).
2. Calibration through the host: on the light box an exposure sweep → each camera's inverted response
   (:mod:`pipeline.mosaic.hdr`) and its flat field (:mod:`pipeline.calibration.flatfield`); on the chart its lens — sharpness,
   veiling glare, radial distortion (:mod:`pipeline.mosaic.lens`); on the wall the mount's registration, once
   (the cameras are rigidly mounted, SIG05 §4.1): every camera's rotation and focal length, each match's rays
   meeting the wall's plane from the mount's designed centres (:func:`pipeline.mosaic.stitch.register`).
3. For each metering (uniform, metered, four-exposure; :func:`pipeline.mosaic.stitch.meter`): set the exposure
   registers, capture, convert to relative irradiance and undistort; composite through the object plane with
   the wall's registration: the average, each camera's glare taken out, the multi-band blend
   (:mod:`pipeline.mosaic.stitch`); two ablations of the four-exposure mosaic (:data:`ABLATIONS`). For
   comparison only, the registration the vista's own features give (its sky-only views keep their design).
4. The truth: the vista through a virtual wide camera with the mosaic's field of view and pixels, an ideal
   lens (``DIR/truth``); scores (:mod:`evaluation.mosaic`): the ray registration error of every camera, the
   slanted-edge resolution and the lens calibration's accuracy included; ``DIR/mosaic.png`` (uniform | metered
   | four-exposure | truth, one tone map for all), ``DIR/errors.png``, ``DIR/<method>.exr``, ``DIR/scores.md``,
   ``DIR/scores.json``.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from camarray.apps.common import logger, markdown_table
from camarray.apps.pictures import (
    CLIPPED_RGB,
    UNMEASURED_RGB,
    colour_bar,
    contact_sheet,
    hatched,
    hdr_pictures,
    legend,
    text_panel,
    write_png,
    write_scores,
)
from camarray.cameras.host import ArrayHost
from common.jsonio import write_json
from evaluation.mosaic import (
    LUMA,
    in_truth_pixels,
    score_insets,
    score_lens_calibration,
    score_mosaics,
    score_registration,
    score_resolution,
)
from pipeline.calibration.calibrate import exposure_sweep
from pipeline.calibration.flatfield import measure_flat_fields
from pipeline.mosaic.hdr import inverse_response
from pipeline.mosaic.lens import ChartLayout, measure_lenses
from pipeline.mosaic.opencv_peer import ADJUSTERS, register_detail, stitch_default, to_eight_bit
from pipeline.mosaic.stitch import (
    FOUR_EXPOSURE_STEPS,
    METHODS,
    Registration,
    blend,
    camera_irradiance,
    camera_matrix,
    check_overlap,
    clipped_share,
    composite,
    exposures_seen,
    meter,
    mosaic_camera,
    register,
    remove_veils,
    tiling_gaps,
)
from scenes import scene_config
from sensors.presets import DEFAULT_SENSOR
from sensors.registers import EXPOSURE_STEP_S
from simulator.capture import ensure_capture
from simulator.config import CameraSpec, CaptureConfig, LensConfig, RigConfig
from simulator.exr import write_exr

__all__ = ["run_mosaic", "SWEEP_STEPS", "LIGHTBOX_DISTANCE_M"]

SWEEP_STEPS = (1, 2, 3, 4, 5, 6, 7, 8)  #: the light-box sweep's exposures, 205 µs steps: 40 DN to saturation
LIGHTBOX_DISTANCE_M = 3.0  #: the light box stands close, filling every splayed view (SIG05 §4.1: "close enough
#: to the array to fill the field of view of all cameras")
FLAT_STEPS = 3  #: the flat field's exposure, steps (≈ 130 DN); the registration wall's too (≈ 105 DN mean)
WALL_SCENE = "registration-wall"  #: what the rig is registered on, at the object plane's depth
TRUTH_SPP_FACTOR = 4  #: the truth's samples per pixel, × the capture's


_log = logger("mosaic")


def _lightbox_config(cfg: CaptureConfig, scene: str = "flat") -> CaptureConfig:
    """The light box (``flat``) or the lens chart in front of it, close to the rig."""
    return dataclasses.replace(cfg, scene=scene, scene_params={"distance_m": LIGHTBOX_DISTANCE_M})


def design_size(host: ArrayHost) -> tuple[int, int]:
    """The mosaic's size, px, as the mount was designed (its cameras' designed rotations, the nominal lens)."""
    K = camera_matrix(host.nominal_focal_length_px, *host.resolution)
    design = Registration(dict(enumerate(host.nominal_rotations)), {k: K for k in range(host.n_cameras)}, 0, 0, [],
                          dict(enumerate(host.nominal_centres_m)), host.object_distance_m)
    return mosaic_camera(design, host.resolution)[1]


def plan_mosaic(out: str, base: CaptureConfig, preset: str = DEFAULT_SENSOR, sensor_seed: int = 0,
                progress: bool = True) -> dict:
    """``camarray mosaic --plan``: the designed mosaic's size and field of view, rendering only the light box."""
    cfg = dataclasses.replace(base, duration_s=1.0 / base.timing.fps)
    path = os.path.join(out, "lightbox")
    ensure_capture(_lightbox_config(cfg), path, progress, ground_truth=False)
    box = ArrayHost(path, preset, sensor_seed)
    check_overlap(dict(enumerate(box.nominal_rotations)), box.nominal_focal_length_px, box.resolution)
    size = design_size(box)
    f = box.nominal_focal_length_px
    fov = [float(2 * np.degrees(np.arctan(n / 2 / f))) for n in size]
    plan = {"rig": cfg.rig.preset, "cameras": box.n_cameras, "design_size": list(size), "field_of_view_deg": fov}
    write_json(os.path.join(out, "plan.json"), plan)
    return plan


#: the pipeline's variants scored beside the three meterings (all: glare removed, multi-band blended)
ERROR_SCALE_STOPS = 2.0  #: errors.png's grey scale: black 0 stops … white this many or more
ABLATIONS = {"four-exposure, single-band": {"multiband": False}, "four-exposure, glare kept": {"deglare": False}}


def run_mosaic(out: str, base: CaptureConfig, preset: str = DEFAULT_SENSOR, sensor_seed: int = 0,
               progress: bool = True, compare: bool = True) -> dict:
    """The whole chain (module docstring); ``compare``: also the registrations the vista's own features give,
    camarray's and OpenCV's, and OpenCV's stitcher (``peers`` in the scores, ``DIR/peers.png``)."""
    t0 = time.perf_counter()
    cfg = dataclasses.replace(base, duration_s=1.0 / base.timing.fps)
    paths = {name: os.path.join(out, name) for name in ("capture", "lightbox", "chart", "wall", "truth")}
    render_targets(cfg, paths, preset, sensor_seed, progress)
    _log(f"rendering the {cfg.scene} through {cfg.rig.camera_count} cameras")
    ensure_capture(cfg, paths["capture"], progress, ground_truth=False)
    clock = {"render_s": time.perf_counter() - t0}
    t = time.perf_counter()
    cal = calibrate_mount(paths, preset, sensor_seed)
    clock["calibration_s"], t = time.perf_counter() - t, time.perf_counter()
    reg = register_mount(paths, cal, preset, sensor_seed)
    clock["registration_s"], t = time.perf_counter() - t, time.perf_counter()
    # the capture, metered three ways
    host = ArrayHost(paths["capture"], preset, sensor_seed)
    holes = mount_holes(host)
    frames, steps = {}, {}
    for method in METHODS:
        steps[method] = meter(host, method, holes)
        frames[method] = host.capture_rgb()
        _log(f"{method}: exposures {min(steps[method].values())}–{max(steps[method].values())} steps")
    clock["metering_s"], t = time.perf_counter() - t, time.perf_counter()
    irradiance = {m: cal.irradiance(frames[m], steps[m]) for m in METHODS}
    K, size = mosaic_camera(reg, host.resolution)
    _log(f"compositing {size[0]}x{size[1]}: glare removed, multi-band blended")
    variants = {m: (m, {}) for m in METHODS} | {name: ("four-exposure", o) for name, o in ABLATIONS.items()}
    mosaics = {name: composite_mosaic(*irradiance[m], cal, reg, K, size, **o) for name, (m, o) in variants.items()}
    clock["compositing_s"], t = time.perf_counter() - t, time.perf_counter()
    _log(f"mosaic {size[0]}x{size[1]}; rendering the truth through a virtual wide camera")
    ensure_capture(truth_config(cfg, K, size), paths["truth"], progress, ground_truth=False)
    clock["truth_render_s"] = time.perf_counter() - t
    regions, seen = tiling_regions(paths["capture"], steps["four-exposure"], reg, K, size, host.resolution)
    scores, truth, aligned = score_mosaics(paths["truth"], paths["capture"], reg.rotations, reg.intrinsics, K,
                                           {m: (v.irradiance, v.weight, v.coverage) for m, v in mosaics.items()},
                                           reg.adjusted, regions)
    scores["resolution"] = score_resolution(paths["truth"], paths["capture"], truth, aligned,
                                            irradiance["metered"][0])
    scores["lens_calibration"] = score_lens_calibration(paths["capture"], cal.lenses)
    scores["insets"] = score_insets(paths["truth"], paths["capture"], truth, {m: aligned[m] for m in METHODS})
    clipped = {m: clipped_in_truth(paths["capture"], frames[m], reg, cal, K, size) for m in METHODS}
    if compare:
        scores["peers"], peer, default = _compare_peers(host, paths, frames["metered"], irradiance["metered"], cal, K,
                                                        size, clock)
        _write_peers(out, truth, (aligned["metered"], clipped["metered"]), peer, default)
    scores.update({"mosaic_size": list(size), "design_size": list(design_size(host)),
                   "four_exposure_tiling_gaps": tiling_gaps(seen, FOUR_EXPOSURES),
                   "registered_cameras": len(reg.adjusted), "matched_pairs": reg.pairs, "nominal_focal_px": cal.focal,
                   "matches": reg.matches, "exposure_steps": {m: {str(k): s for k, s in st.items()}
                                                              for m, st in steps.items()},
                   "lenses": {str(k): m.to_json() for k, m in cal.lenses.items()},
                   "seconds": {**clock, "total_s": time.perf_counter() - t0},
                   "seed": cfg.seed, "sensor_seed": sensor_seed})
    _write_insets(out, scores["insets"], truth, aligned, clipped)
    _write(out, scores, truth, aligned, clipped)
    return scores


def render_targets(cfg: CaptureConfig, paths: dict, preset: str, sensor_seed: int, progress: bool) -> None:
    """The light box, the lens chart and the registration wall, one frame per camera (each reused when its
    config matches); the mount's overlaps checked before the long renders."""
    _log(f"rendering the light box, the lens chart and the registration wall through {cfg.rig.camera_count} "
         "cameras")
    cfg = dataclasses.replace(cfg, duration_s=1.0 / cfg.timing.fps)
    ensure_capture(_lightbox_config(cfg), paths["lightbox"], progress, ground_truth=False)
    box = ArrayHost(paths["lightbox"], preset, sensor_seed)
    check_overlap(dict(enumerate(box.nominal_rotations)), box.nominal_focal_length_px, box.resolution)
    ensure_capture(_lightbox_config(cfg, "lens-chart"), paths["chart"], progress, ground_truth=False)
    ensure_capture(dataclasses.replace(cfg, scene=WALL_SCENE, scene_params={}), paths["wall"], progress,
                   ground_truth=False)


@dataclasses.dataclass(frozen=True)
class _Calibration:
    """What the light box and the chart measured of every camera, through the host."""

    registers: dict
    responses: dict
    flats: dict
    lenses: dict
    sharpness: dict  #: each lens's MTF50 relative to the median: the blend's priority
    focal: float  #: the lens's nominal focal length, px

    def irradiance(self, frames: dict, steps: dict) -> tuple[dict, dict]:
        """Frames at exposures of ``steps`` (205 µs) → relative irradiance and confidence, undistorted."""
        return camera_irradiance(frames, {k: s * EXPOSURE_STEP_S for k, s in steps.items()}, self.responses,
                                 self.flats, self.lenses, self.focal)


def calibrate_mount(paths: dict, preset: str, sensor_seed: int) -> _Calibration:
    """Radiometric and lens calibration on the light box and the chart, through the host."""
    box = ArrayHost(paths["lightbox"], preset, sensor_seed)
    registers = {k: box.registers(k) for k in range(box.n_cameras)}
    sweep = exposure_sweep(box, registers, SWEEP_STEPS)
    exposures = np.array(SWEEP_STEPS) * EXPOSURE_STEP_S
    responses = {k: inverse_response(exposures, sweep[k]) for k in range(box.n_cameras)}
    flats = measure_flat_fields(box, {k: r.with_(exposure=FLAT_STEPS) for k, r in registers.items()})
    lenses = measure_lenses(ArrayHost(paths["chart"], preset, sensor_seed), registers, responses, flats,
                            _chart_layout(), box.nominal_focal_length_px)
    mtf50 = np.median([m.mtf50 for m in lenses.values()])
    return _Calibration(registers, responses, flats, lenses, {k: m.mtf50 / mtf50 for k, m in lenses.items()},
                        box.nominal_focal_length_px)


def _compare_peers(host: ArrayHost, paths: dict, frames: dict, metered: tuple[dict, dict], cal: _Calibration,
                   K: np.ndarray, size: tuple[int, int], clock: dict) -> tuple[dict, tuple, object]:
    """For comparison only, on the metered frames: the registration the vista's own features give, camarray's
    and OpenCV's (the paper's peer, :mod:`pipeline.mosaic.opencv_peer`), OpenCV's expert one composited as
    camarray's, and OpenCV's stitcher as a user would first try it. Returns the scores, that mosaic aligned to
    the truth with its clipped share (from the metered ``frames``), and what the stitcher returned (:class:`pipeline.mosaic.opencv_peer.DefaultStitch`); adds the
    stages' seconds to ``clock``."""
    _log("registering the cameras on the vista's own features, for comparison: camarray's and OpenCV's")
    t = time.perf_counter()
    greys = {k: _log_grey(E) for k, E in metered[0].items()}
    registrations = {"camarray, the vista's features": _register(host, greys)}
    clock["vista_registration_s"], t = time.perf_counter() - t, time.perf_counter()
    opencv = register_detail(greys, dict(enumerate(host.nominal_rotations)), cal.focal, host.resolution)
    registrations |= {_peer_name(a): r for a, r in opencv.items()}
    clock["opencv_detail_s"], t = time.perf_counter() - t, time.perf_counter()
    default = stitch_default(to_eight_bit(metered[0], _peer_stops(metered[0])))
    clock["opencv_default_s"] = time.perf_counter() - t
    expert = opencv[EXPERT_ADJUSTER]
    peers, aligned = _score_peers(paths, K, registrations, default, composite_mosaic(*metered, cal, expert, K, size))
    clipped = clipped_in_truth(paths["capture"], frames, expert, cal, K, size)
    return peers, (aligned, clipped), default


def register_mount(paths: dict, cal: _Calibration, preset: str, sensor_seed: int) -> Registration:
    """The mount registered once, on the wall (it is rigid, SIG05 §4.1), for every capture after it."""
    _log("registering the cameras on the wall (SIFT, matching, bundle adjustment through its plane)")
    wall = ArrayHost(paths["wall"], preset, sensor_seed)
    for k, r in cal.registers.items():
        wall.set_registers(k, r.with_(exposure=FLAT_STEPS))
    wall_light = cal.irradiance(wall.capture_rgb(), {k: FLAT_STEPS for k in cal.registers})[0]
    return _register(wall, {k: _log_grey(E) for k, E in wall_light.items()})


def _register(host: ArrayHost, greys: dict[int, np.ndarray]) -> Registration:
    """The cameras of ``host`` registered on their log-irradiance greys (:func:`_log_grey`), through the plane
    at the host's object distance from the mount's designed centres."""
    return register(greys, dict(enumerate(host.nominal_rotations)), host.nominal_focal_length_px, host.resolution,
                    dict(enumerate(host.nominal_centres_m)), host.object_distance_m)


#: the expert's configuration whose mosaic is composited and scored (chosen before any score: it uses what the
#: expert knows, the lens's focal length; OpenCV's ray adjuster refines it and lets it drift)
EXPERT_ADJUSTER = ADJUSTERS[1]


def _peer_name(adjuster: str) -> str:
    return f"OpenCV detail (expert), {adjuster}, the vista's features"


PEER_STOPS_PERCENTILES = (0.1, 99.9)  #: the 8-bit frames given to cv2.Stitcher span these percentiles of log₂ irradiance


def _peer_stops(light: dict[int, np.ndarray]) -> tuple[float, float]:
    """One log₂-irradiance range for every camera's 8-bit frame (:func:`pipeline.mosaic.opencv_peer.to_eight_bit`):
    :data:`PEER_STOPS_PERCENTILES` of the luminance over all cameras."""
    y = np.log2(np.maximum(np.concatenate([(E @ LUMA).ravel() for E in light.values()]), 2.0**-30))
    lo, hi = np.percentile(y, PEER_STOPS_PERCENTILES)
    return float(lo), float(hi)


def _score_peers(paths: dict, K: np.ndarray, registrations: dict[str, Registration], default,
                 peer_mosaic) -> tuple[dict, np.ndarray]:
    """The comparison rows: each registration's ray error over every camera; OpenCV's expert registration's
    metered mosaic (composited as camarray's) scored as the mosaics are; what OpenCV's default stitcher kept.
    Also that mosaic aligned to the truth, for the picture."""
    out = {name: {**score_registration(paths["capture"], r.rotations, r.intrinsics, K[0, 0], r.adjusted),
                  "placed": len(r.adjusted)} for name, r in registrations.items()}
    expert = _peer_name(EXPERT_ADJUSTER)
    opencv = registrations[expert]
    peer, _, aligned = score_mosaics(paths["truth"], paths["capture"], opencv.rotations, opencv.intrinsics, K,
                                     {"metered": (peer_mosaic.irradiance, peer_mosaic.weight, peer_mosaic.coverage)})
    out[expert]["metered"] = peer["methods"]["metered"]
    row = {"status": default.status, "placed": len(default.kept), "failure": default.failure}
    if default.kept:
        row |= score_registration(paths["capture"], default.rotations, default.intrinsics, K[0, 0])
        row["focal_px_median"] = float(np.median([Ki[0, 0] for Ki in default.intrinsics.values()]))
        row["panorama_size"] = [int(default.panorama.shape[1]), int(default.panorama.shape[0])]
    out["OpenCV Stitcher (default)"] = row
    return out, aligned["metered"]


FOUR_EXPOSURES = len({s for row in FOUR_EXPOSURE_STEPS for s in row})  #: the tiling's distinct exposures (4)


def tiling_regions(capture_dir: str, four: dict[int, int], reg: Registration, K: np.ndarray,
                   size: tuple[int, int], resolution: tuple[int, int]) -> tuple[dict, np.ndarray]:
    """The four-exposure tiling's interior and its border as truth-pixel masks ({:data:`FOUR_REGION`,
    :data:`BORDER_REGION`}), and the distinct exposures seen at each mosaic pixel (``four``: each camera's
    steps), for the cameras of ``capture_dir``."""
    seen = exposures_seen(four, reg, K, size, resolution)
    tiling = in_truth_pixels(capture_dir, reg.rotations, reg.intrinsics, K, seen, size)
    return {FOUR_REGION: tiling == FOUR_EXPOSURES,
            BORDER_REGION: (tiling >= 1) & (tiling < FOUR_EXPOSURES)}, seen


def clipped_in_truth(capture_dir: str, frames: dict, reg: Registration, cal: _Calibration, K: np.ndarray,
                     size: tuple[int, int]) -> np.ndarray:
    """The share of the cameras seeing each pixel that recorded it saturated (:func:`clipped_share`), in the
    truth camera's pixels: the display rule's input."""
    return in_truth_pixels(capture_dir, reg.rotations, reg.intrinsics, K,
                           clipped_share(frames, reg, K, size, cal.lenses, cal.focal), size)


def composite_mosaic(E: dict, w: dict, cal: _Calibration, reg: Registration, K: np.ndarray, size: tuple[int, int],
            deglare: bool = True, multiband: bool = True):
    """One mosaic: the average as the scene estimate, each camera's veil taken out, then blended (each camera's
    priority its lens's sharpness)."""
    if deglare:
        E = remove_veils(E, w, cal.lenses, reg, composite(E, w, reg, K, size))
    return blend(E, w, reg, K, size, cal.sharpness) if multiband else composite(E, w, reg, K, size)


def _chart_layout() -> ChartLayout:
    """The lens chart's layout as the lab printed it (scene ``lens-chart``'s design: no camera's truth)."""
    chart = scene_config("lens-chart", LIGHTBOX_DISTANCE_M, distance_m=LIGHTBOX_DISTANCE_M)
    return ChartLayout(chart.square_m / chart.pitch_m, chart.tilt_deg)


def mount_holes(host: ArrayHost) -> dict[int, tuple[int, int]]:
    """Each camera's (row, column) on the mount, from its designed view direction (rows share a pitch)."""
    axes = {k: R[2] for k, R in enumerate(host.nominal_rotations)}
    pitch = np.round([np.arcsin(a[1]) for a in axes.values()], 6)
    yaw = np.round([np.arctan2(a[0], a[2]) for a in axes.values()], 3)
    rows, cols = np.unique(pitch), np.unique(np.round(yaw, 3))
    return {k: (int(np.searchsorted(rows, p)), int(np.argmin(np.abs(cols - y))))
            for k, p, y in zip(axes, pitch, yaw, strict=True)}


GREY_STOPS = 6.0  #: the features' grey scale: this many stops of log₂ irradiance around each camera's median


def _log_grey(E: np.ndarray) -> np.ndarray:
    """8-bit grey for feature detection: log₂ relative irradiance over :data:`GREY_STOPS` around the frame's
    median — the same contrast in every camera whatever its exposure (SIFT is indifferent to the offset), so
    that a view of featureless sky stays flat instead of having its noise stretched into keypoints."""
    y = np.log2(np.maximum(E @ LUMA, 2.0**-16))
    grey = (y - np.median(y)) / GREY_STOPS + 0.5
    return np.clip(grey * 255, 0, 255).astype(np.uint8)


def _resolution_lines(scores: dict) -> list[str]:
    """The slanted-edge table (the vista's chart) and the lens calibration's accuracy."""
    res, cal = scores["resolution"], scores["lens_calibration"]
    lines = ["", "Effective resolution, slanted-edge SFR of the vista's chart (horizontal; MTF10 limit):", "",
             ]
    rows = [("truth (virtual wide camera)", res["truth"]), *res["methods"].items()]
    if "single_camera" in res:
        rows.insert(1, (f"one camera ({res['single_camera']['camera']})", res["single_camera"]))
    lines += markdown_table(["image", "MTF50 (cycles/px)", "effective pixels across its width"],
                            [[name, f"{r['mtf50_cy_per_px']:.3f}", f"{r['effective_px']:.0f} of {r['width_px']}"]
                             if r and "mtf50_cy_per_px" in r else [name, "—", "no usable edge"] for name, r in rows])
    g, sc, b, k1 = (cal[k] for k in ("glare_fraction_rel_error", "glare_scale_rel_error", "blur_sigma_px", "radial_k1"))
    lines += ["", f"Lens chart, {cal['cameras']} cameras (measured against the rig's truth): glare share off by "
              f"{100 * g['median_abs']:.1f} % median ({100 * g['max_abs']:.1f} % max), its radius by "
              f"{100 * sc['median_abs']:.1f} % median; blur σ of the whole chain {b['measured_chain_median']:.2f} px "
              f"median (the lenses' own {b['true_lens_median']:.2f} px; correlation {b['correlation']:.2f}); radial "
              f"distortion k1 {k1['measured_median']:.2f} median (true {k1['true_median']:.2f}; off by "
              f"{k1['abs_error_median']:.2f} median); one "
              f"camera resolves {cal['effective_px_median']:.0f} of {cal['width_px']} pixels (median; SIG05 §4.1: about 400 "
              "of 640)."]
    return lines


def truth_config(cfg: CaptureConfig, K: np.ndarray, size: tuple[int, int]) -> CaptureConfig:
    """One ideal pinhole camera at the rig's centre, looking forward, with the mosaic's K and size."""
    pitch = cfg.rig.pixel_pitch_m * 640 / size[0]  # the rig's pixel pitch at this width (RigConfig's binning)
    lens = LensConfig("virtual wide camera", float(K[0, 0]) * pitch)
    rig = RigConfig(preset="file", specs=(CameraSpec((0.0, 0.0, 0.0)),), lens=lens, resolution=size,
                    object_distance_m=cfg.rig.object_distance_m, variation=False)
    return dataclasses.replace(cfg, rig=rig, render=dataclasses.replace(
        cfg.render, spp=TRUTH_SPP_FACTOR * cfg.render.spp, static_reuse=False))


PICTURE_STEP = 4  #: mosaic.png and errors.png show every 4th pixel of the truth camera's


def _hole_swatches() -> tuple:
    """The display rule's legend, short form (insets.png, peers.png): what each kind of unmeasured pixel is."""
    return (CLIPPED_RGB, "saturated"), ((0, 0, 0), "too dark"), (hatched((12, 12)), "seen by no camera")


def _write_peers(out: str, truth: np.ndarray, ours: tuple, opencv: tuple, default) -> None:
    """peers.png: camarray's metered mosaic (registered on the wall) | the same frames composited the same way
    on OpenCV's expert registration | OpenCV's default stitcher's own 8-bit panorama, fitted into the frame (or
    why it made none) | the truth. ``ours``, ``opencv``: (mosaic aligned to the truth, its clipped share)."""
    import cv2  # noqa: PLC0415

    s = slice(None, None, PICTURE_STEP)
    tiles = hdr_pictures([ours[0][s, s], opencv[0][s, s], truth[s, s]], [ours[1][s, s], opencv[1][s, s], None])
    h, w = tiles[0].shape[:2]
    if default.panorama is None:
        fitted = text_panel((h, w), f"OpenCV's default stitcher made no panorama: {default.failure}")
    else:
        pano = default.panorama
        scale = min(w / pano.shape[1], h / pano.shape[0])
        small = cv2.resize(pano, (max(1, round(pano.shape[1] * scale)), max(1, round(pano.shape[0] * scale))),
                           interpolation=cv2.INTER_AREA)
        fitted = np.full((h, w, 3), 32, np.uint8)
        fitted[:small.shape[0], :small.shape[1]] = small
    sheet = contact_sheet([tiles[0], tiles[1], fitted, tiles[2]],
                          ["camarray: registered on the wall", "OpenCV detail (expert): on the vista",
                           "OpenCV Stitcher (default)", "truth"], cols=2)
    key = legend(sheet.shape[1], "where nothing was measured:",
                 _hole_swatches())
    write_png(os.path.join(out, "peers.png"), np.concatenate([sheet, key], 0))


FOUR_REGION = "seen at four exposures"  #: the four-exposure tiling's interior: every pixel seen at 1, 3, 7 and 15 steps
BORDER_REGION = "border (fewer than four)"  #: its borders (SIG05 fig. 7a's "color variations along the borders")


def _region_lines(scores: dict) -> list[str]:
    """Every metering scored inside the four-exposure tiling's interior and on its border."""
    rows = []
    for region in (FOUR_REGION, BORDER_REGION):
        for m in METHODS:
            r = scores["methods"][m]["regions"][region]
            rows.append([region, m, f"{100 * r['pixels'] / np.prod(scores['truth_size']):.0f} %"]
                        + ([f"{r['log2_error_rms_stops']:.3f}", f"{r['hdr_flip']:.4f}", f"{r['unmeasured_fraction']:.4f}",
                            f"{r['dynamic_range_stops']:.1f}"] if "log2_error_rms_stops" in r else ["—"] * 4))
    gaps = scores.get("four_exposure_tiling_gaps")
    return ["", "The meterings inside the four-exposure tiling (every pixel seen at 1, 3, 7 and 15 steps) and on its "
            "border (fewer exposures: SIG05 fig. 7a's \"color variations along the borders\"; of the tiling's bounding "
            f"box {'—' if gaps is None else f'{100 * gaps:.1f} %'} sees fewer than four, its rim's corners and the "
            "gaps the mount's aiming errors open between cameras of one exposure that the design has abut):", "",
            *markdown_table(["region", "metering", "share of the mosaic", "RMS log₂ error (stops)", "HDR-FLIP",
                             "unmeasured", "dynamic range measured (stops)"], rows)]


INSET_MARGIN = 0.3  #: insets.png shows each region with this share of its size around it
INSET_MAX_ASPECT = 2.5  #: … and a crop no wider than this many times its height (the walkway is a thin strip)
INSET_MIN_HEIGHT = 1.0  #: (no crop taller than wide)
INSET_TILE_WIDTH_PX = 360  #: … each crop scaled to this width, so that every row of insets.png is as wide


def _write_insets(out: str, insets: dict, truth: np.ndarray, aligned: dict, clipped: dict) -> None:
    """insets.png (figs. 6–7's insets): for the walkway and the radar dish, a row of crops — uniform | metered |
    four-exposure | truth, one tone map per row, the display rule of mosaic.png — each labelled with its
    median |log₂ error| inside the region (outlined); none where neither is inside the mosaic."""
    import cv2  # noqa: PLC0415

    h, w = truth.shape[:2]
    rows = []
    for name, row in insets.items():
        if not row["pixels"]:  # outside this mosaic (a small rig's)
            continue
        x0, y0, x1, y1 = row["box_xyxy"]
        mx, my = INSET_MARGIN * (x1 - x0), INSET_MARGIN * (y1 - y0)
        span = max(x1 - x0 + 2 * mx, INSET_MIN_HEIGHT * (y1 - y0 + 2 * my))  # a thin strip gets room above and below
        my = max(my, (span / INSET_MAX_ASPECT - (y1 - y0)) / 2)
        crop = (slice(max(int(y0 - my), 0), min(int(y1 + my) + 1, h)), slice(max(int(x0 - mx), 0), min(int(x1 + mx) + 1, w)))
        tiles = hdr_pictures([aligned[m][crop] for m in METHODS] + [truth[crop]],
                             [clipped[m][crop] for m in METHODS] + [None])
        scale = INSET_TILE_WIDTH_PX / tiles[0].shape[1]
        size = (max(1, round(tiles[0].shape[1] * scale)), max(1, round(tiles[0].shape[0] * scale)))
        corner = np.array([crop[1].start, crop[0].start])
        for t in range(len(tiles)):
            tiles[t] = cv2.resize(tiles[t], size, interpolation=cv2.INTER_NEAREST)
            box = np.round((np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) - corner) * scale).astype(np.int32)
            cv2.polylines(tiles[t], [box], True, (255, 200, 0), 1)
        labels = [f"{m}: " + (f"{row[m]['median_abs_stops']:.2f} stops" if row[m]["median_abs_stops"] is not None
                              else "nothing measured") for m in METHODS] + [f"{name}: truth"]
        rows.append(contact_sheet(tiles, labels, cols=4))
    if not rows:
        return
    sheet = np.concatenate(rows, 0)
    key = legend(sheet.shape[1], "median |log2 error| inside the outline; where nothing was measured:",
                 _hole_swatches())
    write_png(os.path.join(out, "insets.png"), np.concatenate([sheet, key], 0))


def _inset_lines(scores: dict) -> list[str]:
    """The insets' table: median |log₂ error| inside the walkway's opening and round the radar dish."""
    rows = [[name, str(row["pixels"])] + [f"{row[m]['median_abs_stops']:.2f} ({100 * row[m]['measured_share']:.0f} %)"
                                          if row[m]["median_abs_stops"] is not None else "—" for m in METHODS]
            for name, row in scores["insets"].items() if row["pixels"]]
    if not rows:
        return ["", "Insets: neither the walkway nor the radar dish is inside this mosaic."]
    return ["", "Insets (insets.png, figs. 6–7): median |log₂ error| in stops inside each region (the share of its "
            "pixels the mosaic measured):", "",
            *markdown_table(["region", "truth pixels", *METHODS], rows)]


def _peer_lines(scores: dict) -> list[str]:
    """The registration table: camarray's on the wall and on the vista, OpenCV's expert and default pipelines."""
    lines = ["", "Registration against the paper's peer (OpenCV's stitching, Autostitch's descendant), on the same "
              "metered frames and the same greys; ray error over every camera, mosaic pixels; the metered mosaic "
              "composited the same way on each registration (peers.png; on the vista's own features the sky-only "
              "views keep their designed aim):", ""]
    ours, rows = scores["registration_error_px"], []
    for name, r in [("camarray, on the registration wall", {**ours, "placed": scores["registered_cameras"],
                                                             "metered": scores["methods"]["metered"]}),
                    *scores["peers"].items()]:
        m = r.get("metered")
        rows.append([name, f"{r['placed']} of {len(scores['exposure_steps']['metered'])}",
                     f"{r['all']['median']:.2f}" if "all" in r else "—", f"{r['all']['max']:.2f}" if "all" in r else "—",
                     f"{m['hdr_flip']:.4f}" if m else "—", f"{m['log2_error_rms_stops']:.3f}" if m else "—"])
    lines += markdown_table(["registration", "cameras placed", "ray error median (px)", "max (px)",
                             "metered HDR-FLIP", "metered RMS log₂ (stops)"], rows)
    d = scores["peers"]["OpenCV Stitcher (default)"]
    if d["failure"]:
        lines += ["", f"OpenCV's default stitcher (cv2.Stitcher PANORAMA, every default) returned no panorama: "
                  f"{d['failure']}"]
    if "focal_px_median" in d:
        lines += ["", f"OpenCV's default stitcher (cv2.Stitcher PANORAMA, every default) kept {d['placed']} cameras, "
                  f"estimated their focal length at {d['focal_px_median']:.0f} px (the lens's: "
                  f"{scores['nominal_focal_px']:.0f} px) and returned a {d['panorama_size'][0]}×{d['panorama_size'][1]} "
                  "panorama in its own spherical projection (peers.png): not the vista's geometry, so its mosaic is "
                  "not scored."]
    return lines


def error_grey(e: np.ndarray) -> np.ndarray:
    """|log₂ error| (stops) → 8-bit grey: black 0 … white :data:`ERROR_SCALE_STOPS` or more."""
    return (np.stack([np.clip(e / ERROR_SCALE_STOPS, 0, 1)] * 3, -1) * 255).astype(np.uint8)


def error_tile(aligned: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """A mosaic's |log₂ error| against the truth (luminance) as :func:`error_grey`, magenta where unmeasured."""
    y = np.maximum(np.nan_to_num(aligned) @ LUMA, 1e-12)
    rgb = error_grey(np.abs(np.log2(y / np.maximum(truth @ LUMA, 1e-12))))
    rgb[np.isnan(aligned[..., 0])] = UNMEASURED_RGB
    return rgb


def _write(out: str, scores: dict, truth: np.ndarray, aligned: dict, clipped: dict) -> None:
    s = slice(None, None, PICTURE_STEP)
    tiles = hdr_pictures([aligned[m][s, s] for m in METHODS] + [truth[s, s]],
                         [clipped[m][s, s] for m in METHODS] + [None])
    sheet = contact_sheet(tiles, [*METHODS, "truth"], cols=2)
    key = legend(sheet.shape[1], "where a mosaic measured nothing:",
                 ((CLIPPED_RGB, "saturated (a camera clipped it)"), ((0, 0, 0), "too dark for every camera"),
                  (hatched((12, 12)), "seen by no camera")))
    write_png(os.path.join(out, "mosaic.png"), np.concatenate([sheet, key], 0))
    errs = [error_tile(aligned[m], truth)[s, s] for m in METHODS]
    sheet = contact_sheet(errs, [f"{m}: |log2 error|" for m in METHODS], cols=3)
    bar = colour_bar(sheet.shape[1], 0.0, ERROR_SCALE_STOPS, f"|log2 error| against the truth, stops "
                     f"({ERROR_SCALE_STOPS:g} or more: white)", error_grey,
                     swatches=((UNMEASURED_RGB, "unmeasured"),))
    write_png(os.path.join(out, "errors.png"), np.concatenate([sheet, bar], 0))
    for m in METHODS:
        write_exr(os.path.join(out, f"{m}.exr"), np.nan_to_num(aligned[m]))
    lines = markdown_table(["metering", "RMS log₂ error (stops)", "median abs error", "HDR-FLIP", "unmeasured",
                            "dynamic range measured (stops)"],
                           [[m, f"{s['log2_error_rms_stops']:.3f}", f"{s['log2_error_median_abs_stops']:.3f}",
                             f"{s['hdr_flip']:.4f}", f"{s['unmeasured_fraction']:.4f}", f"{s['dynamic_range_stops']:.1f}"]
                            for m, s in scores["methods"].items()])
    w, h = scores["mosaic_size"]
    c = scores["seconds"]
    r = scores["registration_error_px"]["all"]
    lines += ["", f"Mosaic {w}×{h} px (designed: {scores['design_size'][0]}×{scores['design_size'][1]}). "
              f"Registration, once, on the registration wall (the mount is rigid: SIG05 §4.1): "
              f"{scores['registered_cameras']} of {len(scores['exposure_steps']['metered'])} cameras placed by "
              f"features ({scores['matched_pairs']} matched pairs, {scores['matches']} inlier matches), each pair's "
              f"rays meeting the wall's plane from the mount's designed centres. Ray error (the angle between each "
              f"camera's registered and true pixel rays after one best rotation, mosaic pixels; no parallax in it): "
              f"median {r['median']:.2f} px, max {r['max']:.2f} px over all {r['cameras']} cameras (SIG05 §4.1 "
              f"tolerates < 0.5 px). The truth spans {scores['truth_dynamic_range_stops']:.1f} stops; the mosaic's world "
              f"orientation was off the true one by {scores['alignment_deg']:.3f}° (aligned before scoring).",
              f"Time (s): renders {c['render_s']:.0f} (reused when present), light-box calibration "
              f"{c['calibration_s']:.0f}, registration on the wall {c['registration_s']:.0f}, metering "
              f"{c['metering_s']:.0f}, compositing {c['compositing_s']:.0f}, truth render {c['truth_render_s']:.0f}"
              + (f"; for comparison, registration on the vista {c['vista_registration_s']:.0f}, OpenCV detail "
                 f"{c['opencv_detail_s']:.0f}, OpenCV Stitcher {c['opencv_default_s']:.0f}" if "peers" in scores else "")
              + f"; total {c['total_s']:.0f}.",
              f"HDR-FLIP over one exposure range for all, FLIP's own for the truth: {scores['flip_exposures']}.",
              *_region_lines(scores), *_inset_lines(scores), *(_peer_lines(scores) if "peers" in scores else []),
              *_resolution_lines(scores),
              "", "mosaic.png: uniform | metered | four-exposure | truth (one Reinhard tone map, ¼ size; where a "
              "mosaic measured nothing: white where a camera seeing it saturated, black where it was too dark for "
              "every one, hatched where no camera saw it); errors.png: |log₂ error| per metering (white ≥ 2 stops, "
              "magenta unmeasured)."]
    write_scores(out, lines, scores, {"render_dir": os.path.join(out, "capture"),
                                      "files": ["mosaic.png", "errors.png"]
                                      + (["insets.png"] if any(r["pixels"] for r in scores["insets"].values()) else [])
                                      + (["peers.png"] if "peers" in scores else []),
                                      "command": "camarray mosaic"})

