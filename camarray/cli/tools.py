"""``camarray dof``, ``budget``, ``sampling`` and ``bench``: planning numbers from the papers, and the speed
benchmarks."""

from __future__ import annotations

import json

from camarray.cli.options import positive, resolution
from common.errors import ConfigError
from simulator.constants import FOCAL_LENGTH_M, FRAME_RATE_HZ, OBJECT_DISTANCE_M, PIXEL_PITCH_M

__all__ = ["add_parsers"]

# Each command imports its application when it runs, not when the parser is built: `camarray --help` and
# every bad-option error stay fast. import-linter still sees these edges.


STANFORD_52_BASELINE_M = 0.251  #: widest separation of the 52-camera layout (CVPR04 §3.3: "251mm")


#: each benchmark's frame size, unless --resolution is given
BENCH_RESOLUTIONS = {"refocus": (320, 240), "interpolate": (320, 240), "dataset": (160, 120), "others": (640, 480)}


def add_parsers(sub) -> dict:
    number = positive(float)  # these go straight to pipeline.highspeed.planning: argparse names the option
    p = sub.add_parser("dof", help="depth of field of homography alignment (CVPR04 §3.3)")
    p.add_argument("--distance-m", type=number, default=OBJECT_DISTANCE_M)
    p.add_argument("--baseline-m", type=number, default=STANFORD_52_BASELINE_M)
    p.add_argument("--focal-length-m", type=number, default=FOCAL_LENGTH_M)
    p.add_argument("--pixel-pitch-m", type=number, default=PIXEL_PITCH_M)
    p.add_argument("--tolerance-px", type=number, default=1.0)
    p.add_argument("--adjacent-step-m", type=number, default=None,
                   help="also the frame-to-frame limit for this step between consecutive cameras (e.g. 0.047)")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("budget", help="high-speed rate and data rates of an array (CVPR04 §3.1, SIG05 §3)")
    p.add_argument("--cameras", type=positive(int), default=52)
    p.add_argument("--fps", type=number, default=FRAME_RATE_HZ)
    p.add_argument("--bitrate", type=number, default=4e6, help="MPEG-2 bits/s per camera")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("sampling", help="SIG05 eq. 1's time step and how triggers sample (x, y, t) (§5.1)")
    p.add_argument("--rig", default="sig05-wide", help="a grid rig preset (default %(default)s)")
    p.add_argument("--near-m", type=number, default=1.0,
                   help="the near depth limit's distance in front of the reference plane, m (default %(default)s)")
    p.add_argument("--plane-m", type=number, default=OBJECT_DISTANCE_M, help="the reference plane's depth Z0, m")
    p.add_argument("--speed-m-s", type=number, default=2.0, help="the scene's top speed, m/s (default %(default)s)")
    p.add_argument("--fps", type=number, default=FRAME_RATE_HZ)
    p.add_argument("--q", type=positive(int), default=None, help="the stagger's Q (default: nearest N/3, coprime)")
    p.add_argument("--plot", default=None, metavar="DIR", help="write sampling-xt.png, sampling-xy.png, sampling.json")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("bench", help="benchmarks (speed targets): camarray bench "
                                     "render|video|sensor|reconstruct|refocus|mosaic|interpolate|dataset|loader")
    p.add_argument("what", choices=["render", "video", "sensor", "reconstruct", "refocus", "mosaic", "interpolate",
                                    "dataset", "loader"])
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--resolution", type=resolution, default=None,
                   help="WxH (default: " + "; ".join(f"{w}: {r[0]}x{r[1]}" for w, r in BENCH_RESOLUTIONS.items())
                        + ")")
    p.add_argument("--cameras", type=int, default=None, help="fewer cameras for a quick run")
    p.add_argument("--frames", type=positive(int), default=6,
                   help="render: frames per camera for the effective ratio (default %(default)s)")
    return {"dof": _planning, "budget": _planning, "sampling": _sampling, "bench": _bench}


def _sampling(args) -> int:
    from camarray.apps.viewinterp.sampling import run_sampling  # noqa: PLC0415

    result = run_sampling(args.rig, args.near_m, args.plane_m, args.speed_m_s, args.fps, args.q, args.plot)
    print(json.dumps(result, indent=1) if args.json else _format(_flatten(result)))
    return 0


def _planning(args) -> int:
    from pipeline.highspeed.planning import alignment_depth_of_field, data_budget  # noqa: PLC0415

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
    print(json.dumps(result, indent=1) if args.json else _format(_flatten(result)))
    return 0


def _bench(args) -> int:
    if args.resolution is None:
        args.resolution = BENCH_RESOLUTIONS.get(args.what, BENCH_RESOLUTIONS["others"])
    if args.what == "dataset":
        from camarray.benchmarks.dataset import run_dataset_benchmark  # noqa: PLC0415

        result = run_dataset_benchmark(tuple(args.resolution), args.cameras)
    elif args.what == "loader":
        from camarray.benchmarks.loader import run_loader_benchmark  # noqa: PLC0415

        result = run_loader_benchmark(tuple(args.resolution))
    elif args.what == "interpolate":
        from camarray.benchmarks.interpolate import run_interpolate_benchmark  # noqa: PLC0415

        result = run_interpolate_benchmark(tuple(args.resolution))
    elif args.what == "refocus":
        from camarray.benchmarks.refocus import run_refocus_benchmark  # noqa: PLC0415

        result = run_refocus_benchmark(tuple(args.resolution))
    elif args.what == "reconstruct":
        from camarray.benchmarks.reconstruct import run_reconstruct_benchmark  # noqa: PLC0415

        result = run_reconstruct_benchmark(tuple(args.resolution))
    elif args.what == "sensor":
        from camarray.benchmarks.sensor import run_sensor_benchmark  # noqa: PLC0415

        result = run_sensor_benchmark(tuple(args.resolution))
    elif args.what == "mosaic":
        from camarray.benchmarks.mosaic import run_mosaic_benchmark  # noqa: PLC0415

        result = run_mosaic_benchmark(tuple(args.resolution), args.cameras)
    elif args.what == "video":
        from camarray.benchmarks.video import run_video_benchmark  # noqa: PLC0415

        result = run_video_benchmark(tuple(args.resolution), args.cameras)
    else:
        from camarray.benchmarks.render import run_render_benchmark  # noqa: PLC0415

        result = run_render_benchmark(tuple(args.resolution), args.cameras, args.frames)
    print(json.dumps(result, indent=1) if args.json else _format(_flatten(result)))
    return 0


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = round(v, 4) if isinstance(v, float) else v
    return out


def _format(r: dict) -> str:
    return "\n".join(f"{k:>28}: {v}" for k, v in r.items())
