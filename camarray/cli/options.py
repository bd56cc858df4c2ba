"""What the ``camarray`` commands share: option parsing, the capture options, output checks, progress bars.

Every user error ends in :class:`UsageError` (or a :class:`~simulator.config.ConfigError`), which
:func:`camarray.cli.main` prints as one line, ``camarray: error: …``, with exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import math
import os
import tempfile

import scenes
from common.errors import ConfigError
from common.outputs import nearest_existing, output_lock
from common.progress import progress_bar as bar
from sensors.presets import DEFAULT_SENSOR
from simulator.config import RIG_PRESET_TABLE, CaptureConfig, RenderConfig, RigConfig
from simulator.rig_file import is_rig_file, load_rig_file, rig_timing
from simulator.user_scene import USER_SCENE, check_scene, is_scene_file, user_scene_params

__all__ = ["Parser", "resolution", "positive", "add_capture_options", "add_sensor_options", "add_stream_options", "add_gop_options", "capture_config_from_args",
           "check_writable", "progress_bar"]


class DefaultsFormatter(argparse.HelpFormatter):
    """``%(default)s`` in a help string shows the parser's own default — the value the command uses, derived
    from the presets table, never restated by hand: a frame size as ``WxH``, a number in ``%g`` form."""

    def _expand_help(self, action: argparse.Action) -> str:
        default = action.default
        if isinstance(default, tuple) and len(default) == 2 and all(isinstance(v, int) for v in default):
            action = copy.copy(action)
            action.default = "{}x{}".format(*default)
        elif isinstance(default, float):
            action = copy.copy(action)
            action.default = f"{default:.6g}"
        return super()._expand_help(action)


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # one line, exit 2 (argparse prints usage too)
        raise ConfigError(f"{message} (see {self.prog} --help)")


def resolution(text: str) -> tuple[int, int]:
    """``WxH`` → (W, H), both positive (an argparse type: argparse names the option in its message)."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} must look like WIDTHxHEIGHT, e.g. 640x480") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be positive in both axes, e.g. 128x128")
    return w, h


def positive(kind: type):
    """An argparse type: a finite number of ``kind`` (int or float) greater than zero."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"{text} must be a positive number")
        return value

    parse.__name__ = f"positive {kind.__name__}"
    return parse


#: the output locks the running command holds (:func:`check_writable` takes them; :func:`camarray.cli.main`
#: releases them when the command ends, however it ends)
HELD_OUTPUTS = contextlib.ExitStack()


def check_writable(path: str, option: str = "--out") -> None:
    """Refuse, before any work starts, an output directory that cannot be created or written, or that
    another process is writing (:func:`common.outputs.output_lock`: held until the command ends). Nothing is
    left behind: a later refusal (a bad scene parameter, say) must not leave an empty output directory."""
    target, probe = os.path.abspath(path), nearest_existing(path)  # the nearest existing ancestor decides
    if os.path.exists(probe) and not os.path.isdir(probe):
        raise ConfigError(f"{option} {path}: {probe} is a file, not a directory; choose another {option}")
    try:
        if probe == target:  # it exists: can files be written into it?
            with tempfile.NamedTemporaryFile(dir=probe, prefix=".camarray-write-test-"):
                pass
        else:  # it does not: can a directory be made where it would go?
            os.rmdir(tempfile.mkdtemp(dir=probe, prefix=".camarray-write-test-"))
    except OSError as exc:
        raise ConfigError(f"{option} {path} cannot be written ({exc.strerror or exc}); choose a writable "
                          "directory") from None
    HELD_OUTPUTS.enter_context(output_lock(path, option))


def progress_bar(desc: str, unit: str):
    """A progress bar over an iterable (:func:`common.progress.progress_bar`), as a function of it."""
    return lambda it: bar(desc, unit, list(it))


def add_capture_options(p: argparse.ArgumentParser, defaults: CaptureConfig) -> None:
    rig, timing, render = defaults.rig, defaults.timing, defaults.render
    p.add_argument("scene", nargs="?", default=defaults.scene,
                   help=f"scene name: {', '.join(scenes.scene_names())} (default %(default)s), or a Mitsuba "
                        "scene file (my_scene.xml: README \"Your own scenes\")")
    p.add_argument("--motion", default=None, metavar="FILE",
                   help="with a Mitsuba scene file: how its shapes move (TOML: scenes/motion.py)")
    p.add_argument("--rig", default=rig.preset,
                   help=f"rig preset ({', '.join(RIG_PRESET_TABLE)}; default %(default)s) or a rig file "
                        "(.toml/.json: simulator/rig_file.py)")
    p.add_argument("--converge-m", type=float, default=None,
                   help="aim every camera at this distance on the rig's axis, m (default: the preset's: the "
                        "SIG05 rigs at --distance, the others straight forward; inf: straight forward)")
    p.add_argument("--grid", default=None, help="ROWSxCOLS holes for --rig grid, e.g. 4x4")
    p.add_argument("--cameras", type=int, default=rig.cameras, help="keep the N cameras nearest the centre (default: the whole rig)")
    p.add_argument("--order", default=timing.order, help="firing order: adjacent, row-major, distant (default %(default)s)")
    p.add_argument("--shutter", default=timing.shutter, help="rolling or global (default %(default)s)")
    p.add_argument("--trigger", default=timing.trigger,
                   help="staggered (camera k at k/h: high-speed video) or synchronous (all at once: synthetic "
                        "apertures); default %(default)s")
    p.add_argument("--duration", type=float, default=defaults.duration_s, help="seconds (default %(default)s)")
    p.add_argument("--resolution", type=resolution, default=rig.resolution, help="WxH (default %(default)s)")
    p.add_argument("--exposure", type=float, default=timing.exposure_s,
                   help="seconds, a multiple of 205e-6 (default %(default)s)")
    p.add_argument("--distance", type=float, default=rig.object_distance_m, help="object plane, m (default %(default)s)")
    p.add_argument("--spp", type=int, default=render.spp, help="samples per pixel (default %(default)s)")
    p.add_argument("--gt-spp", type=int, default=None, help="ground-truth samples per pixel (default 4×spp)")
    p.add_argument("--integrator", default=render.integrator,
                   help="direct (every light at every shading point, low noise) or path (default %(default)s)")
    p.add_argument("--no-static-reuse", action="store_true",
                   help="time-slice every pixel (default: pixels nothing moving can reach are rendered once "
                        "per camera)")
    p.add_argument("--static-light-reuse", action="store_true",
                   help="at dynamic pixels nothing moving can cover, render the light of the emitters nothing "
                        "moving can hide once, and time-slice only the rest (default off)")
    p.add_argument("--static-tolerance", type=float, default=render.static_tolerance,
                   help="radiance a static pixel may differ by through the motion (default %(default)s; 0: "
                        "strictly conservative)")
    p.add_argument("--camera-truth", action="store_true",
                   help="also write every camera frame's ground truth (ground_truth/cameras/: depth, ids and "
                        "motion vectors, each row at its own instant)")
    p.add_argument("--motion-to", type=float, default=None, metavar="S",
                   help="with --camera-truth: motion vectors to this instant, s (default: one frame later)")
    p.add_argument("--small-files", action="store_true",
                   help="ZIP-compress every EXR (the truth's frames to 0.65 of their size, for about 3x the write "
                        "time; default uncompressed)")
    p.add_argument("--no-variation", action="store_true", help="ideal cameras (no manufacturing variation)")
    p.add_argument("--seed", type=int, default=defaults.seed, help="root seed (default %(default)s)")
    p.add_argument("--gt-times", default="", metavar="T1,T2,…",
                   help="extra ground-truth instants in seconds (besides every 1/h)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scene parameter override, e.g. --set rev_per_s=10 (JSON values)")


def add_sensor_options(p: argparse.ArgumentParser) -> None:
    from sensors.presets import SENSOR_PRESETS  # noqa: PLC0415

    p.add_argument("--sensor", default=DEFAULT_SENSOR, help=f"sensor preset: {', '.join(SENSOR_PRESETS)}")
    add_stream_options(p, "raw")


def add_stream_options(p: argparse.ArgumentParser, default_stream: str) -> None:
    """``--stream``, ``--bitrate`` and the GOP options: what the boards send the host (SIG05 §3)."""
    from sensors.stream import BITRATE_DEFAULT_HELP  # noqa: PLC0415

    p.add_argument("--stream", default=default_stream,
                   help="raw (every raw frame) or mpeg2 (streams + the first 20 raw frames); default %(default)s")
    p.add_argument("--bitrate", type=positive(int), default=None, metavar="BITS_PER_S",
                   help=f"MPEG-2 bits/s per camera (default: {BITRATE_DEFAULT_HELP})")
    add_gop_options(p)


def add_gop_options(p: argparse.ArgumentParser) -> None:
    """``--gop N`` / ``--intra-only``: the MPEG-2 streams' group of pictures (SIG05 §3.1: "I-frame only")."""
    from sensors.stream import DEFAULT_GOP  # noqa: PLC0415

    g = p.add_mutually_exclusive_group()
    g.add_argument("--gop", type=int, default=DEFAULT_GOP, metavar="N",
                   help="MPEG-2: an I-frame every N frames, P-frames between (default %(default)s)")
    g.add_argument("--intra-only", dest="gop", action="store_const", const=1,
                   help="MPEG-2: I-frames only (as --gop 1)")


def _scene_from_args(a: argparse.Namespace, params: dict) -> tuple[str, dict]:
    """The config's scene name and parameters: a built-in scene with its ``--set`` overrides, or a Mitsuba
    scene file with its ``--motion`` (``scene="user"``; paths and content hashes). A command that hands
    ``args.scene`` on (``camarray run``) then hands on the config's name."""
    motion = getattr(a, "motion", None)
    if a.scene == USER_SCENE and getattr(a, "user_scene_params", None):  # this namespace, read again
        return USER_SCENE, a.user_scene_params
    if not is_scene_file(a.scene):
        if motion is not None:
            raise ConfigError(f"--motion applies to a Mitsuba scene file (camarray render my_scene.xml --motion "
                              f"{motion}); the built-in scene {a.scene!r} moves by its own parameters (--set)")
        return a.scene, params
    if params:
        raise ConfigError(f"--set {next(iter(params))}=… applies to the built-in scenes; a Mitsuba scene file "
                          "takes its values from the file and its motion from --motion")
    params = user_scene_params(a.scene, motion)
    a.scene, a.user_scene_params = USER_SCENE, params
    return USER_SCENE, params


def capture_config_from_args(a: argparse.Namespace) -> CaptureConfig:
    """Build and validate a :class:`CaptureConfig` from parsed options."""
    rows, cols = 8, 8
    if a.grid:
        try:
            rows, cols = (int(x) for x in a.grid.lower().split("x"))
        except ValueError:
            raise ConfigError(f"--grid {a.grid!r} must look like 4x4") from None
    params = {}
    for item in a.set:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r} must look like KEY=VALUE, e.g. --set rev_per_s=10")
        try:
            params[key] = json.loads(value)
        except ValueError:
            params[key] = value
    try:
        gt_times = tuple(float(x) for x in a.gt_times.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"--gt-times {a.gt_times!r} must be comma-separated seconds") from None
    scene, params = _scene_from_args(a, params)
    fields = {"cameras": a.cameras, "resolution": tuple(a.resolution), "object_distance_m": a.distance,
              "variation": not a.no_variation, "converge_m": a.converge_m}
    if is_rig_file(a.rig):
        rig = load_rig_file(a.rig, **{k: v for k, v in fields.items() if k != "converge_m" or v is not None})
    else:
        rig = RigConfig(preset=a.rig, grid_rows=rows, grid_cols=cols, **fields)
    cfg = CaptureConfig(
        gt_times_s=gt_times,
        scene=scene,
        scene_params=params,
        duration_s=a.duration,
        seed=a.seed,
        rig=rig,
        timing=rig_timing(rig, order=a.order, exposure_s=a.exposure, shutter=a.shutter, trigger=a.trigger),
        render=RenderConfig(spp=a.spp, gt_spp=a.gt_spp, integrator=a.integrator, static_reuse=not a.no_static_reuse,
                            static_tolerance=a.static_tolerance, static_light_reuse=a.static_light_reuse,
                            camera_truth=a.camera_truth,
                            motion_to_s=a.motion_to, small_files=a.small_files),
    )
    if a.motion_to is not None and not a.camera_truth:
        raise ConfigError("--motion-to only applies with --camera-truth; add --camera-truth")
    if a.grid and cfg.rig.preset != "grid":  # after the config's own checks (an unknown rig is named first)
        raise ConfigError(f"--grid {a.grid} only applies to --rig grid (rig {a.rig!r} has its own layout); "
                          f"add --rig grid")
    check_scene(cfg)  # an unknown scene or parameter, a scene file Mitsuba refuses: before anything is written
    return cfg
