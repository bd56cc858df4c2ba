"""``camarray refocus`` and ``view``: the array as one camera with a huge aperture (SIG05 §6)."""

from __future__ import annotations

import os

from camarray.apps.presets import APP_PRESETS
from camarray.cli.options import check_writable
from common.errors import ConfigError
from sensors.presets import DEFAULT_SENSOR

__all__ = ["add_parsers"]

# Each command imports its application when it runs, not when the parser is built: `camarray --help` and
# every bad-option error stay fast. import-linter still sees these edges.


def add_parsers(sub) -> dict:
    p = sub.add_parser("refocus", help="synthetic aperture pictures focused on any plane (SIG05 §6)")
    p.add_argument("dir", help="a run (camarray run), or a capture directory with calibration.json and a "
                               "host-side capture (camarray calibrate DIR; camarray capture DIR --registers "
                               "DIR/calibration.json)")
    p.add_argument("--depth", type=float, default=None, help="focal plane distance, m")
    p.add_argument("--plane", default=None, metavar="Z,TILT_X,TILT_Y",
                   help="a tilted focal plane: distance m, tilts in degrees about the horizontal and vertical "
                        "axes (positive: the bottom / the right farther)")
    p.add_argument("--stack", default=None, metavar="NEAR,FAR,N",
                   help="a focal stack: N depths from NEAR to FAR m, even in 1/Z (--out is then a directory)")
    p.add_argument("--combine", default="mean", help="mean or median (default %(default)s)")
    p.add_argument("--frame", type=int, default=0, help="which frame of every camera (default %(default)s)")
    p.add_argument("--capture", default=None, help="the host-side capture to use, when DIR holds several")
    p.add_argument("--out", required=True, help="a .png (one picture) or, with --stack, a directory")

    p = sub.add_parser("view", help="live refocusing in a web page on 127.0.0.1 (depth and frame sliders)")
    p.add_argument("dir", help="as for camarray refocus")
    p.add_argument("--port", type=int, default=8765, help="port on 127.0.0.1 (default %(default)s; 0: any free)")
    p.add_argument("--near", type=float, default=None, help="nearest focus, m (default half the calibration plane's)")
    p.add_argument("--far", type=float, default=None, help="farthest focus, m (default twice the plane's)")
    p.add_argument("--capture", default=None, help="the host-side capture to use, when DIR holds several")
    p.add_argument("--screenshot", default=None, metavar="FILE.png",
                   help="photograph the page with headless Chromium and stop (no server left running)")

    from camarray.cli.options import add_capture_options  # noqa: PLC0415

    p = sub.add_parser("sap", help="seeing through foliage: single camera, plain and matted synthetic aperture, "
                                   "scored against the leaf-free truth (SIG05 §6.1)")
    add_capture_options(p, APP_PRESETS["sap"].capture)
    p.add_argument("--out", required=True, help="run directory (renders and calibration are reused)")
    p.add_argument("--depth", type=float, default=None, help="focus, m (default: the object plane)")
    p.add_argument("--frame", type=int, default=0, help="the frame the pictures are made from (default %(default)s)")
    p.add_argument("--matte-window", type=int, default=0, metavar="N",
                   help="each camera's matte from the temporal variance over ±N frames around --frame; 0: over "
                        "every frame, SIG05 §6.1's each second (default %(default)s)")
    p.add_argument("--sensor", default=DEFAULT_SENSOR, help="sensor preset (default %(default)s)")
    p.add_argument("--sensor-seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true")

    p = sub.add_parser("hybrid", help="hybrid aperture: a fast fan in a deep, dim room, sharp and deep in focus "
                                      "from one long, many short and many long exposures (SIG05 §6.2)")
    add_capture_options(p, APP_PRESETS["hybrid"].capture)
    p.add_argument("--out", required=True, help="run directory (renders and calibration are reused)")
    p.add_argument("--depth", type=float, default=None, help="focus, m (default: the object plane, the fan's)")
    short_s, long_s = APP_PRESETS["hybrid"].exposures_s
    p.add_argument("--short", type=float, default=short_s, help="the short exposure, s (default %(default)s)")
    p.add_argument("--long", type=float, default=None,
                   help=f"the long exposure, s (default: --short × {long_s / short_s:g}, the preset's ratio)")
    p.add_argument("--sensor", default=DEFAULT_SENSOR, help="sensor preset (default %(default)s)")
    p.add_argument("--sensor-seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true")
    return {"refocus": _refocus, "view": _view, "sap": _sap, "hybrid": _hybrid}


def _hybrid(args) -> int:
    from camarray.apps.aperture.hybrid import LONG_EXPOSURE_S, SHORT_EXPOSURE_S, run_hybrid  # noqa: PLC0415, F401
    from camarray.cli.options import capture_config_from_args  # noqa: PLC0415

    if args.scene != "room":
        raise ConfigError(f"camarray hybrid {args.scene}: the hybrid aperture is scored on the room scene (its "
                          "fan's disc); use camarray hybrid room")
    if args.trigger != "synchronous":
        raise ConfigError("camarray hybrid needs --trigger synchronous: the three apertures expose at once")
    short = args.short
    long = args.long or LONG_EXPOSURE_S / SHORT_EXPOSURE_S * short
    cfg = capture_config_from_args(args)
    from simulator.config import check_exposure  # noqa: PLC0415

    check_exposure(short, cfg.timing.fps, "--short")
    check_exposure(long, cfg.timing.fps, "--long")
    check_writable(args.out)
    run_hybrid(args.out, cfg, args.depth, args.sensor, args.sensor_seed, short, long, progress=not args.quiet)
    with open(os.path.join(args.out, "scores.md")) as f:
        print(f.read(), end="")
    return 0


def _sap(args) -> int:
    from camarray.apps.aperture.foliage import run_foliage  # noqa: PLC0415
    from camarray.cli.options import capture_config_from_args  # noqa: PLC0415

    if args.scene != "foliage":
        raise ConfigError(f"camarray sap {args.scene}: only the foliage scene has its occluder-free truth; use "
                          "camarray sap foliage (camarray refocus works on any capture)")
    from pipeline.aperture.matting import window_frames  # noqa: PLC0415

    cfg = capture_config_from_args(args)
    window = args.matte_window or None
    frames = int(cfg.duration_s * cfg.timing.fps + 1e-9)
    if window is not None and 0 <= args.frame < frames:  # before anything is rendered (--frame: run_foliage)
        window_frames(frames, args.frame, window)
    check_writable(args.out)
    run_foliage(args.out, cfg, args.depth, args.frame, args.sensor, args.sensor_seed, progress=not args.quiet,
                matte_window=window)
    with open(os.path.join(args.out, "scores.md")) as f:
        print(f.read(), end="")
    return 0


def _view(args) -> int:
    from camarray.apps.aperture.live_view import RefocusService, screenshot, serve  # noqa: PLC0415
    from common.jit import kernels_available  # noqa: PLC0415

    if not os.path.isdir(args.dir):
        raise ConfigError(f"{args.dir} is not a directory; give a run or a calibrated capture directory")
    if not 0 <= args.port < 65536:
        raise ConfigError(f"--port {args.port} is not a TCP port (0..65535)")
    if not kernels_available():
        raise ConfigError("camarray view refocuses with the compiled kernel, which needs libLLVM >= 16 "
                          "(apt-get install libllvm19); camarray refocus works without it")
    service = RefocusService(args.dir, args.capture, args.near, args.far)
    if args.screenshot:
        url = screenshot(service, args.screenshot)
        print(f"camarray: {url} photographed → {args.screenshot}")
        return 0
    serve(service, args.port)
    return 0


def _numbers(text: str, option: str, count: int) -> list[float]:
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count:
        raise ConfigError(f"{option} {text!r} must be {count} comma-separated numbers")
    return values


def _refocus(args) -> int:
    from camarray.apps.aperture.refocus import refocus_to_files, stack_depths  # noqa: PLC0415
    from pipeline.aperture.refocus import COMBINERS, FocalPlane  # noqa: PLC0415

    given = [x for x in (args.depth, args.plane, args.stack) if x is not None]
    if len(given) != 1:
        raise ConfigError("give exactly one of --depth Z, --plane Z,TILT_X,TILT_Y or --stack NEAR,FAR,N")
    if args.combine not in COMBINERS:
        raise ConfigError(f"--combine {args.combine!r}: choose one of {', '.join(COMBINERS)}")
    if not os.path.isdir(args.dir):
        raise ConfigError(f"{args.dir} is not a directory; give a run or a calibrated capture directory")
    plane = stack = None
    if args.stack is not None:
        near, far, n = _numbers(args.stack, "--stack", 3)
        if n != int(n):
            raise ConfigError(f"--stack {args.stack!r}: the count must be a whole number")
        stack = stack_depths(near, far, int(n))
    elif args.plane is not None:
        plane = FocalPlane(*_numbers(args.plane, "--plane", 3))
    else:
        plane = FocalPlane(args.depth)
    if stack is None and not args.out.endswith(".png"):
        raise ConfigError(f"--out {args.out}: one refocused picture is a .png (a directory only with --stack)")
    check_writable(args.out if stack is not None else os.path.dirname(os.path.abspath(args.out)))
    records = refocus_to_files(args.dir, args.out, plane, stack, args.combine, args.frame, args.capture)
    r = records[0]
    where = args.out if stack is None else f"{args.out}/ ({len(records)} depths and focal_stack.mp4)"
    print(f"camarray: refocused at {r['depth_m']:g} m{'…' if stack is not None else ''} with {args.combine} of "
          f"up to {r['weight_max']:.0f} cameras → {where}")
    return 0
