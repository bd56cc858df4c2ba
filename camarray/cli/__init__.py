"""The ``camarray`` command line: one small module per command group.

* :mod:`camarray.cli.world` — ``render``, ``capture``, ``sensor ptc``;
* :mod:`camarray.cli.chain` — ``calibrate``, ``run``, ``reconstruct``, ``evaluate``, ``demo``;
* :mod:`camarray.cli.aperture` — ``refocus``, ``view``, ``sap``, ``hybrid``;
* :mod:`camarray.cli.mosaic` — ``mosaic``;
* :mod:`camarray.cli.interpolate` — ``interpolate``;
* :mod:`camarray.cli.depth` — ``depth``;
* :mod:`camarray.cli.dataset` — ``dataset``;
* :mod:`camarray.cli.export` — ``export``;
* :mod:`camarray.cli.tools` — ``dof``, ``budget``, ``sampling``, ``bench``;
* :mod:`camarray.cli.report` — ``report``.

Every user error (bad option, unknown scene or preset, an output that cannot be written, a render too large
for memory) ends in one line on stderr, ``camarray: error: …``, and exit status 2 — never a traceback. An
interrupted render leaves its manifest with ``"complete": false``.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

from camarray.cli import (
    aperture,
    chain,
    dataset,
    depth,
    export,
    interpolate,
    mosaic,
    report,
    tools,
    world,
)
from camarray.cli.options import HELD_OUTPUTS, Parser, capture_config_from_args
from common.errors import CamarrayError
from common.outputs import WRITE_ERRNOS, write_error
from pipeline.calibration.file import FLAT_FIELDS_ENV

__all__ = ["main", "build_parser", "capture_config_from_args", "EXIT_USAGE"]

EXIT_USAGE = 2
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143  #: as a shell reports a job stopped by SIGINT / SIGTERM


def build_parser() -> tuple[Parser, dict]:
    """The parser and, per command, the function that runs it."""
    parser = Parser(prog="camarray", description="camarray: a virtual Stanford Multi-Camera Array "
                    "(Wilburn et al. 2004/2005), rendered row by row with Mitsuba 3.")
    parser.add_argument("--no-flat-fields", action="store_true",
                        help="leave every camera's vignetting in its calibrated frames (default: the calibration's "
                             f"flat fields are divided out; the same as {FLAT_FIELDS_ENV}=0)")
    sub = parser.add_subparsers(dest="command", parser_class=Parser, required=True)
    handlers = {}
    for group in (world, chain, aperture, mosaic, interpolate, depth, dataset, export, tools, report):
        handlers.update(group.add_parsers(sub))
    return parser, handlers


class Terminated(BaseException):  # noqa: N818 — a signal, not an error: like KeyboardInterrupt
    """SIGTERM arrived (a scheduler or ``kill`` stopping the job)."""


def _terminate(signum, frame):
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    """Run one command; every failure a user can act on ends in one line and a non-zero exit status."""
    on_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if on_main_thread else None  # stop as Ctrl-C does
    try:
        return _run(argv)
    finally:
        HELD_OUTPUTS.close()  # the output locks this command took
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run(argv: list[str] | None) -> int:
    try:
        parser, handlers = build_parser()
        args = parser.parse_args(argv)
        if not args.no_flat_fields:
            return handlers[args.command](args)
        before = os.environ.get(FLAT_FIELDS_ENV)
        os.environ[FLAT_FIELDS_ENV] = "0"  # in the environment: a dataset's worker processes inherit it
        try:
            return handlers[args.command](args)
        finally:
            if before is None:
                os.environ.pop(FLAT_FIELDS_ENV)
            else:
                os.environ[FLAT_FIELDS_ENV] = before
    except CamarrayError as exc:  # config, input, sensor and capture errors: one line each
        print(f"camarray: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except MemoryError:
        print("camarray: error: out of memory; use a smaller --resolution, fewer --cameras or a shorter --duration",
              file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # the reader went away (``camarray budget | head``): stop quietly, as cat does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when stdout is flushed
        return 1
    except OSError as exc:  # a failed write: the disk, a quota, the device, a read-only mount
        if exc.errno not in WRITE_ERRNOS:
            raise
        print(f"camarray: error: {write_error(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except (KeyboardInterrupt, Terminated) as exc:  # Ctrl-C, or a scheduler's SIGTERM
        sigterm = isinstance(exc, Terminated)
        print(f"camarray: {'terminated (SIGTERM)' if sigterm else 'interrupted'}; finished work is kept and nothing "
              "unfinished is marked complete: run the same command again to resume", file=sys.stderr)
        return EXIT_TERMINATED if sigterm else EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
