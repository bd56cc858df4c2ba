"""``camarray mosaic``: the array as one camera with far more pixels and dynamic range (SIG05 §4.1)."""

from __future__ import annotations

import os

from camarray.apps.presets import APP_PRESETS
from camarray.cli.options import add_capture_options, check_writable
from common.errors import ConfigError
from sensors.presets import DEFAULT_SENSOR

__all__ = ["add_parsers"]

# Each command imports its application when it runs, not when the parser is built: `camarray --help` and
# every bad-option error stay fast. import-linter still sees these edges.


def add_parsers(sub) -> dict:
    p = sub.add_parser("mosaic", help="an HDR mosaic of the vista from splayed telephoto cameras, metered three "
                                      "ways, scored against a wide truth render (SIG05 §4.1)")
    add_capture_options(p, APP_PRESETS["mosaic"].capture)
    p.add_argument("--out", required=True, help="run directory (renders are reused)")
    p.add_argument("--sensor", default=DEFAULT_SENSOR, help="sensor preset (default %(default)s)")
    p.add_argument("--sensor-seed", type=int, default=0)
    p.add_argument("--plan", action="store_true",
                   help="only the designed mosaic's size and field of view (renders the light box alone)")
    p.add_argument("--no-peers", action="store_true",
                   help="leave out the comparison with OpenCV's stitching (peers.png, about a minute on 96 cameras)")
    p.add_argument("--video", type=int, metavar="N",
                   help="an HDR video mosaic instead: N frames (at least 2) of the vista with a car driving through, "
                        "metered and four-exposure, scored frame by frame (DIR/video/; the calibration renders "
                        "are shared with the stills in DIR)")
    p.add_argument("--quiet", action="store_true")
    return {"mosaic": _mosaic}


def _mosaic(args) -> int:
    from camarray.apps.mosaic.run import plan_mosaic, run_mosaic  # noqa: PLC0415
    from camarray.cli.options import capture_config_from_args  # noqa: PLC0415

    cfg = capture_config_from_args(args)
    if args.plan and args.video is not None:
        raise ConfigError("--plan and --video: the plan renders only the light box; choose one")
    if args.plan:
        check_writable(args.out)
        plan = plan_mosaic(args.out, cfg, args.sensor, args.sensor_seed, progress=not args.quiet)
        w, h = plan["design_size"]
        print(f"camarray mosaic: {plan['rig']}, {plan['cameras']} cameras: a {w}×{h} px mosaic, "
              f"{plan['field_of_view_deg'][0]:.1f}° × {plan['field_of_view_deg'][1]:.1f}° → {args.out}/plan.json")
        return 0
    if cfg.scene != "vista":
        raise ConfigError(f"camarray mosaic {cfg.scene}: the mosaic is scored on the vista (its wide truth); use "
                          "camarray mosaic vista")
    check_writable(args.out)
    if args.video is not None:
        from camarray.apps.mosaic.video import MIN_VIDEO_FRAMES, run_mosaic_video  # noqa: PLC0415

        if args.no_peers:
            raise ConfigError("--no-peers: the video has no comparison with OpenCV's stitching; leave it out with "
                              "--video")
        if args.video < MIN_VIDEO_FRAMES:
            raise ConfigError(f"--video {args.video}: a video needs at least {MIN_VIDEO_FRAMES} frames; use e.g. "
                              "--video 8")
        run_mosaic_video(args.out, cfg, args.video, args.sensor, args.sensor_seed, progress=not args.quiet)
        with open(os.path.join(args.out, "video", "scores.md")) as f:
            print(f.read(), end="")
        return 0
    run_mosaic(args.out, cfg, args.sensor, args.sensor_seed, progress=not args.quiet, compare=not args.no_peers)
    with open(os.path.join(args.out, "scores.md")) as f:
        print(f.read(), end="")
    return 0
