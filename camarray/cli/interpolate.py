"""``camarray interpolate``: virtual views at any (x, y, t) of a wide array (SIG05 §5.2)."""

from __future__ import annotations

import os

from camarray.apps.presets import APP_PRESETS
from camarray.cli.options import add_capture_options, check_writable, positive
from common.errors import ConfigError
from sensors.presets import DEFAULT_SENSOR

__all__ = ["add_parsers"]

# Each command imports its application when it runs, not when the parser is built: `camarray --help` and
# every bad-option error stay fast. import-linter still sees these edges.


def _block(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        r, c = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--block {text!r} must look like ROWSxCOLS, e.g. 4x6") from None
    return r, c


def _view(text: str) -> tuple[float, float, float]:
    try:
        x, y, t = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--at {text!r} must look like X,Y,T, e.g. --at 0.5,0.25,0.05") from None
    return x, y, t


def add_parsers(sub) -> dict:
    from camarray.apps.viewinterp.run import DEFAULT_BLOCK, DEFAULT_VIDEO_FRAMES, DEFAULT_VIEWS  # noqa: PLC0415

    p = sub.add_parser("interpolate", help="view interpolation in space and time: spatiotemporal flow against "
                                           "blending and cross-dissolves, scored against the truth (SIG05 §5)")
    add_capture_options(p, APP_PRESETS["interpolate"].capture)
    p.add_argument("--out", required=True, help="run directory (renders and calibration are reused)")
    p.add_argument("--block", default=DEFAULT_BLOCK,
                   help="render only ROWSxCOLS cameras around the reference, e.g. 4x6 (default: the whole rig)")
    p.add_argument("--views", type=positive(int), default=DEFAULT_VIEWS, help="virtual views scored (default %(default)s)")
    p.add_argument("--at", action="append", default=[], metavar="X,Y,T",
                   help="a view to make and score: X, Y in camera spacings from the reference camera (along the "
                        "image's axes), T in s; repeatable (default: --views random ones)")
    p.add_argument("--video-frames", type=int, default=DEFAULT_VIDEO_FRAMES,
                   help="frames of each video (default %(default)s; 0: no videos)")
    p.add_argument("--sensor", default=DEFAULT_SENSOR, help="sensor preset (default %(default)s)")
    p.add_argument("--sensor-seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true")
    return {"interpolate": _interpolate}


def _interpolate(args) -> int:
    from camarray.apps.viewinterp.run import check_interpolation, run_interpolation  # noqa: PLC0415
    from camarray.cli.options import capture_config_from_args  # noqa: PLC0415

    cfg = capture_config_from_args(args)
    check_interpolation(args.scene, cfg, _block(args.block))
    if args.video_frames < 0:
        raise ConfigError(f"--video-frames {args.video_frames} must be 0 (no videos) or more")
    at = [_view(v) for v in args.at]
    check_writable(args.out)
    run_interpolation(args.scene, args.out, cfg, _block(args.block), args.views, args.video_frames, args.sensor,
                      args.sensor_seed, progress=not args.quiet, at=at or None)
    with open(os.path.join(args.out, "scores.md")) as f:
        print(f.read(), end="")
    return 0
