"""The ``camarray`` command line: one small module per command group.

* :mod:`camarray.cli.world` — ``render``, ``capture``, ``sensor ptc``;
* :mod:`camarray.cli.chain` — ``calibrate``, ``run``, ``reconstruct``, ``evaluate``, ``demo``;
* :mod:`camarray.cli.aperture` — ``refocus``, ``view``, ``sap``, ``hybrid``;
* :mod:`camarray.cli.mosaic` — ``mosaic``;
* :mod:`camarray.cli.interpolate` — ``interpolate``;
* :mod:`camarray.cli.dataset` — ``dataset``;
* :mod:`camarray.cli.tools` — ``dof``, ``budget``, ``sampling``, ``bench``;
* :mod:`camarray.cli.report` — ``report``.

Every user error (bad option, unknown scene or preset, an output that cannot be written, a render too large
for memory) ends in one line on stderr, ``camarray: error: …``, and exit status 2 — never a traceback. An
interrupted render leaves its manifest with ``"complete": false``.
"""

from __future__ import annotations

import os
import sys

from camarray.cli import aperture, chain, dataset, interpolate, mosaic, report, tools, world
from camarray.cli.options import Parser, capture_config_from_args
from common.errors import CamarrayError

__all__ = ["main", "build_parser", "capture_config_from_args", "EXIT_USAGE"]

EXIT_USAGE = 2


def build_parser() -> tuple[Parser, dict]:
    """The parser and, per command, the function that runs it."""
    parser = Parser(prog="camarray", description="camarray: a virtual Stanford Multi-Camera Array "
                    "(Wilburn et al. 2004/2005), rendered row by row with Mitsuba 3.")
    sub = parser.add_subparsers(dest="command", parser_class=Parser, required=True)
    handlers = {}
    for group in (world, chain, aperture, mosaic, interpolate, dataset, tools, report):
        handlers.update(group.add_parsers(sub))
    return parser, handlers


def main(argv: list[str] | None = None) -> int:
    try:
        parser, handlers = build_parser()
        args = parser.parse_args(argv)
        return handlers[args.command](args)
    except CamarrayError as exc:  # config, input, sensor and capture errors: one line each
        print(f"camarray: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except MemoryError:
        print("camarray: error: out of memory; use a smaller --resolution, fewer --cameras or a shorter --duration",
              file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("camarray: interrupted; the capture is marked incomplete", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (``camarray budget | head``): stop quietly, as cat does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when stdout is flushed
        return 1


if __name__ == "__main__":
    sys.exit(main())
