"""Shared fixtures: tiny rigs and captures so that the suite stays fast on 2 cores."""

import os
import signal
import subprocess

import numpy as np
import pytest

from simulator.config import CaptureConfig, RenderConfig, RigConfig, TimingConfig


def tree_bytes(root: str) -> dict[str, bytes]:
    """Every file under ``root`` (relative path → its bytes): to compare two outputs byte for byte."""
    out = {}
    for d, _, names in os.walk(root):
        for n in names:
            with open(os.path.join(d, n), "rb") as f:
                out[os.path.relpath(os.path.join(d, n), root)] = f.read()
    return out


def run_main(argv: list[str], capfd, timeout_s: int = 120) -> subprocess.CompletedProcess:
    """``camarray ARGV`` in this process, through :func:`camarray.cli.main` — what ``python -m camarray.cli``
    runs — with its exit status and its captured stdout and stderr, as :func:`subprocess.run` reports them.
    A command that does not return within ``timeout_s`` (one that should have refused, but started work) fails
    the test instead of hanging it."""
    from camarray.cli import main  # noqa: PLC0415

    def expire(signum, frame):
        raise TimeoutError(f"camarray {' '.join(argv)} ran for more than {timeout_s} s")

    capfd.readouterr()
    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(timeout_s)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's --help and --version exit 0
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    out, err = capfd.readouterr()
    return subprocess.CompletedProcess(["camarray", *argv], code, out, err)


def require_chromium() -> str:
    """Headless Chromium for a browser test. Without it the test is skipped on a developer's machine, but in CI
    (``CI=true``, where scripts/setup.sh installs Debian's chromium) it fails: a browser test never passes by
    not running."""
    from camarray.report.browser import find_chromium  # noqa: PLC0415

    exe = find_chromium()
    if exe is None:
        message = "no chromium: scripts/setup.sh installs Debian's (needs root and apt)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"{message}; CI must run the browser tests")
        pytest.skip(message)
    return exe


def tiny_config(**kw) -> CaptureConfig:
    """A 2×2-camera rig at 48×36 px: enough to exercise every code path quickly."""
    rig = kw.pop("rig", RigConfig(preset="grid", grid_rows=2, grid_cols=2, resolution=(48, 36)))
    timing = kw.pop("timing", TimingConfig())
    render = kw.pop("render", RenderConfig(spp=2, gt_spp=2))
    kw.setdefault("duration_s", 1 / 30)  # one frame period: every camera fires once
    return CaptureConfig(rig=rig, timing=timing, render=render, **kw)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
