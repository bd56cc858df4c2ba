"""The ``camarray`` command line.

Every user error (bad option, unknown scene or preset, bad output directory)
ends in one line on stderr, ``camarray: error: …``, and exit status 2 — never a
traceback. An interrupted render leaves its manifest with ``"complete": false``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from simulator.config import CaptureConfig, ConfigError, RenderConfig, RigConfig, TimingConfig

__all__ = ["main", "build_parser", "capture_config_from_args"]

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage too)
        raise ConfigError(f"{message} (see {self.prog} --help)")


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--resolution {text!r} must look like 640x480") from None
    return w, h


def _add_capture_options(p: argparse.ArgumentParser, defaults: CaptureConfig) -> None:
    rig, timing, render = defaults.rig, defaults.timing, defaults.render
    p.add_argument("scene", nargs="?", default=defaults.scene,
                   help="scene name: fan, balloon, checkerboard, colorchecker, white (default %(default)s)")
    p.add_argument("--rig", default=rig.preset, help="rig preset: stanford-52 or grid (default %(default)s)")
    p.add_argument("--grid", default=None, help="ROWSxCOLS holes for --rig grid, e.g. 4x4")
    p.add_argument("--cameras", type=int, default=rig.cameras, help="keep the N cameras nearest the centre")
    p.add_argument("--order", default=timing.order, help="firing order: adjacent, row-major, distant")
    p.add_argument("--shutter", default=timing.shutter, help="rolling or global (default %(default)s)")
    p.add_argument("--duration", type=float, default=defaults.duration_s, help="seconds (default one frame)")
    p.add_argument("--resolution", type=_resolution, default=rig.resolution, help="WxH (default 640x480)")
    p.add_argument("--exposure", type=float, default=timing.exposure_s,
                   help="seconds, a multiple of 205e-6 (default %(default)s)")
    p.add_argument("--distance", type=float, default=rig.object_distance_m, help="object plane, m")
    p.add_argument("--spp", type=int, default=render.spp, help="samples per pixel (default %(default)s)")
    p.add_argument("--gt-spp", type=int, default=None, help="ground-truth samples per pixel (default 4×spp)")
    p.add_argument("--integrator", default=render.integrator,
                   help="direct (every light at every shading point, low noise) or path (default %(default)s)")
    p.add_argument("--no-variation", action="store_true", help="ideal cameras (no manufacturing variation)")
    p.add_argument("--seed", type=int, default=defaults.seed, help="root seed (default %(default)s)")
    p.add_argument("--gt-times", default="", metavar="T1,T2,…",
                   help="extra ground-truth instants in seconds (besides every 1/h)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scene parameter override, e.g. --set rev_per_s=10 (JSON values)")


def _add_sensor_options(p: argparse.ArgumentParser) -> None:
    from sensors.presets import SENSOR_PRESETS  # noqa: PLC0415
    from sensors.stream import DEFAULT_BITRATE_BPS  # noqa: PLC0415

    p.add_argument("--sensor", default="ov8610", help=f"sensor preset: {', '.join(SENSOR_PRESETS)}")
    p.add_argument("--stream", default="raw", help="raw (all raw frames) or mpeg2 (streams + 20 raw frames)")
    p.add_argument("--bitrate", type=int, default=DEFAULT_BITRATE_BPS, help="MPEG-2 bits/s (default 4 Mb/s)")


def _run_capture(directory: str, args, seed: int, registers_file: str | None, quiet: bool) -> None:
    from simulator.sensor_capture import apply_sensors  # noqa: PLC0415

    registers = None
    if registers_file:
        try:
            with open(registers_file) as f:
                registers = json.load(f)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"--registers {registers_file}: {exc}") from None
        if registers.get("kind") == "camarray-calibration":  # a calibration: its chosen registers
            from pipeline.calibration_file import load_calibration  # noqa: PLC0415

            registers = {str(k): {key: v for key, v in r.items() if key in ("gain", "offset")}
                         for k, r in load_calibration(registers_file).registers.items()}
    m = apply_sensors(directory, args.sensor, args.stream, args.bitrate, seed, registers,
                      progress=(lambda it: it) if quiet else _bar)
    line = f"camarray: sensor {args.sensor}: {len(m['frames'])} frames to {m['_dir']}"
    if "compression_ratio" in m:
        line += (f"; MPEG-2 at {args.bitrate / 1e6:g} Mb/s: compression {m['compression_ratio']:.1f}:1, "
                 f"round-trip PSNR {m['mpeg2_psnr_db_mean']:.1f} dB (min {m['mpeg2_psnr_db_min']:.1f})")
    print(line)


def _bar(it):
    from tqdm import tqdm  # noqa: PLC0415

    return tqdm(list(it), desc="camarray capture", unit="camera", file=sys.stderr, leave=False, disable=None)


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
        if not sep:
            raise ConfigError(f"--set {item!r} must look like KEY=VALUE")
        try:
            params[key] = json.loads(value)
        except ValueError:
            params[key] = value
    try:
        gt_times = tuple(float(x) for x in a.gt_times.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"--gt-times {a.gt_times!r} must be comma-separated seconds") from None
    return CaptureConfig(
        gt_times_s=gt_times,
        scene=a.scene,
        scene_params=params,
        duration_s=a.duration,
        seed=a.seed,
        rig=RigConfig(preset=a.rig, grid_rows=rows, grid_cols=cols, cameras=a.cameras,
                      resolution=tuple(a.resolution), object_distance_m=a.distance,
                      variation=not a.no_variation),
        timing=TimingConfig(order=a.order, exposure_s=a.exposure, shutter=a.shutter),
        render=RenderConfig(spp=a.spp, gt_spp=a.gt_spp, integrator=a.integrator),
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="camarray", description="camarray: a virtual Stanford Multi-Camera Array "
                     "(Wilburn et al. 2004/2005), rendered row by row with Mitsuba 3.")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, required=True)

    p = sub.add_parser("render", help="render a scene through the array into a capture directory")
    _add_capture_options(p, CaptureConfig())
    p.add_argument("--out", required=True, help="capture directory (new, or an earlier capture)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--capture", action="store_true", help="then apply the sensor model (as camarray capture)")
    _add_sensor_options(p)

    p = sub.add_parser("capture", help="apply the per-camera sensor model to a rendered capture")
    p.add_argument("dir", help="a capture directory made by camarray render")
    _add_sensor_options(p)
    p.add_argument("--seed", type=int, default=0, help="sensor seed (default %(default)s)")
    p.add_argument("--registers", default=None,
                   help="JSON {camera: {gain, offset, exposure|exposure_s, phase_s}}, or a calibration.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("run", help="the high-speed chain end to end: calibrate, capture, retime, slice, score")
    _add_capture_options(p, CaptureConfig(duration_s=2 / 30))
    p.add_argument("--out", required=True, help="run directory (calibration and captures are reused)")
    p.add_argument("--sensor", default="ov8610", help="sensor preset (default %(default)s)")
    p.add_argument("--sensor-seed", type=int, default=0)
    p.add_argument("--stream", default="mpeg2", help="mpeg2 (default) or raw")
    p.add_argument("--overlap", type=int, default=0,
                   help="also capture under low light with exposures of 1 and K frame times and deconvolve")
    p.add_argument("--quiet", action="store_true")

    p = sub.add_parser("evaluate", help="score a run's reconstructions against its ground truth again")
    p.add_argument("run_dir", help="a directory written by camarray run")

    p = sub.add_parser("demo", help="the main job: render the fan and write pictures to results/demo/")
    p.add_argument("--out", default="results/demo", help="where the pictures go (default %(default)s)")
    p.add_argument("--run-dir", default="out/demo-run", help="run directory, reused (default %(default)s)")
    p.add_argument("--resolution", type=_resolution, default=(320, 240), help="WxH (default 320x240)")
    p.add_argument("--spp", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)

    p = sub.add_parser("calibrate", help="geometric and colour calibration of the array, closed loop")
    p.add_argument("dir", help="a capture directory (its rig is calibrated) or a new directory (default rig)")
    p.add_argument("--sensor", default="ov8610", help="sensor preset (default %(default)s)")
    p.add_argument("--sensor-seed", type=int, default=0, help="which physical cameras (as camarray capture --seed)")
    p.add_argument("--use-existing", action="store_true", help="only use target captures already in DIR/targets")
    p.add_argument("--quiet", action="store_true", help="no progress bars")

    p = sub.add_parser("dof", help="depth of field of homography alignment (CVPR04 §3.3)")
    p.add_argument("--distance-m", type=float, default=3.0)
    p.add_argument("--baseline-m", type=float, default=0.251)
    p.add_argument("--focal-length-m", type=float, default=0.006)
    p.add_argument("--pixel-pitch-m", type=float, default=6.2e-6)
    p.add_argument("--tolerance-px", type=float, default=1.0)
    p.add_argument("--adjacent-step-m", type=float, default=None,
                   help="also the frame-to-frame limit for this step between consecutive cameras (e.g. 0.047)")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("budget", help="high-speed rate and data rates of an array (CVPR04 §3.1, SIG05 §3)")
    p.add_argument("--cameras", type=int, default=52)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--bitrate", type=float, default=4e6, help="MPEG-2 bits/s per camera")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("sensor", help="sensor measurements: camarray sensor ptc (EMVA 1288)")
    p.add_argument("what", choices=["ptc"])
    p.add_argument("--out", required=True, help="directory for the EMVA 1288 dataset")
    p.add_argument("--sensor", default="ov8610", help="sensor preset (default %(default)s)")
    p.add_argument("--camera", type=int, default=0, help="which camera of the array (default 0)")
    p.add_argument("--linear", action="store_true", help="turn the response nonlinearity off")
    p.add_argument("--seed", type=int, default=0, help="sensor seed, as for camarray capture")
    p.add_argument("--size", type=_resolution, default=(128, 128), help="sensor region WxH (default 128x128)")

    p = sub.add_parser("bench", help="benchmarks (speed targets): camarray bench render|sensor|reconstruct")
    p.add_argument("what", choices=["render", "sensor", "reconstruct"])
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--resolution", type=_resolution, default=(640, 480))
    p.add_argument("--cameras", type=int, default=None, help="fewer cameras for a quick run")
    return parser


def _run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "render":
        from simulator.capture import render_capture  # noqa: PLC0415 — keeps --help fast

        cfg = capture_config_from_args(args)
        manifest = render_capture(cfg, args.out, progress=not args.quiet)
        s = manifest["_stats"]
        print(f"camarray: wrote {len(manifest['frames'])} camera frames and "
              f"{len(manifest['ground_truth'])} ground-truth frames to {args.out} "
              f"({s['samples'] / 1e6:.1f} M samples in {s['wall_s']:.1f} s)")
        if args.capture:
            _run_capture(args.out, args, args.seed, None, args.quiet)
        return 0
    if args.command == "capture":
        _run_capture(args.dir, args, args.seed, args.registers, args.quiet)
        return 0
    if args.command == "run":
        from simulator.highspeed_run import run_highspeed  # noqa: PLC0415

        run_highspeed(args.scene, args.out, capture_config_from_args(args), args.sensor, args.sensor_seed,
                      args.stream, progress=not args.quiet, overlap=args.overlap)
        with open(os.path.join(args.out, "scores.md")) as f:
            print(f.read(), end="")
        return 0
    if args.command == "evaluate":
        from simulator.highspeed_run import evaluate_run  # noqa: PLC0415

        evaluate_run(args.run_dir)
        with open(os.path.join(args.run_dir, "scores.md")) as f:
            print(f.read(), end="")
        return 0
    if args.command == "demo":
        from simulator.demo import run_demo  # noqa: PLC0415

        run_demo(args.out, args.run_dir, tuple(args.resolution), args.spp, args.seed)
        return 0
    if args.command in ("dof", "budget"):
        from pipeline.planning import alignment_depth_of_field, data_budget  # noqa: PLC0415

        try:
            if args.command == "dof":
                common = (args.distance_m, args.focal_length_m, args.pixel_pitch_m, args.tolerance_px)
                result = {"array": alignment_depth_of_field(common[0], args.baseline_m, *common[1:])}
                if args.adjacent_step_m is not None:
                    result["frame_to_frame"] = alignment_depth_of_field(common[0], args.adjacent_step_m, *common[1:])
            else:
                result = data_budget(args.cameras, args.fps, args.bitrate)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        print(json.dumps(result, indent=1) if args.json else _format_bench(_flatten(result)))
        return 0
    if args.command == "calibrate":
        from simulator.calibration_run import calibrate  # noqa: PLC0415

        result = calibrate(args.dir, args.sensor, args.sensor_seed, args.use_existing, progress=not args.quiet)
        print(result["summary_line"])
        return 0
    if args.command == "sensor":
        from sensors.presets import sensor_preset  # noqa: PLC0415
        from sensors.ptc import simulate_ptc  # noqa: PLC0415

        cfg = sensor_preset(args.sensor)
        if args.linear:
            cfg = cfg.replace(response="linear")
        if args.camera < 0:
            raise ConfigError(f"--camera {args.camera} must be ≥ 0")
        truth = simulate_ptc(cfg, args.camera, args.seed, args.out, tuple(args.size))
        print(f"camarray: EMVA 1288 dataset ({truth['steps']} exposure steps) in {args.out}: "
              f"{args.out}/EMVA1288descriptor.txt, truth in {args.out}/truth.json")
        return 0
    if args.command == "bench":
        if args.what == "reconstruct":
            from benchmarks.reconstruct import run_reconstruct_benchmark  # noqa: PLC0415

            result = run_reconstruct_benchmark(tuple(args.resolution))
        elif args.what == "sensor":
            from benchmarks.sensor import run_sensor_benchmark  # noqa: PLC0415

            result = run_sensor_benchmark(tuple(args.resolution))
        else:
            from benchmarks.render import run_render_benchmark  # noqa: PLC0415

            result = run_render_benchmark(tuple(args.resolution), args.cameras)
        print(json.dumps(result, indent=1) if args.json else _format_bench(result))
        return 0
    return EXIT_USAGE


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = round(v, 4) if isinstance(v, float) else v
    return out


def _format_bench(r: dict) -> str:
    return "\n".join(f"{k:>28}: {v}" for k, v in r.items())


def main(argv: list[str] | None = None) -> int:
    from sensors.presets import SensorError  # noqa: PLC0415
    from simulator.capture import CaptureError  # noqa: PLC0415

    try:
        return _run(argv)
    except (ConfigError, CaptureError, SensorError) as exc:
        print(f"camarray: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("camarray: interrupted; the capture is marked incomplete", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
