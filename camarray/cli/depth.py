"""``camarray depth``: the reference view's depth from a calibrated capture or run, scored as the HCI benchmark
does (the plane-sweep baseline and your own maps)."""

from __future__ import annotations

from camarray.cli.options import check_writable, positive

__all__ = ["add_parsers", "depth_method", "depth_methods"]


def depth_method(text: str) -> tuple[str, str]:
    """``NAME=DIR`` of ``--method`` / ``--depth``."""
    import argparse  # noqa: PLC0415

    name, sep, directory = text.partition("=")
    if not sep or not name or not directory:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=DIR (e.g. mine=out/my-depth)")
    return name, directory


def depth_methods(pairs: list[tuple[str, str]], option: str) -> dict[str, str]:
    """``NAME=DIR`` pairs as {name: dir}; a name given twice is refused in one line."""
    from common.errors import ConfigError  # noqa: PLC0415

    names = [n for n, _ in pairs]
    twice = next((n for n in names if names.count(n) > 1), None)
    if twice is not None:
        raise ConfigError(f"{option} {twice} is given twice; name each once")
    return dict(pairs)


def add_parsers(sub) -> dict:
    from pipeline.depth.planesweep import DEFAULT_SWEEP  # noqa: PLC0415  (a dataclass: no heavy imports)

    p = sub.add_parser("depth", help="the reference view's depth: the plane-sweep baseline and your own maps, "
                                     "scored against the truth (BadPix, MSE×100 of the HCI benchmark)")
    p.add_argument("dir", metavar="DIR", help="a calibrated capture with its host-side frames, or a run")
    p.add_argument("--out", required=True, help="where scores.json, scores.md, depth.png and the baseline's maps go")
    p.add_argument("--method", action="append", default=[], type=depth_method, metavar="NAME=DIR",
                   help="also score your map from DIR (depth_m.npy: z-depth, m; or disparity.pfm); repeatable")
    p.add_argument("--frame", type=int, default=0, help="which frame of every camera (default %(default)s)")
    p.add_argument("--planes", type=positive(int), default=DEFAULT_SWEEP.planes,
                   help="plane-sweep depths (default %(default)s)")
    p.add_argument("--near", type=positive(float), default=DEFAULT_SWEEP.near,
                   help="nearest swept depth, × the object plane's distance (default %(default)s)")
    p.add_argument("--far", type=positive(float), default=DEFAULT_SWEEP.far,
                   help="farthest swept depth, × the object plane's distance (default %(default)s)")
    p.add_argument("--quiet", action="store_true")
    return {"depth": _depth}


def _depth(args) -> int:
    from camarray.apps.depth.run import run_depth  # noqa: PLC0415
    from pipeline.depth.planesweep import SweepConfig  # noqa: PLC0415

    methods = depth_methods(args.method, "--method")
    sweep = SweepConfig(near=args.near, far=args.far, planes=args.planes)
    check_writable(args.out)
    run_depth(args.dir, args.out, methods, args.frame, sweep, progress=not args.quiet)
    with open(f"{args.out}/scores.md") as f:
        print(f.read(), end="")
    return 0

