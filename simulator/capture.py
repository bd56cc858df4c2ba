"""A capture: render a scene through the whole rig, with ground truth, to a directory.

Layout of a capture directory::

    manifest.json                 config, seed, versions, board_skews_s, frames, ground_truth, static_reuse,
                                  "complete"
    rig.json                      true camera geometry (evaluation side only)
    cameras/cam_CC/frame_FFFF.exr mean radiance over each row's exposure (R, G, B)
    ground_truth/gt_KKKK.exr      reference view, global shutter: R, G, B, Z (m), id
    ground_truth/cameras/cam_CC/frame_FFFF.exr
                                  with ``render.camera_truth``: that camera frame's truth, each row at its own
                                  mid-exposure: Z (m), id, motion.x, motion.y (px, to ``render.motion_to_s``
                                  or, when None, to one frame period later)

The manifest is first written with ``"complete": false`` and an empty frame
list; only when every file is on disk is it rewritten with the full lists and
``"complete": true`` (atomically, via a rename).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
from dataclasses import dataclass
from importlib import metadata

import numpy as np

from common.errors import CaptureError, ConfigError
from common.jsonio import read_json, write_json
from common.outputs import free_bytes
from simulator.config import CaptureConfig, to_dict
from simulator.exr import write_exr
from simulator.optics import apply_optics
from simulator.rig import Rig, build_rig
from simulator.timing import (
    FrameTiming,
    board_skews_s,
    firing_order,
    frame_timings,
    high_speed_rate_hz,
)
from simulator.user_scene import build_scene

__all__ = ["render_disk_bytes", "check_disk_space", "fired_cameras", "CapturePlan", "plan_capture", "render_capture", "ensure_capture", "load_render", "check_capture_fits",
           "MANIFEST_KIND", "available_memory_bytes",
           "CAMERA_TRUTH_CHANNELS"]

MANIFEST_KIND = "camarray-capture"
MANIFEST_VERSION = 5  #: 2: frames carry commanded_trigger_s; rig.json its config; scene configs take the caller's
#: distance. 3: board_skews_s (each board's fixed trigger skew); config.timing.board_skew_max_s. 4: static_reuse
#: (per camera: the fraction of pixels rendered once); config.render.static_reuse, static_tolerance, static_spp.
#: 5: camera_timing (each camera's rendered exposure and trigger phase, by index: common.timing.CameraTiming)


@dataclass
class CapturePlan:
    """What a capture will render: rig, firing order, each board's trigger skew, frame timings, ground-truth
    times."""

    cfg: CaptureConfig
    rig: Rig
    order: list[int]
    frames: list[FrameTiming]
    gt_times_s: list[float]
    gt_exposure_s: float
    high_speed_hz: float
    board_skews_s: list[float]  #: per camera index: its board's fixed trigger skew, s (simulator side only)


def plan_capture(cfg: CaptureConfig) -> CapturePlan:
    """Derive rig, timings and ground-truth instants from the config (all seeded from ``cfg.seed``)."""
    rig_seq, timing_seq = np.random.SeedSequence(cfg.seed).spawn(2)
    rig = build_rig(cfg.rig, np.random.default_rng(rig_seq))
    order = firing_order(cfg.timing.order, [c.hole for c in rig.cameras], rig.positions_m)
    height = cfg.rig.resolution[1]
    timing_rng = np.random.default_rng(timing_seq)
    skews = board_skews_s(cfg.timing, len(rig.cameras), timing_rng)  # first the boards, then every trigger
    frames = frame_timings(cfg.timing, order, height, cfg.duration_s, timing_rng, skews)
    if cfg.only_cameras:  # after every draw: the kept frames are timed as in a take of the whole rig
        frames = [f for f in frames if f.camera in cfg.only_cameras]
    if cfg.only_frames:
        frames = [f for f in frames if f.frame in cfg.only_frames]
    h = high_speed_rate_hz(len(rig.cameras), cfg.timing.fps)
    n_gt = max(1, math.ceil(cfg.duration_s * h - 1e-9))
    gt_times = sorted({k / h for k in range(n_gt)} | set(cfg.gt_times_s))
    gt_exp = cfg.render.gt_exposure_s or 1.0 / h
    return CapturePlan(cfg, rig, order, frames, gt_times, gt_exp, h, [float(x) for x in skews])


def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for pkg in ("camarray", "mitsuba", "drjit", "numpy", "OpenEXR", "colour-science",
                "opencv-python-headless", "scipy", "av"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def prepare_output_dir(out: str) -> None:
    """Refuse an ``out`` that exists and is not a camarray capture; clear an old capture."""
    if os.path.exists(out):
        if not os.path.isdir(out):
            raise CaptureError(f"--out {out} exists and is a file; choose a new directory")
        manifest = os.path.join(out, "manifest.json")
        if os.listdir(out) and not _is_capture(manifest):
            raise CaptureError(f"--out {out} exists and is not a camarray capture; choose a new directory")
        for sub in ("cameras", "ground_truth"):
            shutil.rmtree(os.path.join(out, sub), ignore_errors=True)
    os.makedirs(os.path.join(out, "cameras"), exist_ok=True)
    os.makedirs(os.path.join(out, "ground_truth"), exist_ok=True)


def _is_capture(path: str) -> bool:
    try:
        with open(path) as f:
            return json.load(f).get("kind") == MANIFEST_KIND
    except (OSError, ValueError, AttributeError):
        return False


def load_render(directory: str) -> tuple[dict, Rig]:
    """The manifest and the true rig of a complete render capture, or a :class:`CaptureError` naming the
    problem. Simulator side: what the virtual cameras see and where they truly are."""
    manifest = read_json(os.path.join(directory, "manifest.json"), CaptureError,
                         f"{directory} is not a camarray capture (no readable manifest.json); "
                         "render one with camarray render --out DIR")
    if not isinstance(manifest, dict) or manifest.get("kind") != MANIFEST_KIND:
        raise CaptureError(f"{directory} is not a camarray capture (manifest kind is not {MANIFEST_KIND})")
    if not manifest.get("complete"):
        raise CaptureError(f"capture {directory} is incomplete (interrupted render?); render it again")
    missing = [f["path"] for f in manifest["frames"] if not os.path.exists(os.path.join(directory, f["path"]))]
    if missing:
        raise CaptureError(f"capture {directory} is missing {len(missing)} frame files (e.g. {missing[0]})")
    rig = read_json(os.path.join(directory, "rig.json"), CaptureError,
                    f"capture {directory} has no readable rig.json; render it again")
    return manifest, Rig.from_json(rig)


SCHEDULE_BYTES_PER_PIXEL = 64  #: time-slicing schedule per pixel of an open exposure: sort key, order, column,
#: row, sums (:class:`simulator.timeslice._Plan`: 36 B held + 28 B transient while it opens)
STATIC_BYTES_PER_PIXEL = 12  #: each camera's static render, float32 RGB, held for the whole capture
FRAME_RECORD_BYTES = 1024  #: per camera or ground-truth frame of the whole capture: its planned timing and its
#: manifest entry, held until the end (measured: ≈ 250 B planned + ≈ 360 B manifest entry, plus its JSON text)


def fired_cameras(cfg: CaptureConfig) -> tuple[int, int]:
    """How many of the rig's (kept) cameras a capture fires at least once, and how many there are: a
    ``duration_s`` shorter than the stagger leaves the last cameras of the firing order unfired."""
    plan = plan_capture(cfg)
    cameras = set(cfg.only_cameras) if cfg.only_cameras else set(range(len(plan.rig.cameras)))
    return len({f.camera for f in plan.frames} & cameras), len(cameras)


def available_memory_bytes() -> int | None:
    """The memory the system can give this process now (MemAvailable), bytes; None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def frame_counts(cfg: CaptureConfig) -> tuple[int, int, int]:
    """(cameras rendered, camera frames, ground-truth frames) of a render, counted from its config (not
    planned: an absurd ``duration_s`` is counted at once), at most: every camera may fire once more."""
    n_cameras = len(cfg.only_cameras) or len(build_rig(cfg.rig, np.random.default_rng(0)).cameras)
    n_frames = n_cameras * (math.ceil(cfg.duration_s * cfg.timing.fps) + 1)
    n_truth = math.ceil(cfg.duration_s * high_speed_rate_hz(n_cameras, cfg.timing.fps)) + len(cfg.gt_times_s)
    return n_cameras, n_frames, n_truth


def render_memory_bytes(cfg: CaptureConfig) -> int:
    """A conservative estimate of a render's peak memory: every camera's exposure active at once (staggered
    triggers and a 24.6 ms readout keep most of them open together), each holding its time-slicing
    schedule, plus two ground-truth exposures, plus each camera's static render, plus every frame's record
    (the frame count grows with the duration: counted, not planned, so an absurd ``duration_s`` is refused
    at once)."""
    w, h = cfg.rig.resolution
    n_cameras, n_frames, n_truth = frame_counts(cfg)
    open_pixels = w * h * (n_cameras + 2)
    static = w * h * (n_cameras + 1) * STATIC_BYTES_PER_PIXEL
    return (open_pixels * SCHEDULE_BYTES_PER_PIXEL + static + n_cameras * w * h * 3 * 8
            + (n_frames + n_truth) * FRAME_RECORD_BYTES)


def check_capture_fits(cfg: CaptureConfig) -> None:
    """Refuse, before any work starts, a render that cannot fit in this machine's memory."""
    need, have = render_memory_bytes(cfg), available_memory_bytes()
    if have is not None and need > have:
        w, h = cfg.rig.resolution
        gib = need / 2**30
        size = f"{gib:.1f}" if gib < 1e6 else f"{gib:.1e}"
        raise ConfigError(f"rendering {w}x{h} at {cfg.render.spp} spp for {cfg.duration_s:g} s needs ≈ {size} GiB, "
                          f"more than the {have / 2**30:.1f} GiB available; use a smaller --resolution, fewer "
                          "--cameras, a lower --spp or a shorter --duration")


#: the EXR codec of the files a render writes, by ``RenderConfig.small_files``: none by default, ZIP where a user
#: asks for small files. Measured here on an idle 2-core machine (ten 160×120 frames of the fan, lossless codecs
#: of OpenEXR 3): a truth frame (RGB, depth, ids) ZIPs to 0.65 of its size for 3.0× the write time (6.9 against
#: 2.3 ms; RLE 0.91 for 1.5×, ZIPS 0.76 for 3.9×, PIZ 0.79 for 8.6×); a camera frame's render noise ZIPs to
#: 0.98 for 2.5× the time (at 320×240: 0.97, 18.9 against 5.1 ms to write, 4.1 against 2.0 to read)
EXR_COMPRESSION = {False: "none", True: "zip"}
#: bytes per pixel on disk, uncompressed: a camera frame's float32 RGB, a ground-truth frame's RGB + depth + ids,
#: a camera-truth frame's depth, ids and motion (with ``small_files``, what ZIP saves is the margin)
CAMERA_FRAME_BYTES_PER_PIXEL, TRUTH_FRAME_BYTES_PER_PIXEL, CAMERA_TRUTH_BYTES_PER_PIXEL = 12, 20, 16
#: refuse before rendering when the free space is below this fraction of the estimate ("clearly short")
DISK_REFUSE_FRACTION = 0.5


def render_disk_bytes(cfg: CaptureConfig, ground_truth: bool = True) -> int:
    """An estimate of the bytes a render writes: every camera frame, and its ground truth (uncompressed
    sizes)."""
    w, h = cfg.rig.resolution
    _, n_frames, n_truth = frame_counts(cfg)
    per_frame = CAMERA_FRAME_BYTES_PER_PIXEL + (CAMERA_TRUTH_BYTES_PER_PIXEL if cfg.render.camera_truth else 0)
    return w * h * (n_frames * per_frame + (n_truth * TRUTH_FRAME_BYTES_PER_PIXEL if ground_truth else 0))


def check_disk_space(need_bytes: int, out: str, option: str = "--out") -> None:
    """Refuse, before any work starts, an output whose file system is clearly too full for ``need_bytes``."""
    free = free_bytes(out)
    if free < DISK_REFUSE_FRACTION * need_bytes:
        raise ConfigError(f"{option} {out}: the job writes about {need_bytes / 1e6:.0f} MB and only "
                          f"{free / 1e6:.1f} MB are free there; free space or choose another {option}")


CAMERA_TRUTH_CHANNELS = ("Z", "id", "motion.x", "motion.y")  #: of ``ground_truth/cameras/…`` files


def _write_camera_truth(out: str, renderer, ft: FrameTiming, cfg: CaptureConfig) -> str:
    """One camera frame's ground truth (its pinhole's: lens distortion is not applied), beside the frame."""
    rel = f"ground_truth/cameras/cam_{ft.camera:02d}/frame_{ft.frame:04d}.exr"
    os.makedirs(os.path.join(out, os.path.dirname(rel)), exist_ok=True)
    period = 1.0 / cfg.timing.fps
    z, ids, flow = renderer.camera_truth(ft.camera).frame(ft.trigger_s, ft.row_time_s, ft.exposure_s,
                                                          cfg.render.motion_to_s, period)
    to = "next frame" if cfg.render.motion_to_s is None else cfg.render.motion_to_s
    write_exr(os.path.join(out, rel), None, dict(zip(CAMERA_TRUTH_CHANNELS, (z, ids, flow[..., 0], flow[..., 1]), strict=True)),
              {"camera": int(ft.camera), "frame": int(ft.frame), "trigger_s": ft.trigger_s,
               "row_time_s": ft.row_time_s, "exposure_s": ft.exposure_s, "motion_to": str(to)},
              EXR_COMPRESSION[cfg.render.small_files])
    return rel


def ensure_capture(cfg: CaptureConfig, out: str, progress: bool = True, ground_truth: bool = True) -> None:
    """Render ``cfg`` into ``out`` unless a complete capture of the very same config is there already (a
    different one is rendered over: a changed config never reuses stale frames)."""
    manifest = os.path.join(out, "manifest.json")
    if os.path.exists(manifest):
        found = read_json(manifest, CaptureError, f"{manifest} is unreadable; delete {out}")
        if found.get("complete") and found.get("config") == json.loads(json.dumps(to_dict(cfg))):
            return
    render_capture(cfg, out, progress=progress, ground_truth=ground_truth)


def render_capture(cfg: CaptureConfig, out: str, progress: bool = True, ground_truth: bool = True) -> dict:
    """Render ``cfg`` into the directory ``out``; return the final manifest."""
    check_capture_fits(cfg)
    from simulator.render import CaptureRenderer  # noqa: PLC0415

    try:
        scene, scene_cfg = build_scene(cfg)  # a built-in scene, or a Mitsuba file's (simulator.user_scene)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    plan = plan_capture(cfg)
    prepare_output_dir(out)
    manifest = {
        "kind": MANIFEST_KIND,
        "version": MANIFEST_VERSION,
        "complete": False,
        "seed": cfg.seed,
        "config": to_dict(cfg),
        "scene_config": to_dict(scene_cfg),
        "versions": _versions(),
        "high_speed_hz": plan.high_speed_hz,
        "firing_order": plan.order,
        "camera_timing": [t.to_json() for t in cfg.timing.camera_timing(len(plan.order))],
        "board_skews_s": plan.board_skews_s,
        "reference_camera": plan.rig.reference,
        "frames": [],
        "ground_truth": [],
    }
    write_json(os.path.join(out, "manifest.json"), manifest)
    write_json(os.path.join(out, "rig.json"), plan.rig.to_json())

    renderer = CaptureRenderer(scene, plan, ground_truth=ground_truth)
    frames, gts = [], []
    codec = EXR_COMPRESSION[cfg.render.small_files]

    def on_done(e, image):
        attrs = {"trigger_s": e.trigger_s, "row_time_s": e.row_time_s, "exposure_s": e.exposure_s,
                 "camera": int(e.camera), "seed": int(cfg.seed)}
        if e.key.startswith("gt"):
            k = int(e.key[3:])
            rel = f"ground_truth/gt_{k:04d}.exr"
            t = plan.gt_times_s[k]
            depth, ids = renderer.truth_tracer(t + plan.gt_exposure_s / 2)
            write_exr(os.path.join(out, rel), image, {"Z": depth, "id": ids}, {**attrs, "time_s": t}, codec)
            gts.append({"index": k, "time_s": t, "exposure_s": plan.gt_exposure_s, "path": rel})
        else:
            ft = renderer.timing_of[e.key]
            rel = f"cameras/cam_{ft.camera:02d}/frame_{ft.frame:04d}.exr"
            os.makedirs(os.path.join(out, os.path.dirname(rel)), exist_ok=True)
            cam = plan.rig.cameras[ft.camera]
            image = apply_optics(image, cam.optics, cam.K)  # the pinhole's light through the lens
            write_exr(os.path.join(out, rel), image, None, {**attrs, "frame": ft.frame, "slot": ft.slot}, codec)
            entry = {"camera": ft.camera, "frame": ft.frame, "slot": ft.slot,
                     "trigger_s": ft.trigger_s, "commanded_trigger_s": ft.commanded_s, "row_time_s": ft.row_time_s,
                     "exposure_s": ft.exposure_s, "path": rel}
            if cfg.render.camera_truth:
                entry["truth_path"] = _write_camera_truth(out, renderer, ft, cfg)
            frames.append(entry)

    stats = renderer.run(cfg.seed, on_done, progress)
    if cfg.render.camera_truth:
        manifest["camera_truth"] = {"motion_to_s": cfg.render.motion_to_s, "period_s": 1.0 / cfg.timing.fps,
                                    "band_motion_px": cfg.render.truth_band_motion_px,
                                    "channels": list(CAMERA_TRUTH_CHANNELS)}
    manifest["frames"] = sorted(frames, key=lambda f: (f["trigger_s"], f["camera"]))
    manifest["ground_truth"] = sorted(gts, key=lambda g: g["index"])
    manifest["object_ids"] = {str(k): v for k, v in scene.object_names().items()}
    manifest["time_lattice_s"] = stats["dt_s"]
    manifest["static_reuse"] = stats["static_reuse"]  # per camera: the fraction of pixels rendered once
    manifest["complete"] = True
    write_json(os.path.join(out, "manifest.json"), manifest)
    manifest["_stats"] = stats  # not written: wall times would break bit-identical output
    return manifest
