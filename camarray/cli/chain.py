"""``camarray calibrate``, ``run``, ``reconstruct``, ``evaluate`` and ``demo``: the array's host at work."""

from __future__ import annotations

import argparse
import os

from camarray.apps.presets import APP_PRESETS
from camarray.cli.depth import depth_method, depth_methods
from camarray.cli.options import (
    add_capture_options,
    add_stream_options,
    capture_config_from_args,
    check_writable,
    resolution,
)
from common.errors import ConfigError
from sensors.presets import DEFAULT_SENSOR

__all__ = ["add_parsers"]

# Each command imports its application when it runs, not when the parser is built: `camarray --help` and
# every bad-option error stay fast. import-linter still sees these edges.


def add_parsers(sub) -> dict:
    p = sub.add_parser("calibrate", help="geometric and colour calibration of the array, closed loop")
    p.add_argument("dir", help="a capture directory (its rig is calibrated) or a new directory (default rig)")
    p.add_argument("--sensor", default=DEFAULT_SENSOR, help="sensor preset (default %(default)s)")
    p.add_argument("--sensor-seed", type=int, default=0, help="which physical cameras (as camarray capture --seed)")
    p.add_argument("--use-existing", action="store_true", help="only use target captures already in DIR/targets")
    p.add_argument("--new", action="store_true",
                   help="DIR is new (absent or empty): calibrate the default rig into it")
    p.add_argument("--quiet", action="store_true", help="no progress bars")

    p = sub.add_parser("run", help="the high-speed chain end to end: calibrate, capture, retime, slice, score")
    add_capture_options(p, APP_PRESETS["run"].capture)
    p.add_argument("--out", required=True, help="run directory (calibration and captures are reused)")
    p.add_argument("--sensor", default=DEFAULT_SENSOR, help="sensor preset (default %(default)s)")
    p.add_argument("--sensor-seed", type=int, default=0)
    add_stream_options(p, "mpeg2")
    p.add_argument("--overlap", type=int, default=0,
                   help="also capture under low light with exposures of 1 and K frame times and deconvolve")
    p.add_argument("--quiet", action="store_true")

    p = sub.add_parser("reconstruct", help="the pipeline alone on a run's host-side data (no truth is read)")
    p.add_argument("run_dir", help="a directory written by camarray run (only run.json, calibration.json and "
                                   "the host-side captures are read)")
    p.add_argument("--out", required=True, help="where the frames go: OUT/frames/<method>/, OUT/reconstruction.json")

    p = sub.add_parser("evaluate", help="score a run's reconstructions (and your own methods) against its ground truth")
    p.add_argument("run_dir", help="a directory written by camarray run")
    p.add_argument("--method", action="append", default=[], type=_method, metavar="NAME=DIR",
                   help="also score your own method NAME from DIR (DIR/times.json: the instant of each frame, s on "
                        "the capture's clock; DIR/frames.npy: (T, H, W, 3) float DN, or frame_NNNN.exr/.png), "
                        "beside the built-in ones; repeatable. A copy of OUT/frames/naive scores as naive")
    p.add_argument("--depth", action="append", default=[], type=depth_method, metavar="NAME=DIR",
                   help="score your depth map for the reference view instead (DIR/depth_m.npy or disparity.pfm), "
                        "beside the plane-sweep baseline, into RUN/depth/ (camarray depth RUN --out RUN/depth); "
                        "repeatable")

    p = sub.add_parser("demo", help="the main job: render the fan and write pictures to results/demo/")
    p.add_argument("--out", default="results/demo", help="where the pictures go (default %(default)s)")
    p.add_argument("--run-dir", default="out/demo-run", help="run directory, reused (default %(default)s)")
    demo = APP_PRESETS["demo"].capture
    p.add_argument("--resolution", type=resolution, default=demo.rig.resolution,
                   help="WxH (default %(default)s)")
    p.add_argument("--spp", type=int, default=demo.render.spp, help="samples per pixel (default %(default)s)")
    p.add_argument("--seed", type=int, default=demo.seed, help="root seed (default %(default)s)")
    return {"calibrate": _calibrate, "run": _run, "reconstruct": _reconstruct, "evaluate": _evaluate,
            "demo": _demo}


def _method(text: str) -> tuple[str, str]:
    """``NAME=DIR`` → (NAME, DIR) (an argparse type: argparse names the option in its message)."""
    name, sep, directory = text.partition("=")
    if not sep or not name or not directory:
        raise argparse.ArgumentTypeError(f"{text!r} must look like NAME=DIR, e.g. mine=out/my-frames")
    return name, directory


def _print_scores(directory: str) -> None:
    with open(os.path.join(directory, "scores.md")) as f:
        print(f.read(), end="")


def _calibrate(args) -> int:
    from camarray.apps.calibration.run import calibrate, check_calibration_dir  # noqa: PLC0415
    from camarray.cameras.sensor_pass import check_sensor_options  # noqa: PLC0415

    check_sensor_options(args.sensor, seed=args.sensor_seed)
    check_calibration_dir(args.dir, args.new)
    check_writable(args.dir, "DIR")
    result = calibrate(args.dir, args.sensor, args.sensor_seed, args.use_existing, progress=not args.quiet)
    print(result["summary_line"])
    return 0


def _run(args) -> int:
    from camarray.apps.highspeed.run import check_overlap, run_highspeed  # noqa: PLC0415
    from camarray.cameras.sensor_pass import check_sensor_options  # noqa: PLC0415
    from simulator.capture import check_capture_fits, check_disk_space, render_disk_bytes  # noqa: PLC0415

    cfg = capture_config_from_args(args)
    check_sensor_options(args.sensor, args.stream, args.bitrate, args.sensor_seed, cfg.rig.resolution, args.gop)
    check_overlap(cfg, args.overlap)
    check_capture_fits(cfg)  # before the output directory is made
    check_writable(args.out)
    retakes = 1 + (2 if args.overlap else 0)  # retimed, and the two low-light captures: without truth
    check_disk_space(render_disk_bytes(cfg) + retakes * render_disk_bytes(cfg, ground_truth=False), args.out)
    run_highspeed(args.scene, args.out, cfg, args.sensor, args.sensor_seed, args.stream,
                  progress=not args.quiet, overlap=args.overlap, gop=args.gop, bitrate_bps=args.bitrate)
    _print_scores(args.out)
    return 0


def _reconstruct(args) -> int:
    from camarray.apps.highspeed.run import read_run_record, reconstruct  # noqa: PLC0415

    read_run_record(args.run_dir)  # not a run: refused before --out is made
    check_writable(args.out)
    recon = reconstruct(args.run_dir, args.out)
    counts = ", ".join(f"{name} {len(seq.times_s)}" for name, seq in recon.sequences.items())
    print(f"camarray: reconstructed {counts} frames into {args.out}/frames/ (and reconstruction.json)")
    return 0


def _evaluate_depth(args) -> int:
    from camarray.apps.depth.run import run_depth  # noqa: PLC0415
    from camarray.apps.highspeed.run import read_run_record  # noqa: PLC0415

    if args.method:
        raise ConfigError("--depth scores depth maps and --method high-speed frames; give one of them per call")
    read_run_record(args.run_dir)
    out = os.path.join(args.run_dir, "depth")
    check_writable(out)
    run_depth(args.run_dir, out, depth_methods(args.depth, "--depth"))
    with open(os.path.join(out, "scores.md")) as f:
        print(f.read(), end="")
    return 0


def _evaluate(args) -> int:
    from camarray.apps.highspeed.run import evaluate_run, read_run_record  # noqa: PLC0415
    from evaluation.highspeed.methods import check_method_name  # noqa: PLC0415

    if args.depth:
        return _evaluate_depth(args)
    methods: dict[str, str] = {}
    for name, directory in args.method:  # every name refused before the run is read
        check_method_name(name, methods)
        methods[name] = directory
    read_run_record(args.run_dir)
    evaluate_run(args.run_dir, methods)
    _print_scores(args.run_dir)
    return 0


def _demo(args) -> int:
    from camarray.apps.demo import run_demo  # noqa: PLC0415

    for path in (args.out, args.run_dir):
        check_writable(path)
    run_demo(args.out, args.run_dir, tuple(args.resolution), args.spp, args.seed)
    return 0
