"""Headless Chromium, the one browser camarray drives: the live view's test and screenshot
(:mod:`camarray.apps.aperture.live_view`) and the report's screenshot (:mod:`camarray.report.page`)."""

from __future__ import annotations

import shutil
import subprocess

from common.errors import ConfigError

__all__ = ["find_chromium", "chromium"]


def find_chromium() -> str | None:
    """The Chromium executable on PATH (Debian's ``chromium``, or another build's name), or None."""
    return next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None)


def chromium(args: list[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    """Headless Chromium with ``args`` (Debian's ``chromium``; no sandbox as root, no GPU)."""
    exe = find_chromium()
    if exe is None:
        raise ConfigError("no chromium found; install Debian's chromium (scripts/setup.sh does)")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--virtual-time-budget=20000"]
    return subprocess.run([exe, *flags, *args], capture_output=True, text=True, timeout=timeout_s)
