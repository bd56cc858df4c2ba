"""``camarray render``, ``capture`` and ``sensor ptc``: the virtual world and the cameras' electronics."""

from __future__ import annotations

import json
import os
import sys

from camarray.apps.presets import APP_PRESETS
from camarray.cli.options import (
    add_capture_options,
    add_sensor_options,
    capture_config_from_args,
    check_writable,
    progress_bar,
    resolution,
)
from common.errors import ConfigError
from sensors.presets import DEFAULT_SENSOR
from simulator.constants import MOUNT_GRID
from simulator.parts import DEFAULT_PART_CAMERAS

__all__ = ["add_parsers"]

# Each command imports its application when it runs, not when the parser is built: `camarray --help` and
# every bad-option error stay fast. import-linter still sees these edges.


def add_parsers(sub) -> dict:
    p = sub.add_parser("render", help="render a scene through the array into a capture directory")
    add_capture_options(p, APP_PRESETS["render"].capture)
    p.add_argument("--out", required=True, help="capture directory (new, or an earlier capture)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--part-cameras", type=int, default=DEFAULT_PART_CAMERAS, metavar="K",
                   help="render in parts of K cameras (default %(default)s; 0: the whole rig in one pass): a killed "
                        "render run again with the same options resumes from its finished parts")
    p.add_argument("--part-frames", type=int, default=0, metavar="F",
                   help="and of F frames per camera (default %(default)s: all of a camera's frames in one part)")
    p.add_argument("--capture", action="store_true", help="then apply the sensor model (as camarray capture)")
    p.add_argument("--registers", default=None,
                   help="JSON {camera: {exposure|exposure_s, phase_s, gain, offset}}: each camera's exposure and "
                        "trigger phase registers set the render's timing (gain and offset go to --capture)")
    add_sensor_options(p)

    p = sub.add_parser("capture", help="apply the per-camera sensor model to a rendered capture")
    p.add_argument("dir", help="a capture directory made by camarray render")
    add_sensor_options(p)
    p.add_argument("--seed", type=int, default=0, help="sensor seed (default %(default)s)")
    p.add_argument("--registers", default=None,
                   help="JSON {camera: {gain, offset, exposure|exposure_s, phase_s}}, or a calibration.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("sensor", help="sensor measurements: camarray sensor ptc (EMVA 1288)")
    p.add_argument("what", choices=["ptc"])
    p.add_argument("--out", required=True, help="directory for the EMVA 1288 dataset")
    p.add_argument("--sensor", default=DEFAULT_SENSOR, help="sensor preset (default %(default)s)")
    p.add_argument("--camera", type=int, default=0, help="which camera of the array (default %(default)s)")
    p.add_argument("--linear", action="store_true", help="turn the response nonlinearity off")
    p.add_argument("--seed", type=int, default=0, help="sensor seed, as for camarray capture")
    p.add_argument("--size", type=resolution, default=(128, 128), help="sensor region WxH (default %(default)s)")
    return {"render": _render, "capture": _capture, "sensor": _sensor}


def _read_registers(registers_file: str) -> dict:
    """A registers JSON file ({camera: {...}}) or a calibration.json's chosen registers."""
    try:
        with open(registers_file) as f:
            registers = json.load(f)
    except OSError as exc:
        raise ConfigError(f"--registers {registers_file} cannot be read ({exc.strerror or exc}); give a "
                          "registers JSON file or a calibration.json") from None
    except ValueError as exc:
        raise ConfigError(f"--registers {registers_file} is not valid JSON ({exc})") from None
    if not isinstance(registers, dict):
        raise ConfigError(f"--registers {registers_file} must hold a JSON object "
                          '{"CAMERA": {"gain": [R, G, B], ...}} or be a calibration.json')
    if registers.get("kind") == "camarray-calibration":  # a calibration: its chosen registers
        from pipeline.calibration.file import load_calibration  # noqa: PLC0415

        registers = load_calibration(registers_file).register_overrides()
    return registers


def _timing_from_registers(cfg, registers: dict):
    """``cfg`` with the exposure and trigger phase registers of ``registers`` as its per-camera timing."""
    import dataclasses  # noqa: PLC0415

    from sensors.registers import Registers  # noqa: PLC0415

    n = cfg.rig.camera_count
    exposures = [cfg.timing.camera_exposure_s(k) for k in range(n)]
    phases = list(cfg.timing.phase_offsets_s or [0.0] * n)
    for key, r in registers.items():
        if not (str(key).isdigit() and int(key) < n) or not isinstance(r, dict):
            raise ConfigError(f"--registers: {key!r} is not a camera of this {n}-camera rig (0..{n - 1}) with an "
                              'object of registers, e.g. {"0": {"exposure": 3, "phase_s": 0.001}}')
        k = int(key)
        try:
            written = Registers().updated(r)
        except ValueError as exc:
            raise ConfigError(f"--registers: camera {k}: {exc}") from None
        if "exposure" in r or "exposure_s" in r:
            exposures[k] = written.exposure_s
        if "phase_s" in r:
            phases[k] = written.phase_s
    timing = dataclasses.replace(cfg.timing, exposures_s=tuple(exposures), phase_offsets_s=tuple(phases))
    return dataclasses.replace(cfg, timing=timing)


def _run_capture(directory: str, args, seed: int, registers_file: str | None, quiet: bool) -> None:
    from camarray.cameras.sensor_pass import apply_sensors  # noqa: PLC0415

    registers = _read_registers(registers_file) if registers_file else None
    m = apply_sensors(directory, args.sensor, args.stream, args.bitrate, seed, registers,
                      progress=(lambda it: it) if quiet else progress_bar("camarray capture", "camera"), gop=args.gop)
    line = f"camarray: sensor {args.sensor}: {len(m['frames'])} frames to {m['_dir']}"
    if "compression_ratio" in m:
        gop = "I-frame only" if m["gop"] == 1 else f"GOP {m['gop']}"
        line += (f"; MPEG-2 at {m['bitrate_bps'] / 1e6:g} Mb/s ({gop}): delivered "
                 f"{m['mpeg2_es_bitrate_bps'] / 1e6:.2f} Mb/s elementary stream "
                 f"({m['mpeg2_file_bitrate_bps'] / 1e6:.2f} Mb/s with the program stream), compression "
                 f"{m['compression_ratio_es']:.1f}:1 (file {m['compression_ratio_file']:.1f}:1), "
                 f"round-trip PSNR {m['mpeg2_psnr_db_mean']:.1f} dB (min {m['mpeg2_psnr_db_min']:.1f})")
        if m["mpeg2_es_bitrate_bps"] > 1.05 * m["bitrate_bps"]:
            line += ("; above the set rate even at the coarsest quantiser: raise --bitrate"
                     + (" or drop --intra-only" if m["gop"] == 1 else ""))
    print(line)


def _render(args) -> int:
    from camarray.cameras.sensor_pass import check_sensor_options  # noqa: PLC0415 — keeps --help fast
    from simulator.capture import (  # noqa: PLC0415
        check_capture_fits,
        check_disk_space,
        fired_cameras,
        render_capture,
        render_disk_bytes,
    )
    from simulator.parts import render_in_parts  # noqa: PLC0415

    cfg = capture_config_from_args(args)
    if args.registers:  # the host's exposure and phase registers decide when each camera gathers light
        cfg = _timing_from_registers(cfg, _read_registers(args.registers))
    if args.capture:  # the sensor pass's settings too, before anything is rendered
        check_sensor_options(args.sensor, args.stream, args.bitrate, args.seed, cfg.rig.resolution, args.gop)
    check_capture_fits(cfg)  # before the output directory is made
    check_writable(args.out)
    check_disk_space(render_disk_bytes(cfg), args.out)
    fired, cameras = fired_cameras(cfg)
    if fired < cameras:
        print(f"camarray render: warning: --duration {cfg.duration_s:g} s fires {fired} of the {cameras} cameras "
              f"(staggered triggers spread the first frames over one frame period); use --duration "
              f"{1 / cfg.timing.fps:.4f} or longer for every camera", file=sys.stderr)
    if args.part_cameras == 0 and args.part_frames == 0:
        manifest = render_capture(cfg, args.out, progress=not args.quiet)
        resumed = ""
    else:
        manifest = render_in_parts(cfg, args.out, args.part_cameras, args.part_frames, progress=not args.quiet,
                                   log=(lambda m: None) if args.quiet else (lambda m: print(f"camarray render: {m}")))
        n, before = manifest["_stats"]["parts"], manifest["_stats"]["parts_done_before"]
        resumed = f"; {before} of {n} parts were already rendered" if before else ""
    s = manifest["_stats"]
    print(f"camarray: wrote {len(manifest['frames'])} camera frames and "
          f"{len(manifest['ground_truth'])} ground-truth frames to {args.out} "
          f"({s['samples'] / 1e6:.1f} M samples in {s['wall_s']:.1f} s{resumed})")
    if args.capture:
        _run_capture(args.out, args, args.seed, args.registers, args.quiet)
    return 0


def _capture(args) -> int:
    from camarray.cameras.sensor_pass import check_sensor_options  # noqa: PLC0415

    if os.path.exists(args.dir) and not os.path.isdir(args.dir):
        raise ConfigError(f"{args.dir} is a file, not a capture directory; give the --out of a camarray render")
    if not os.path.isdir(args.dir):
        raise ConfigError(f"{args.dir} is not a directory; render a capture with camarray render --out {args.dir}")
    check_sensor_options(args.sensor, args.stream, args.bitrate, args.seed, gop=args.gop)
    check_writable(args.dir, "DIR")
    _run_capture(args.dir, args, args.seed, args.registers, args.quiet)
    return 0


def _sensor(args) -> int:
    from sensors.presets import sensor_preset  # noqa: PLC0415
    from sensors.ptc import check_ptc, simulate_ptc  # noqa: PLC0415

    cfg = sensor_preset(args.sensor)
    if args.linear:
        cfg = cfg.replace(response="linear")
    check_ptc(args.camera, args.seed, tuple(args.size))
    holes = MOUNT_GRID[0] * MOUNT_GRID[1]
    if args.camera >= holes:
        raise ConfigError(f"--camera {args.camera} is not a camera of the array: the {MOUNT_GRID[0]}×{MOUNT_GRID[1]} "
                          f"mount holds at most {holes}; use --camera 0..{holes - 1}")
    check_writable(args.out)
    truth = simulate_ptc(cfg, args.camera, args.seed, args.out, tuple(args.size))
    print(f"camarray: EMVA 1288 dataset ({truth['steps']} exposure steps) in {args.out}: "
          f"{args.out}/EMVA1288descriptor.txt, truth in {args.out}/truth.json")
    return 0
