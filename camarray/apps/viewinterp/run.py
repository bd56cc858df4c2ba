"""``camarray interpolate SCENE --out DIR``: spatiotemporal view interpolation end to end (SIG05 §5, fig. 10).

1. Calibrate the rig, or only the ``--block`` of it (``DIR/calibration``: homographies, plane + parallax
   positions, colour).
2. Capture ``--duration`` (three frame periods) of the scene through the rig (or a ``--block`` of it) twice:
   with synchronous triggers (``DIR/synchronous``) and with the replicated 3×3 tile of nine staggers, 1/270 s
   apart (``DIR/tiled``: fig. 10's triggers, set through each camera's phase register); the tiled capture
   carries every camera frame's ground truth (depth, ids, motion vectors: ``ground_truth/cameras/``).
3. The host, from its own files only (:mod:`pipeline.viewinterp.interpolate`): every frame becomes a sample in normalised
   (x, y, t) — plane + parallax positions in camera spacings, times in eq. 1's Δt — and a virtual view at
   (x, y, t) is made by
   * ``flow``: the Delaunay tetrahedron's four sources, multibaseline spatiotemporal flow (parallax d and
     motion (u, v) separated, :mod:`pipeline.viewinterp.stflow`), warped and blended with their barycentric weights;
   * ``blend``: the same four sources blended without flow (fig. 10b);
   * ``one-camera dissolve`` (fig. 10a, "a cross-dissolve between two subsequent frames" of one 30 Hz camera):
     of the tiled capture, the camera nearest (x, y), its own two subsequent frames before and after t,
     weighted linearly in time (:meth:`ArrayViews.dissolve_pair`);
   * ``synchronous dissolve``: the same dissolve of the synchronous capture (every camera triggered at once).
   The two dissolves differ only in the camera's trigger phase, so over random views they should score alike.
4. Scores against the truth rendered at each virtual (x, y, t) (:mod:`evaluation.viewinterp`), over the pixels
   the truth and every method cover: IE, NIE, FLIP, the ghost IE around the subject and the flow's endpoint
   error against the true correspondences: ``DIR/scores.md``, ``scores.json``; ``DIR/comparison.png`` (truth
   and each method at several views, every panel masked to the same scored pixels, the rest
   :data:`camarray.apps.pictures.UNMEASURED_RGB`); the videos
   ``DIR/time_dilation.mp4`` (slow motion seen from a camera moving across the array) and
   ``DIR/bullet_time.mp4`` (time stopped, the camera sweeping); and the sampling plots (``DIR/sampling/``).
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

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
    legend,
    u8,
    write_mp4,
    write_png,
    write_scores,
)
from camarray.apps.viewinterp.sampling import run_sampling
from common.errors import ConfigError
from common.jsonio import read_json, write_json
from pipeline.viewinterp.interpolate import ArrayViews, SourceFrame
from pipeline.viewinterp.sampling import synchronous_phases, tiled_phases, time_step_s
from sensors.presets import DEFAULT_SENSOR
from simulator.capture import ensure_capture
from simulator.config import RIG_PRESET_TABLE, CaptureConfig
from simulator.layouts import grid_holes

__all__ = ["run_interpolation", "load_host_views", "check_interpolation", "centre_block", "RUN_KIND", "DEFAULT_BLOCK", "TRIGGERS", "SCENES",
           "MADE_BY"]

RUN_KIND = "camarray-interpolation"
SCENES = ("ball", "top")  #: the subjects with rigid motion (the truth's correspondences are exact)
TRIGGERS = ("synchronous", "tiled")
DEFAULT_BLOCK = None  #: rows × columns of cameras rendered around the reference; None: all of the rig (a block
#: renders and calibrates fewer cameras quickly: the rig is still all there, planned whole)
DEFAULT_VIEWS = 8  #: virtual views scored
PICTURED_VIEWS = 3  #: of them, in comparison.png
DEFAULT_VIDEO_FRAMES = 24
VIDEO_FPS = 12.0
Z_NEAR_M = 0.8  #: the subject stands this far in front of the reference plane (unless --set distance_m=…), m:
#: eq. 1's near limit (the wall behind it, 0.7 m behind the plane, is the far one)
SPEED_M_S = 2.0  #: eq. 1's top speed, m/s: the ball's flight (the top's rim spins at ≈ 3.8 m/s, its glide 0.5)
SEED = 0  #: the views scored
#: every scored method: (the capture it is made from, the host's method) — SIG05 fig. 10 (c), (b), (a), and the
#: same one-camera dissolve of the synchronous capture as a second baseline
MADE_BY = {"flow": ("tiled", "flow"), "blend": ("tiled", "blend"), "one-camera dissolve": ("tiled", "cross-dissolve"),
           "synchronous dissolve": ("synchronous", "cross-dissolve")}
#: the pictures' key: every panel shows the same pixels, and what UNMEASURED_RGB marks
SCORED_KEY = ("truth, x y t: the virtual camera x, y camera steps from the reference camera, t after the first "
              "trigger; every panel shows the same pixels: those the truth and every method cover, the scored ones",
              "the rest (not scored)")


_log = logger("interpolate")


def centre_block(rows_cols: tuple[int, int], block: tuple[int, int] | None) -> tuple[int, ...]:
    """Camera indices (row-major holes) of the ``block`` rows × columns nearest the grid's centre (None: all)."""
    rows, cols = rows_cols
    br, bc = block or rows_cols
    if not (1 <= br <= rows and 1 <= bc <= cols):
        raise ConfigError(f"--block {br}x{bc} does not fit the rig's {rows}x{cols} grid")
    r0, c0 = (rows - br) // 2, (cols - bc) // 2
    return tuple(i for i, (r, c) in enumerate(grid_holes(rows, cols)) if r0 <= r < r0 + br and c0 <= c < c0 + bc)


def _phases(name: str, rows_cols: tuple[int, int], fps: float) -> tuple[float, ...]:
    holes = np.array(grid_holes(*rows_cols))
    frac = synchronous_phases(len(holes)) if name == "synchronous" else tiled_phases(holes)
    return tuple(float(round(p / fps, 9)) for p in frac)


def _capture(cfg: CaptureConfig, out: str, cal, preset: str, sensor_seed: int, phases: tuple[float, ...],
             progress: bool) -> str:
    """Render (unless already there) and pass through the sensors with the phases in the registers."""
    ensure_capture(cfg, out, progress, ground_truth=False)
    return os.path.relpath(sense(out, cal, preset, sensor_seed, phases={k: phases[k] for k in cal.registers},
                                 progress=progress), out)


def load_host_views(run_dir: str, trigger: str) -> tuple[dict, ArrayViews]:
    """The host side of a run's ``trigger`` capture, from host files only (``run.json``, the calibration, the
    streamed frames): frames {(camera, frame): image, colour-corrected and unvignetted} and the samples."""
    run = read_json(os.path.join(run_dir, "run.json"), ConfigError,
                    f"{run_dir} is not a camarray interpolate run (no readable run.json)")
    if run.get("kind") != RUN_KIND or trigger not in run.get("captures", {}):
        raise ConfigError(f"{run_dir} is not a camarray interpolate run with a {trigger} capture")
    return _host_views(os.path.join(run_dir, trigger), run["captures"][trigger],
                       os.path.join(run_dir, "calibration", "calibration.json"), run["spacing_m"], run["time_step_s"])


def _host_views(capture_dir: str, capture: str, cal_path: str, spacing_m: float, dt_s: float):
    by_frame, cal, host = load_frames(capture_dir, None, capture, cal_path)
    images = {(k, f): im for f, views in by_frame.items() for k, im in views.items()}  # flat-fielded (the switch)
    frames = [SourceFrame(f.camera, f.frame, f.trigger_s, f.row_time_s, f.exposure_s)
              for f in host.frames if (f.camera, f.frame) in images]
    return images, ArrayViews(cal, frames, host.resolution, spacing_m, dt_s)


def _pick_views(tiled: ArrayViews, sync: ArrayViews, n: int, rng: np.random.Generator) -> list[tuple]:
    """``n`` random views (x, y, t s) that every method can make: inside the tiled samples' hull, a frame of
    the nearest camera on either side in each capture, half a spacing inside the block."""
    xy = tiled.captured_positions
    lo, hi = xy.min(0) + 0.5, xy.max(0) - 0.5
    t_lo, t_hi = tiled.samples[:, 2].min() * tiled.time_step_s, tiled.samples[:, 2].max() * tiled.time_step_s
    views = []
    for _ in range(200 * n):
        v = (*rng.uniform(lo, hi), float(rng.uniform(t_lo, t_hi)))
        try:
            tiled.sampler.sources((v[0], v[1], v[2] / tiled.time_step_s))
            tiled.dissolve_pair(*v)
            sync.dissolve_pair(*v)
        except ValueError:
            continue
        views.append(tuple(float(a) for a in v))
        if len(views) == n:
            return views
    raise ConfigError("no virtual view lies inside both captures' samples; render a longer --duration or a "
                      "larger --block")


class _Stopwatch:
    """Wall time per named step, s (``timings_s`` in the scores)."""

    def __init__(self) -> None:
        self.timings: dict[str, float] = {}
        self._clock = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self._clock
        self._clock = now

    def add(self, name: str, seconds: float) -> None:
        self.timings[name] = self.timings.get(name, 0.0) + seconds


def run_interpolation(scene: str, out: str, base: CaptureConfig, block: tuple[int, int] | None = DEFAULT_BLOCK,
                      n_views: int = DEFAULT_VIEWS, video_frames: int = DEFAULT_VIDEO_FRAMES,
                      preset: str = DEFAULT_SENSOR, sensor_seed: int = 0, progress: bool = True,
                      at: list[tuple[float, float, float]] | None = None) -> dict:
    """The whole run into ``out``; ``at``: the views to score (x, y in camera spacings from the reference
    camera, t in s) instead of ``n_views`` random ones. Returns the scores."""
    base, rows_cols, cameras = check_interpolation(scene, base, block)
    spacing = RIG_PRESET_TABLE[base.rig.preset].spacing_m
    fps, plane = base.timing.fps, base.rig.object_distance_m
    dt = time_step_s(spacing, Z_NEAR_M, plane, SPEED_M_S)
    watch = _Stopwatch()
    os.makedirs(out, exist_ok=True)
    cal_dir = os.path.join(out, "calibration")
    n = len(grid_holes(*rows_cols))
    cal, calibration = ensure_calibration(  # a block: only its cameras (the reference among them)
        cal_dir, preset, sensor_seed, progress, dataclasses.replace(base, only_cameras=cameras if block else ()),
        _log, f"the {len(cameras)} cameras of the --block of the {n}-camera rig" if block else f"the {n}-camera rig")
    watch.lap("calibration")
    _capture_both(scene, out, base, cameras, rows_cols, cal, preset, sensor_seed, progress, spacing, dt, watch)
    (tiled_images, tiled), (sync_images, sync) = load_host_views(out, "tiled"), load_host_views(out, "synchronous")
    watch.lap("host: decode and samples")
    views = _check_views(tiled, sync, at) if at else _pick_views(tiled, sync, n_views, np.random.default_rng(SEED))
    paths = _video_paths(tiled, sync, video_frames, 1.0 / fps)

    hosts = {"tiled": (tiled, tiled_images), "synchronous": (sync, sync_images)}

    def make(view) -> dict:
        made = {}
        for name, (trigger, method) in MADE_BY.items():
            t0 = time.perf_counter()
            made[name] = hosts[trigger][0].interpolate(hosts[trigger][1], view, method)
            if method == "flow":
                watch.add("flow per view", time.perf_counter() - t0)
        return made

    _log(f"interpolating {len(views)} views and {sum(len(p) for p in paths.values())} video frames")
    made = [make(v) for v in views]
    videos = {name: [make(v) for v in path] for name, path in paths.items()}
    watch.lap("interpolation")
    watch.timings["flow per view"] /= len(views) + sum(len(p) for p in paths.values())
    colour_map = ideal_colour_map(cal_dir, cal, calibration)
    _log("rendering the truth at every virtual view")
    truth = _truths(os.path.join(out, "tiled"), tiled, views + [v for p in paths.values() for v in p], colour_map)
    watch.lap("truth renders")
    scores = _score(os.path.join(out, "tiled"), tiled, views, made, truth[:len(views)])
    watch.lap("scoring")
    _pictures_and_videos(out, base, views, made, truth, videos, paths)
    watch.lap("pictures and videos")
    scores.update({"scene": scene, "cameras": len(cameras), "block": list(block or rows_cols), "time_step_s": dt,
                   "z_near_m": Z_NEAR_M, "speed_m_s": SPEED_M_S, "plane_m": plane, "seed": base.seed,
                   "sensor_seed": sensor_seed, "videos": {k: {"frames": len(v), "views": [list(x) for x in paths[k]]}
                                                          for k, v in videos.items()},
                   "timings_s": {k: round(v, 3) for k, v in watch.timings.items()}})
    _write(out, scores)
    return scores


def _capture_both(scene: str, out: str, base: CaptureConfig, cameras, rows_cols, cal, preset: str,
                  sensor_seed: int, progress: bool, spacing: float, dt: float, watch: _Stopwatch) -> None:
    """Render and sense the scene with each trigger pattern (tiled, synchronous); write ``run.json``."""
    captures = {}
    for name in TRIGGERS:
        timing = dataclasses.replace(base.timing, trigger="synchronous",
                                     phase_offsets_s=_phases(name, rows_cols, base.timing.fps))
        render = dataclasses.replace(base.render, camera_truth=name == "tiled")
        cfg = dataclasses.replace(base, scene=scene, timing=timing, render=render, only_cameras=cameras)
        _log(f"capturing {scene} through {len(cameras)} cameras with {name} triggers")
        captures[name] = _capture(cfg, os.path.join(out, name), cal, preset, sensor_seed, timing.phase_offsets_s,
                                  progress)
        watch.lap(f"capture ({name})")
    write_json(os.path.join(out, "run.json"), {"kind": RUN_KIND, "scene": scene, "spacing_m": spacing, "time_step_s": dt,
                                               "sensor": preset, "sensor_seed": sensor_seed, "captures": captures})


def _pictures_and_videos(out: str, base: CaptureConfig, views, made, truth, videos, paths) -> None:
    """The comparison pictures of the scored views, a video per path, and the preset's sampling plots."""
    _pictures(out, views, made, truth[:len(views)])
    rest = truth[len(views):]
    for name, frames in videos.items():
        tv, rest = rest[:len(frames)], rest[len(frames):]
        rows = [_row(m, t, v) for m, t, v in zip(frames, tv, paths[name], strict=True)]
        write_mp4(os.path.join(out, f"{name}.mp4"), rows, VIDEO_FPS)
    if RIG_PRESET_TABLE[base.rig.preset].grid is not None:  # the preset's own layout (a --rig grid: the capture only)
        run_sampling(base.rig.preset, Z_NEAR_M, base.rig.object_distance_m, SPEED_M_S, base.timing.fps,
                     plot_dir=os.path.join(out, "sampling"))


def _check_views(tiled: ArrayViews, sync: ArrayViews, at: list[tuple]) -> list[tuple]:
    """The user's views, each refused in one line when a method cannot make it (outside the samples' hull)."""
    (x0, y0, t0), (x1, y1, t1) = tiled.samples.min(0), tiled.samples.max(0)
    for x, y, t in at:
        try:
            tiled.sampler.sources((x, y, t / tiled.time_step_s))
        except ValueError:
            raise ConfigError(f"--at {x:g},{y:g},{t:g} lies outside the captured views' convex hull (x {x0:.2f}…"
                              f"{x1:.2f}, y {y0:.2f}…{y1:.2f} camera spacings, t {t0 * tiled.time_step_s:.4f}…"
                              f"{t1 * tiled.time_step_s:.4f} s, less the hull's corners); choose a view inside it") from None
        for host in (tiled, sync):
            try:
                host.dissolve_pair(x, y, t)
            except ValueError as exc:
                raise ConfigError(f"--at {x:g},{y:g},{t:g}: {exc}") from None
    return [tuple(float(a) for a in v) for v in at]


def _video_paths(tiled: ArrayViews, sync: ArrayViews, n: int, period_s: float) -> dict[str, list[tuple]]:
    """Time dilation: the camera glides along the middle row while (up to) one frame period passes; bullet
    time: the same glide at one instant. Both inside both captures' samples and between every camera's first
    and last frame (each can be a dissolve's camera), with a margin."""
    if n < 2:
        return {}
    xy = tiled.captured_positions
    x0, x1 = xy[:, 0].min() + 0.5, xy[:, 0].max() - 0.5
    y = float(np.median(xy[:, 1]))
    spans = [[h.sample_time_s(f) for f in h.frames if f.camera == k] for h in (tiled, sync)
             for k in {f.camera for f in h.frames}]
    lo, hi = max(min(t) for t in spans) + period_s / 9, min(max(t) for t in spans) - period_s / 9
    span = min(period_s, hi - lo)
    if span <= 0:
        raise ConfigError("the captures are too short for the videos; render a longer --duration")
    t_mid = (lo + hi) / 2
    xs = np.linspace(x0, x1, n)
    return {"time_dilation": [(float(x), y, t_mid - span / 2 + span * i / (n - 1)) for i, x in enumerate(xs)],
            "bullet_time": [(float(x), y, t_mid) for x in xs]}


def _truths(capture_dir: str, tiled: ArrayViews, views: list[tuple], colour_map: np.ndarray) -> list:
    """The truth at every view (evaluation side)."""
    import scenes  # noqa: PLC0415
    from evaluation.truth import load_config, load_rig  # noqa: PLC0415
    from evaluation.viewinterp import truth_at_views, virtual_camera, world_from_plane  # noqa: PLC0415

    cfg, rig = load_config(capture_dir), load_rig(capture_dir)
    A = world_from_plane(tiled.cal.positions_m, rig)
    cams = [virtual_camera(rig, A, tiled.view_offset_m(x, y)) for x, y, _ in views]
    scene = scenes.make_scene(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params)
    return truth_at_views(scene, rig, cams, [t for *_, t in views], cfg.rig.resolution, cfg.timing.exposure_s,
                          cfg.render, cfg.seed, colour_map, cfg.rig.object_distance_m)


def _score(capture_dir: str, tiled: ArrayViews, views, made, truths) -> dict:
    from evaluation.viewinterp import score_views  # noqa: PLC0415

    return score_views(capture_dir, tiled, views, made, truths)


def _truth_label(view: tuple) -> str:
    """The truth panel's label in words: where the virtual camera is and when."""
    return f"truth, x {view[0]:+.2f} y {view[1]:+.2f}, {view[2] * 1e3:.1f} ms"  # the words: SCORED_KEY


def _panels(m: dict, truth, view: tuple) -> tuple[list[np.ndarray], list[str]]:
    """One view's panels, truth first, then each method, each labelled; every panel shows only the pixels the
    truth and every method cover (:func:`evaluation.viewinterp.common_mask`, the scored ones), the rest in
    :data:`UNMEASURED_RGB`: one framing for all."""
    from evaluation.viewinterp import common_mask  # noqa: PLC0415

    mask = common_mask(truth, m)
    tiles = []
    for image in [truth.ideal] + [m[k].image for k in MADE_BY]:
        tile = u8(image)
        tile[~mask] = UNMEASURED_RGB
        tiles.append(tile)
    return tiles, [_truth_label(view), *MADE_BY]


def _with_legend(sheet: np.ndarray) -> np.ndarray:
    """A sheet with the key of its :data:`UNMEASURED_RGB` beneath."""
    return np.concatenate([sheet, legend(sheet.shape[1], SCORED_KEY[0], ((UNMEASURED_RGB, SCORED_KEY[1]),))], 0)


def _row(m: dict, truth, view: tuple) -> np.ndarray:
    """One video frame: truth and each method, labelled."""
    tiles, labels = _panels(m, truth, view)
    return _with_legend(contact_sheet(tiles, labels, cols=len(tiles)))


def _pictures(out: str, views, made, truths) -> None:
    tiles, labels = [], []
    for v, m, t in list(zip(views, made, truths, strict=True))[:PICTURED_VIEWS]:
        more, names = _panels(m, t, v)
        tiles += more
        labels += names
    write_png(os.path.join(out, "comparison.png"), _with_legend(contact_sheet(tiles, labels, cols=1 + len(MADE_BY))))


def _write(out: str, scores: dict) -> None:
    from evaluation.viewinterp import EXPECTED_ORDER, GHOST_REACH_OF_WIDTH  # noqa: PLC0415

    def px(v) -> str:
        return "—" if v is None else f"{v:.2f}"

    lines = markdown_table(["method", "IE (DN)", "NIE", "FLIP", "IE subject (DN)", "ghost IE subject (DN)",
                            "flow endpoint error subject (px)", "all (px)"],
                           [[name, f"{s['ie_dn']:.2f}", f"{s['nie']:.3f}", f"{s['flip']:.4f}", f"{s['ie_subject_dn']:.2f}",
                             f"{s['ghost_ie_dn']:.2f}", px(s.get("endpoint_error_subject_px")),
                             px(s.get("endpoint_error_px"))]
                            for name, s in scores["methods"].items()])
    o, n = scores["ordering"], scores["views"]
    reach = GHOST_REACH_OF_WIDTH * scores["resolution"][0]
    expected = " < ".join(EXPECTED_ORDER)
    covered = np.mean([s["covered"] for s in scores["methods"].values()])

    def verdict(ok: bool) -> str:
        return "as expected" if ok else "NOT as expected"

    lines += ["", f"Means over {n} virtual views (x, y in camera spacings from the reference camera, t "
              f"in s) of the {scores['scene']} scene, {scores['cameras']} cameras; Δt = "
              f"{scores['time_step_s'] * 1e3:.2f} ms (eq. 1: near {scores['z_near_m']} m, {scores['speed_m_s']} m/s, "
              f"plane {scores['plane_m']} m). Every method is scored on the same pixels, those the truth and all "
              f"of them cover ({covered:.1%} of the view).",
              "Methods: flow and blend (SIG05 fig. 10c, 10b) from the four sources of the tiled capture; "
              "one-camera dissolve (fig. 10a): the tiled capture's camera nearest (x, y), its two subsequent "
              "frames before and after t, mixed linearly in time; synchronous dissolve: the same of the "
              "synchronous capture.",
              f"Ghost IE: the IE over the pixels within {reach:.0f} px of the subject's true pixels, these "
              "included, where a ghost of the subject lands.",
              f"Ordering on the subject's ghosting by ghost IE (SIG05 fig. 10 expects {expected}): "
              f"{' < '.join(o['by_ghost_ie'])} ({verdict(o['by_ghost_ie_as_expected'])}).",
              f"Ordering by IE over all pixels (the same expectation): {' < '.join(o['by_ie'])} "
              f"({verdict(o['by_ie_as_expected'])}).",
              "Views won (lower IE, all pixels / the subject's / ghost IE): " + "; ".join(
                  f"{pair} in {won} of {n} / {o['views_won']['ie_subject_dn'][pair]} / "
                  f"{o['views_won']['ghost_ie_dn'][pair]}" for pair, won in o["views_won"]["ie_dn"].items()) + ".",
              "The blend's endpoint error is that of zero flow (it warps nothing): the image motion the flow had "
              "to find.",
              "", f"Flow run time per virtual view ({scores['resolution'][0]}x{scores['resolution'][1]}): "
              f"{scores['timings_s']['flow per view']:.2f} s.",
              "", f"comparison.png: truth | {' | '.join(MADE_BY)} at the first views, every panel showing only the "
              "scored pixels (magenta: the rest); time_dilation.mp4 and bullet_time.mp4: the same side by side."]
    write_scores(out, lines, scores, {"render_dir": os.path.join(out, "tiled"), "files": ["comparison.png"],
                                      "command": "camarray interpolate"})


def check_interpolation(scene: str, base: CaptureConfig, block: tuple[int, int] | None):
    """Refuse, before any work starts, what cannot be interpolated; return the config (the subject placed
    ``Z_NEAR_M`` in front of the reference plane unless ``distance_m`` is set), the grid's rows × columns and
    the block's cameras."""
    import scenes  # noqa: PLC0415

    if scene not in SCENES:
        raise ConfigError(f"camarray interpolate {scene}: choose {' or '.join(SCENES)} (rigid subjects: their "
                          "true correspondences are exact)")
    rig_preset = RIG_PRESET_TABLE.get(base.rig.preset)
    if rig_preset is None or (rig_preset.grid is None and base.rig.preset != "grid"):
        raise ConfigError(f"--rig {base.rig.preset}: view interpolation needs a grid rig preset, e.g. sig05-wide "
                          "(or --rig grid --grid RxC)")
    if base.duration_s < 3 / base.timing.fps - 1e-9:
        raise ConfigError(f"--duration {base.duration_s:g} s: view interpolation needs at least three frame periods "
                          f"({3 / base.timing.fps:.4f} s), so that every view has frames before and after it")
    rows_cols = (base.rig.grid_rows, base.rig.grid_cols) if base.rig.preset == "grid" else rig_preset.grid
    cameras = centre_block(rows_cols, block)
    if len(cameras) < 4 or min(block or rows_cols) < 2:
        br, bc = block or rows_cols
        raise ConfigError(f"--block {br}x{bc}: view interpolation needs at least 2x2 cameras")
    if "distance_m" not in base.scene_params:  # the subject off the reference plane: parallax to separate
        base = dataclasses.replace(base, scene_params={**base.scene_params,
                                                       "distance_m": base.rig.object_distance_m - Z_NEAR_M})
    try:
        scenes.scene_config(scene, base.rig.object_distance_m, **base.scene_params)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    return base, rows_cols, cameras
