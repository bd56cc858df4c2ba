"""``camarray report``: one static HTML page of a run, a results directory, a capture or a dataset."""

from __future__ import annotations

import os

from camarray.cli.options import check_writable, resolution
from common.errors import ConfigError

__all__ = ["add_parsers"]

# Each command imports its application when it runs, not when the parser is built: `camarray --help` and
# every bad-option error stay fast. import-linter still sees these edges.


def add_parsers(sub) -> dict:
    p = sub.add_parser("report", help="one static HTML page (no server, no network) of a run, results or dataset "
                                      "directory: score tables, plots, videos, contact sheets, calibration pictures")
    p.add_argument("dir", metavar="DIR", help="a camarray run directory, a results directory (results/demo), a "
                                              "dataset, a capture, or a directory of such directories (results)")
    p.add_argument("--out", default=None, metavar="FILE_OR_DIR",
                   help="the page: a .html file, or a folder for report.html (default DIR/report.html)")
    p.add_argument("--screenshot", default=None, metavar="PNG",
                   help="also photograph the page with headless Chromium into PNG")
    p.add_argument("--window", type=resolution, default=(1280, 2000), metavar="WxH",
                   help="the screenshot's window size (default %(default)s)")
    return {"report": _report}


def _report(args) -> int:
    from camarray.report.page import check_dir, report_path, screenshot, write_report  # noqa: PLC0415

    check_dir(args.dir)
    path = report_path(args.dir, args.out)
    check_writable(os.path.dirname(os.path.abspath(path)))
    if args.screenshot:
        if not args.screenshot.lower().endswith(".png"):
            raise ConfigError(f"--screenshot {args.screenshot} must name a .png file, e.g. results/report/demo.png")
        from camarray.report.browser import find_chromium  # noqa: PLC0415

        if find_chromium() is None:
            raise ConfigError("--screenshot needs chromium, and none was found; install Debian's chromium "
                              "(scripts/setup.sh does) or leave out --screenshot")
        check_writable(os.path.dirname(os.path.abspath(args.screenshot)), "--screenshot")
    print(write_report(args.dir, path, exclude={args.screenshot} if args.screenshot else set()))
    if args.screenshot:
        print(screenshot(path, args.screenshot, args.window))
    return 0
